"""First-run benchmark: the wall time of a whole ``mssbcr solve`` process on one ⟨5,50⟩ instance.

For each method (``grip``, ``insertion``) and each of ``--repeat`` repetitions, a fresh cache directory is
made and two processes run ``mssbcr solve <instance> --method M --out <csv> --no-progress``:

- **cold**: numba's cache empty (``NUMBA_CACHE_DIR`` pointed at the fresh directory, so nothing compiled
  earlier is found), as after a fresh install; Python's bytecode as installed (pip compiles it at install
  time; an empty bytecode cache under ``PYTHONDONTWRITEBYTECODE``, as on the machine that made the table,
  would be rebuilt on every call and cost every run about 3.5 CPU seconds);
- **warm**: the same command again with the same directories (what every later call costs).

Each run's wall time (``time.perf_counter`` around the child) and CPU time (user + system of the child, from
``resource.getrusage``) are recorded; on a loaded machine the CPU time is the better estimate of the wall time
on idle cores. With ``--busy`` every run is repeated beside two CPU-bound processes (``while True: pass``),
started before and stopped after. Targets (issue #24, idle machine): ``grip`` <= 15 s cold and <= 2 s warm,
``insertion`` <= 3 s cold and <= 1 s warm.

``--parts`` also says what each part costs, in a child process with timers (cold and warm cache; as a user's
first call runs, in the small tier of :mod:`solvers.routing.jit`, and with ``MSSBCR_JIT=always``, the compiled
tier of every instance above 64 nodes): the
interpreter, ``import mssbcr.cli``, the backend's import (numba among it), the warm-up (numba compilation or
cache load; GRIP's weights, read without torch), the solve itself, and separately ``import numba`` and
``import torch`` (which the default GRIP call no longer pays).

Writes ``benchmarks/results/first_run.csv`` (one row per run) and ``first_run.md`` (min / median / max)::

    python -m benchmarks.first_run --repeat 3 --parts [--busy] [--cold 1]
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import tempfile
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

RESULTS = Path(__file__).parent / "results"
TARGETS = {("grip", "cold"): 15.0, ("grip", "warm"): 2.0, ("insertion", "cold"): 3.0, ("insertion", "warm"): 1.0}

# the parts of one solve, timed inside a child process (argv: instance, method)
PARTS = r"""
import json, sys, time
t0 = time.perf_counter()
import mssbcr.cli
from mssbcr import registry
t1 = time.perf_counter()
inst = mssbcr.read_instance(sys.argv[1])
spec = registry.get(sys.argv[2])
spec.load()
t2 = time.perf_counter()
weights = None
if sys.argv[2] == "grip":
    from solvers.grip.checkpoint import NUMPY, load_policy
    load_policy(None, NUMPY)
    weights = time.perf_counter() - t2
t3 = time.perf_counter()
light = spec.light({}, inst)  # the small tier: plain-Python kernels, nothing to warm up (solvers.routing.jit)
warm = 0.0 if light else (spec.warm_up({}, inst) or 0.0)
t4 = time.perf_counter()
res = mssbcr.solve(inst, sys.argv[2])
t5 = time.perf_counter()
print(json.dumps({"tier": "small (plain Python)" if light else "compiled",
                  "import_cli": t1 - t0, "backend_import": t2 - t1, "weights": weights, "warm_up": warm,
                  "solve_call": t5 - t4, "solve_runtime": res.runtime, "torch_imported": "torch" in sys.modules}))
"""


def _env(cache: Path) -> dict[str, str]:
    env = dict(os.environ)
    env["NUMBA_CACHE_DIR"] = str(cache / "numba")
    return env


def _timed(cmd: list[str], env: dict[str, str]) -> tuple[float, float, str]:
    """``(wall seconds, child CPU seconds, stdout)`` of one child process; raises if it fails."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    t = time.perf_counter()
    out = subprocess.run(cmd, env=env, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if out.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed ({out.returncode}): {out.stderr[-1000:]}")
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return wall, cpu, out.stdout


@contextmanager
def busy(n: int) -> Iterator[None]:
    """``n`` CPU-bound processes running for the duration of the block (none when ``n == 0``)."""
    procs = [subprocess.Popen([sys.executable, "-c", "while True: pass"]) for _ in range(n)]
    try:
        yield
    finally:
        for p in procs:
            p.kill()
            p.wait()


def solve_runs(
    instance: Path, method: str, repeat: int, load: str, work: Path, cold: int | None = None
) -> list[dict[str, object]]:
    """``repeat`` (cold, warm) pairs of whole ``mssbcr solve`` processes, each pair on a fresh cache; with
    ``cold < repeat`` the pairs after the first ``cold`` ones are warm runs only (on the last cache)."""
    rows: list[dict[str, object]] = []
    cache = work
    for rep in range(repeat):
        if rep < (repeat if cold is None else cold):
            cache = Path(tempfile.mkdtemp(prefix=f"{method}-{rep}-", dir=work))
            states = ("cold", "warm")
        else:
            states = ("warm",)
        for state in states:
            out = cache / f"{state}-{rep}.csv"  # a new results file: a row already there would be skipped
            cmd = [
                sys.executable,
                "-m",
                "mssbcr.cli",
                "solve",
                str(instance),
                "--method",
                method,
                "--out",
                str(out),
                "--no-progress",
            ]
            wall, cpu, _ = _timed(cmd, _env(cache))
            rows.append(
                {
                    "method": method,
                    "load": load,
                    "cache": state,
                    "rep": rep,
                    "wall_s": round(wall, 3),
                    "cpu_s": round(cpu, 3),
                }
            )
            print(f"{method:<9} {load:<4} {state}  wall {wall:6.2f} s  cpu {cpu:6.2f} s", flush=True)
    return rows


def part_runs(instance: Path, method: str, work: Path) -> dict[str, dict[str, object]]:
    """The parts of one solve, cold and warm (one fresh cache each), timed inside the child: as a user's first
    call runs (the small tier for this instance), and with ``MSSBCR_JIT=always`` (the compiled tier every
    instance above :data:`solvers.routing.jit.MAX_NODES` nodes takes)."""
    out = {}
    for tier, extra in (("default", {}), ("compiled", {"MSSBCR_JIT": "always"})):
        cache = Path(tempfile.mkdtemp(prefix=f"parts-{method}-{tier}-", dir=work))
        for state in ("cold", "warm"):
            wall, cpu, stdout = _timed([sys.executable, "-c", PARTS, str(instance), method], {**_env(cache), **extra})
            out[f"{state}, {tier}"] = {
                **json.loads(stdout.strip().splitlines()[-1]),
                "process_wall": wall,
                "process_cpu": cpu,
            }
    return out


def import_costs(work: Path) -> dict[str, float]:
    """Wall seconds of a bare interpreter and of ``import X`` beyond it (best of two)."""
    out = {}
    for name, code in (
        ("python", "pass"),
        ("numpy", "import numpy"),
        ("numba", "import numba"),
        ("torch", "import torch"),
    ):
        cache = Path(tempfile.mkdtemp(prefix=f"imp-{name}-", dir=work))
        out[name] = min(_timed([sys.executable, "-c", code], _env(cache))[0] for _ in range(2))
    return {k: (v if k == "python" else v - out["python"]) for k, v in out.items()}


def _stats(rows: list[dict[str, object]], method: str, load: str, cache: str, key: str) -> tuple[float, ...]:
    vals = sorted(float(r[key]) for r in rows if (r["method"], r["load"], r["cache"]) == (method, load, cache))
    return (vals[0], statistics.median(vals), vals[-1]) if vals else ()


def report(
    rows: list[dict[str, object]],
    parts: dict[str, dict],
    imports: dict[str, float],
    repeat: int,
    cold: int | None = None,
) -> str:
    lines = [
        "# First run: whole `mssbcr solve` processes on one ⟨5,50⟩ instance",
        "",
        f"`python -m benchmarks.first_run --repeat {repeat}{f' --cold {cold}' if cold else ''}"
        f"{' --parts' if parts else ''}"
        f"{' --busy' if any(r['load'] == 'busy' for r in rows) else ''}` on {platform.node() or 'this machine'} "
        f"({os.cpu_count()} cores, Python {platform.python_version()}; load average before the run "
        f"{os.getloadavg()[0]:.1f}). Cold: an empty numba cache; warm: the calls after it. Wall and CPU "
        "seconds, min / median / max; CPU (user + system of the process) estimates the wall time on idle cores "
        "where other jobs share them.",
        "",
        "| method | load | cache | wall s (min / med / max) | CPU s (min / med / max) | target (idle, wall) |",
        "| --- | --- | --- | --- | --- | --- |",
    ]
    for method in dict.fromkeys(r["method"] for r in rows):
        for load in dict.fromkeys(r["load"] for r in rows):
            for cache in ("cold", "warm"):
                w = _stats(rows, method, load, cache, "wall_s")
                if not w:
                    continue
                c = _stats(rows, method, load, cache, "cpu_s")
                target = TARGETS.get((str(method), cache))
                lines.append(
                    f"| {method} | {load} | {cache} | {' / '.join(f'{v:.2f}' for v in w)} | "
                    f"{' / '.join(f'{v:.2f}' for v in c)} | {'' if target is None else f'<= {target:g} s'} |"
                )
    if parts:
        lines += [
            "",
            "## What each part costs (seconds, one process each, timers inside it)",
            "",
            "| method | cache, run | tier | import mssbcr.cli | backend import (numba) | "
            "weights (numpy, no torch) | warm-up (compile / cache load) | solve | "
            "whole process (wall / CPU) | torch imported |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for method, states in parts.items():
            for state, p in states.items():
                weights = "" if p["weights"] is None else f"{p['weights']:.3f}"
                lines.append(
                    f"| {method} | {state} | {p['tier']} | {p['import_cli']:.3f} | "
                    f"{p['backend_import']:.3f} | {weights} | "
                    f"{p['warm_up']:.3f} | {p['solve_runtime']:.3f} | {p['process_wall']:.2f} / "
                    f"{p['process_cpu']:.2f} | {p['torch_imported']} |"
                )
    if imports:
        lines += [
            "",
            "Imports on their own (wall s, beyond a bare interpreter of "
            f"{imports['python']:.3f} s): "
            + ", ".join(f"`import {k}` {v:.3f}" for k, v in imports.items() if k != "python")
            + ".",
        ]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--methods", nargs="+", default=["grip", "insertion"])
    ap.add_argument("--repeat", type=int, default=3, help="cold/warm pairs per method and load")
    ap.add_argument(
        "--cold",
        type=int,
        default=None,
        help="only this many of the pairs start cold, the others are warm runs (default: all)",
    )
    ap.add_argument("--busy", action="store_true", help="also beside two CPU-bound processes")
    ap.add_argument("--parts", action="store_true", help="also time the parts of a solve and the imports")
    ap.add_argument("--out", type=Path, default=RESULTS / "first_run", help="results path without suffix")
    args = ap.parse_args(argv)
    with tempfile.TemporaryDirectory(prefix="mssbcr-first-run-") as tmp:
        work = Path(tmp)
        subprocess.run(
            [
                sys.executable,
                "-m",
                "mssbcr.cli",
                "generate",
                "uniform",
                "--size",
                "5x50",
                "--seed",
                "0",
                "-o",
                str(work / "inst"),
            ],
            check=True,
            capture_output=True,
        )
        instance = work / "inst" / "uniform_M5_N50_s0.json"
        rows: list[dict[str, object]] = []
        for load, n_busy in (("idle", 0), ("busy", 2)) if args.busy else (("idle", 0),):
            with busy(n_busy):
                for method in args.methods:
                    rows += solve_runs(instance, method, args.repeat, load, work, args.cold)
        parts = {m: part_runs(instance, m, work) for m in args.methods} if args.parts else {}
        imports = import_costs(work) if args.parts else {}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out.with_suffix(".csv"), "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    text = report(rows, parts, imports, args.repeat, args.cold)
    args.out.with_suffix(".md").write_text(text, encoding="utf-8")
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
