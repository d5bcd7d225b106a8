"""The adversarial pass of issue #11, runnable against any checkout: each probe reproduces one reported fault.

    python -m benchmarks.probes.trust_probes --root /path/to/checkout --out before.json [--only NAME ...]
    python -m benchmarks.probes.trust_probes --table before.json after.json    # markdown: probe | before | after

Every probe runs in subprocesses with ``PYTHONPATH=<root>`` (so it measures that checkout's code, with the
packages of the current environment) inside a scratch folder, and returns ``{"ok": bool, "result": str}``:
``ok`` is the promise the issue states (a correct certificate, a time limit kept within 10% + 0.5 s, exit 130
on Ctrl-C, one sentence and no traceback, ...). Probes that took minutes before are capped (``cap_s``) and say so.
"""

from __future__ import annotations

import argparse
import functools
import json
import os
import signal
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

PROBES: dict[str, object] = {}


def probe(fn):
    PROBES[fn.__name__] = fn
    return fn


class Ctx:
    def __init__(self, root: Path, work: Path):
        self.root = root
        self.work = work
        self.env = {**os.environ, "PYTHONPATH": str(root), "OMP_NUM_THREADS": "1", "PYTHONWARNINGS": "default"}

    def py(self, code: str, timeout: float = 300, env: dict | None = None, cwd: Path | None = None):
        """Run ``code`` in a fresh interpreter; returns (rc, stdout, stderr, wall seconds)."""
        return self._run([sys.executable, "-c", textwrap.dedent(code)], timeout, env, cwd)

    def cli(self, *args: str, timeout: float = 300, env: dict | None = None, cwd: Path | None = None):
        """Run ``mssbcr ARGS`` in a fresh interpreter; returns (rc, stdout, stderr, wall seconds)."""
        return self._run([sys.executable, "-m", "mssbcr", *args], timeout, env, cwd)

    def _run(self, cmd: list[str], timeout: float, env: dict | None, cwd: Path | None):
        t0 = time.perf_counter()
        try:
            p = subprocess.run(
                cmd, capture_output=True, text=True, timeout=timeout, env=env or self.env, cwd=cwd or self.work
            )
            return p.returncode, p.stdout, p.stderr, time.perf_counter() - t0
        except subprocess.TimeoutExpired as e:
            return None, e.stdout or "", e.stderr or "", time.perf_counter() - t0

    def popen(self, *args: str, cwd: Path | None = None) -> subprocess.Popen:
        return subprocess.Popen(
            [sys.executable, "-m", "mssbcr", *args],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=self.env,
            cwd=cwd or self.work,
        )


def _one_sentence(rc, err: str) -> bool:
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    return rc not in (0, None) and "Traceback" not in err and len(lines) >= 1 and len(lines) <= 2


def _gen(ctx: Ctx, out: str, size: str, count: int, seed: int = 0) -> Path:
    rc, _, err, _ = ctx.cli(
        "generate", "uniform", "--size", size, "--count", str(count), "--seed", str(seed), "-o", out
    )
    if rc != 0:
        raise RuntimeError(f"generate failed: {err.strip()[-300:]}")
    return ctx.work / out


def _rows(csv_path: Path) -> list[dict]:
    import csv

    if not csv_path.exists():
        return []
    with open(csv_path, newline="") as f:
        return list(csv.DictReader(f))


def _verdict(ok: bool, result: str) -> dict:
    """A probe's answer: whether the promise held (``ok``) and what it saw (``result``)."""
    return {"ok": ok, "result": result}


# ------------------------------------------------------------------------------------------- certificates
@probe
def nonmetric_certificates(ctx: Ctx) -> dict:
    """The generator of ``nonmetric_exact.py`` (this folder): N <= 7, a few direct arcs made 5-12x longer."""
    script = Path(__file__).resolve().parent / "nonmetric_exact.py"
    t0 = time.perf_counter()
    p = subprocess.run(
        [sys.executable, str(script), "--count", "300"],
        capture_output=True,
        text=True,
        env=ctx.env,
        cwd=ctx.work,
        timeout=1800,
    )
    lines = [ln for ln in p.stdout.splitlines() if "wrong certificates" in ln]
    if not lines:
        return _verdict(False, f"crashed rc={p.returncode}: {p.stderr.strip().splitlines()[-1:]}")
    wrong = [int(ln.split(":")[1].split("/")[0]) for ln in lines]
    return _verdict(
        sum(wrong) == 0, "; ".join(ln.split(" (")[0] for ln in lines) + f" ({time.perf_counter() - t0:.0f} s)"
    )


@probe
def milp_scaled_1e12(ctx: Ctx) -> dict:
    code = """
    import mssbcr, warnings
    warnings.simplefilter("ignore")
    res = []
    for s in range(4):
        u = mssbcr.generators.uniform(2, 8, seed=s)
        big = mssbcr.Instance(depots=u.depots * 1e12, nodes=u.nodes * 1e12, rewards=u.rewards * 1e12,
                              budgets=u.budgets * 1e12)
        ref = mssbcr.solve(big, method="bruteforce").reward
        try:
            r = mssbcr.solve(big, method="milp", time_limit=30)
            res.append((str(r.status), abs(r.reward - ref) <= 1e-6 * ref))
        except Exception as e:
            res.append(("error: " + str(e)[:60], False))
    print(res)
    """
    rc, out, err, _ = ctx.py(code, timeout=300)
    if rc != 0:
        return _verdict(False, f"crashed: {err.strip().splitlines()[-1] if err.strip() else rc}")
    res = eval(out.strip().splitlines()[-1])
    good = sum(1 for st, eq in res if st == "optimal" and eq)
    return _verdict(
        good == len(res),
        f"{good}/{len(res)} scaled instances solved to the scaled optimum"
        + ("" if good == len(res) else f" ({[st for st, eq in res if not eq][:1]})"),
    )


# ------------------------------------------------------------------------------------------- time limits
def _on_uniform(m: int, n: int, body: str) -> str:
    """A probe script: mssbcr imported with warnings off, ``inst`` the uniform ``<m, n>`` instance of seed 0,
    then ``body``."""
    head = (
        'import time, mssbcr, warnings\nwarnings.simplefilter("ignore")\n'
        f"inst = mssbcr.generators.uniform({m}, {n}, seed=0)\n"
    )
    return head + textwrap.dedent(body)


def _timed(ctx: Ctx, method: str, m: int, n: int, limit: float, cap: float, extra: str = "") -> dict:
    code = _on_uniform(
        m,
        n,
        f"""
    mssbcr.solve(mssbcr.generators.uniform(2, 6, seed=0), method="{method}", time_limit=1)  # imports, warm-up
    t0 = time.perf_counter()
    r = mssbcr.solve(inst, method="{method}", time_limit={limit}{extra})
    print(time.perf_counter() - t0, r.reward, r.status)
    """,
    )
    rc, out, err, _wall = ctx.py(code, timeout=cap)
    allowed = 1.1 * limit + 0.5
    if rc is None:
        return _verdict(False, f"{method} <{m},{n}> at {limit} s: killed after {cap:.0f} s")
    if rc != 0:
        return _verdict(False, f"{method} <{m},{n}> at {limit} s: error {err.strip().splitlines()[-1:]}")
    took, reward, status = out.split()[-3:]
    took = float(took)
    return _verdict(
        took <= allowed,
        f"{method} <{m},{n}> at {limit} s: {took:.1f} s (allowed {allowed:.1f}), {status}, R={float(reward):.2f}",
    )


#: The exact backends' time-limit probes: (method, M, N, limit, cap), each registered as ``<method>_time_<M>x<N>``.
TIMED = [("milp", 10, 200, 5, 200), ("milp", 10, 3000, 3, 150), ("cpsat", 10, 200, 2, 100), ("cpsat", 10, 1000, 3, 150)]
for _method, _m, _n, _limit, _cap in TIMED:
    PROBES[f"{_method}_time_{_m}x{_n}"] = functools.partial(_timed, method=_method, m=_m, n=_n, limit=_limit, cap=_cap)


@probe
def cold_numba_refine(ctx: Ctx) -> dict:
    code = _on_uniform(
        5,
        100,
        """
    t0 = time.perf_counter()
    r = mssbcr.solve(inst, method="insertion", refine=True, time_limit=1)
    w1 = time.perf_counter() - t0
    t0 = time.perf_counter()
    r2 = mssbcr.solve(inst, method="insertion", refine=True, time_limit=1)
    print(w1, r.reward, r.runtime, time.perf_counter() - t0, r2.reward)
    """,
    )
    with tempfile.TemporaryDirectory() as cache:
        rc, out, err, _ = ctx.py(code, timeout=200, env={**ctx.env, "NUMBA_CACHE_DIR": cache})
    if rc != 0:
        return _verdict(False, f"error {err.strip().splitlines()[-1:]}")
    w1, r1, rt1, w2, r2 = map(float, out.split()[-5:])
    ok = abs(r1 - r2) <= 1e-6 * max(1, r2) and rt1 <= 1.6
    return _verdict(
        ok,
        f"cold cache: first call R={r1:.2f} (time_s {rt1:.1f}, wall {w1:.1f} s), "
        f"warm call R={r2:.2f} (wall {w2:.1f} s)",
    )


@probe
def cold_grip_first_call(ctx: Ctx) -> dict:
    code = _on_uniform(
        5,
        50,
        """
    t0 = time.perf_counter()
    r = mssbcr.solve(inst, method="grip", time_limit=2)
    print(time.perf_counter() - t0, r.runtime, r.reward)
    """,
    )
    with tempfile.TemporaryDirectory() as cache:
        rc, out, err, _ = ctx.py(code, timeout=200, env={**ctx.env, "NUMBA_CACHE_DIR": cache})
    if rc != 0:
        return _verdict(False, f"error {err.strip().splitlines()[-1:]}")
    wall, rt, rew = map(float, out.split()[-3:])
    return _verdict(rt <= 2.7, f"grip at 2 s, cold cache: time_s {rt:.1f}, wall {wall:.1f} s, R={rew:.2f}")


# ------------------------------------------------------------------------------------------- interrupts
def _ctrl_c(ctx: Ctx, method: str) -> dict:
    d = _gen(ctx, f"ci_{method}", "5x50", 3)
    out = ctx.work / f"ci_{method}.csv"
    p = ctx.popen(
        "solve", str(d), "--method", method, "--time-limit", "20", "--jobs", "1", "--out", str(out), "--no-progress"
    )
    time.sleep(6)
    p.send_signal(signal.SIGINT)
    try:
        p.communicate(timeout=30)
        rc = p.returncode
    except subprocess.TimeoutExpired:
        p.kill()
        _, _err = p.communicate()
        rc = "hung"
    rows = _rows(out)
    done = [r for r in rows if not r.get("error")]
    errs = [r for r in rows if r.get("error")]
    ok = rc == 130 and not errs and len(done) <= 1
    return _verdict(
        ok,
        f"{method}: exit {rc}, {len(done)} ok row(s) and {len(errs)} error row(s) "
        f"written after Ctrl-C at 6 s (3 instances x 20 s)",
    )


@probe
def ctrl_c_cpsat(ctx):
    return _ctrl_c(ctx, "cpsat")


@probe
def ctrl_c_milp(ctx):
    return _ctrl_c(ctx, "milp")


@probe
def rerun_other_time_limit(ctx: Ctx) -> dict:
    d = _gen(ctx, "rr", "3x20", 3)
    out = ctx.work / "rr.csv"
    ctx.cli("solve", str(d), "--method", "greedy", "--time-limit", "1", "--out", str(out), "--no-progress")
    rc, so, se, _ = ctx.cli(
        "solve", str(d), "--method", "greedy", "--time-limit", "2", "--out", str(out), "--no-progress"
    )
    rows = _rows(out)
    has_col = bool(rows) and "time_limit" in rows[0]
    refused = rc not in (0, None) and "Traceback" not in se
    ok = (has_col and len(rows) == 6) or (refused and len(rows) == 3)
    return _verdict(
        ok,
        f"rerun at another limit: exit {rc}, {len(rows)} rows, time_limit column "
        f"{'yes' if has_col else 'no'}; {(so + se).strip().splitlines()[-1][:90] if (so + se).strip() else ''}",
    )


@probe
def kill_parent_workers(ctx: Ctx) -> dict:
    import psutil

    d = _gen(ctx, "kp", "5x50", 4)
    results = []
    for sig in (signal.SIGKILL, signal.SIGTERM):
        out = ctx.work / f"kp_{sig}.csv"
        p = ctx.popen(
            "solve",
            str(d),
            "--method",
            "cpsat",
            "--time-limit",
            "30",
            "--jobs",
            "2",
            "--out",
            str(out),
            "--no-progress",
        )
        time.sleep(8)
        kids = psutil.Process(p.pid).children(recursive=True)
        p.send_signal(sig)
        p.wait(timeout=30)
        time.sleep(5)
        alive = [k for k in kids if k.is_running() and k.status() != psutil.STATUS_ZOMBIE]
        for k in alive:
            k.kill()
        results.append((sig.name, len(kids), len(alive)))
    ok = all(a == 0 for _, _, a in results)
    return _verdict(ok, "; ".join(f"{s}: {a} of {k} worker(s) alive 5 s later" for s, k, a in results))


@probe
def symlink_lock(ctx: Ctx) -> dict:
    d = _gen(ctx, "sl", "5x50", 4)
    real = ctx.work / "sl.csv"
    link = ctx.work / "sl_link.csv"
    a = ctx.popen("solve", str(d), "--method", "cpsat", "--time-limit", "4", "--out", str(real), "--no-progress")
    time.sleep(3)
    if not link.exists():
        link.symlink_to(real)
    rc, _, _err, _ = ctx.cli(
        "solve", str(d), "--method", "cpsat", "--time-limit", "4", "--out", str(link), "--no-progress", timeout=120
    )
    a.wait(timeout=120)
    rows = _rows(real)
    keys = [(r["instance"], r["method"], r["seed"]) for r in rows]
    dup = len(keys) - len(set(keys))
    return _verdict(
        dup == 0 and rc not in (0, None),
        f"second batch through a symlink: exit {rc}, {dup} duplicate key(s) in {len(rows)} rows",
    )


@probe
def out_not_a_csv(ctx: Ctx) -> dict:
    d = _gen(ctx, "nc", "2x10", 1)
    f = ctx.work / "notes.json"
    f.write_bytes(b'{"keep": "me"}')
    rc, _, _err, _ = ctx.cli("solve", str(d), "--method", "greedy", "--out", str(f), "--no-progress")
    kept = f.read_bytes() == b'{"keep": "me"}'
    return _verdict(
        kept and rc not in (0, None), f"--out on a JSON file: exit {rc}, file {'kept' if kept else 'OVERWRITTEN'}"
    )


@probe
def solution_names(ctx: Ctx) -> dict:
    src = ctx.work / "sn" / "d"
    (src / "a").mkdir(parents=True, exist_ok=True)
    base = ctx.work / "sn_base"
    _gen(ctx, "sn_base", "2x10", 1)
    text = next(base.glob("*.json")).read_text()
    long_dir = src / ("x" * 150)
    long_dir.mkdir(exist_ok=True)
    names = [
        src / "a" / "b.json",
        src / "a b.json",
        src / "a__b.json",
        src / "ä.json",
        src / "ö.json",
        long_dir / ("y" * 150 + ".json"),
    ]
    for p in names:
        p.write_text(text)
    sols = ctx.work / "sn_sols"
    sols.mkdir(exist_ok=True)
    outside = ctx.work / "sn_outside"
    outside.mkdir(exist_ok=True)
    rc, _, _err, _ = ctx.cli(
        "solve",
        str(src),
        "--method",
        "greedy",
        "--out",
        str(ctx.work / "sn.csv"),
        "--solutions",
        str(sols),
        "--no-progress",
    )
    files = [p for p in sols.rglob("*") if p.is_file() and not p.is_symlink()]
    rows = _rows(ctx.work / "sn.csv")
    ok_rows = [r for r in rows if not r["error"]]
    ok = len(files) == len(names) and len(ok_rows) == len(names) and not any(outside.iterdir())
    return _verdict(
        ok,
        f"6 runs with colliding/non-ASCII/long names: exit {rc}, {len(files)} solution "
        f"file(s), {len(ok_rows)} ok row(s)",
    )


# ------------------------------------------------------------------------------------------- one sentence
@probe
def deep_nesting(ctx: Ctx) -> dict:
    deep = "[" * 100000 + "]" * 100000
    inst = ctx.work / "deep_inst.json"
    inst.write_text(
        '{"format": "mssbcr.instance.v1", "name": "x", "depots": [[0, 0]], "nodes": '
        + deep
        + ', "rewards": [], "agents": [{"start": 0, "budget": 1}], "distances": null}'
    )
    good = _gen(ctx, "dn", "2x10", 1)
    ginst = next(good.glob("*.json"))
    sol = ctx.work / "deep_sol.json"
    sol.write_text('{"format": "mssbcr.solution.v1", "instance": "x", "tours": ' + deep + "}")
    outs = []
    for args in (
        ("evaluate", str(inst), str(sol)),
        ("evaluate", str(ginst), str(sol)),
        ("plot", str(inst), "-o", str(ctx.work / "p.png")),
        ("plot", str(ginst), str(sol), "-o", str(ctx.work / "p.png")),
        ("solve", str(inst), "--method", "greedy", "--out", str(ctx.work / "dn.csv")),
    ):
        rc, _, err, _ = ctx.cli(*args)
        outs.append((args[0], rc, "Traceback" in err))
    ok = all(rc not in (0, None) and not tb for _, rc, tb in outs)
    return _verdict(ok, ", ".join(f"{c} exit {rc}{' TRACEBACK' if tb else ''}" for c, rc, tb in outs))


@probe
def huge_digits(ctx: Ctx) -> dict:
    outs = []
    for lit in ("1" + "0" * 5000, "1" + "0" * 400, "1" + "0" * 400 + ".5"):
        f = ctx.work / "huge.json"
        f.write_text(
            '{"format": "mssbcr.instance.v1", "name": "h", "depots": [[0, 0]], "nodes": [[0.1, 0.1]], '
            '"rewards": [' + lit + '], "agents": [{"start": 0, "budget": 1}], "distances": null}'
        )
        rc, _, err, _ = ctx.cli("evaluate", str(f), str(f))
        _rc2, _, _err2, _ = ctx.cli("solve", str(f), "--method", "greedy", "--out", str(ctx.work / "h.csv"))
        outs.append((len(lit), rc, "Traceback" in err, _one_sentence(rc, err)))
    ok = all(os_ for *_, os_ in outs)
    return _verdict(ok, ", ".join(f"{n} digits: exit {rc}{' TRACEBACK' if tb else ''}" for n, rc, tb, _ in outs))


@probe
def params_file(ctx: Ctx) -> dict:
    d = _gen(ctx, "pf", "2x10", 1)
    bad = {
        "nonutf8": b'[greedy]\nx = "\xff\xfe"\n',
        "nested": b"[greedy]\nx = " + b"[" * 5000 + b"]" * 5000,
        "malformed": b"[greedy\nx=",
        "not_table": b"greedy = 3\n",
    }
    outs = []
    for label, data in bad.items():
        f = ctx.work / f"p_{label}.toml"
        f.write_bytes(data)
        rc, _, err, _ = ctx.cli(
            "solve", str(d), "--method", "greedy", "--out", str(ctx.work / "pf.csv"), "--params-file", str(f)
        )
        outs.append((label, rc, _one_sentence(rc, err)))
    return _verdict(
        all(o for *_, o in outs),
        ", ".join(f"{lab}: exit {rc}{'' if o else ' (not one sentence)'}" for lab, rc, o in outs),
    )


@probe
def train_without_torch(ctx: Ctx) -> dict:
    site = ctx.work / "notorch"
    site.mkdir(exist_ok=True)
    (site / "sitecustomize.py").write_text(
        textwrap.dedent("""
        import sys
        class _Block:
            def find_spec(self, name, path=None, target=None):
                if name == "torch" or name.startswith("torch."):
                    raise ModuleNotFoundError("No module named 'torch'", name="torch")
        sys.meta_path.insert(0, _Block())
    """)
    )
    env = {**ctx.env, "PYTHONPATH": f"{site}{os.pathsep}{ctx.root}"}
    rc, _, err, _ = ctx.cli("train", "--steps", "1", "--run-dir", str(ctx.work / "tr"), env=env)
    return _verdict(
        _one_sentence(rc, err) and rc == 2,
        f"train without torch: exit {rc}; {err.strip().splitlines()[-1][:100] if err.strip() else ''}",
    )


@probe
def misspelt_param(ctx: Ctx) -> dict:
    d = _gen(ctx, "mp", "2x10", 3)
    out = ctx.work / "mp.csv"
    rc, _, _err, _ = ctx.cli(
        "solve", str(d), "--method", "greedy", "--param", "bogus_param=1", "--out", str(out), "--no-progress"
    )
    rows = _rows(out)
    return _verdict(rc == 2 and not rows, f"misspelt --param: exit {rc}, {len(rows)} row(s) written")


@probe
def worker_warnings(ctx: Ctx) -> dict:
    d = ctx.work / "ww"
    d.mkdir(exist_ok=True)
    for k in range(2):
        (d / f"w{k}.json").write_text(
            json.dumps(
                {
                    "format": "mssbcr.instance.v1",
                    "name": f"w{k}",
                    "depots": [[0, 0]],
                    "nodes": [[0.1, 0], [5, 5]],
                    "rewards": [1, 1],
                    "agents": [{"start": 0, "end": 0, "budget": 1.0}],
                    "distances": None,
                }
            )
        )
    rc, _, err, _ = ctx.cli(
        "solve", str(d), "--method", "greedy", "--jobs", "2", "--out", str(ctx.work / "ww.csv"), "--no-progress"
    )
    raw = [ln for ln in err.splitlines() if ln.startswith((" ", "\t")) or "warnings.warn" in ln or ".py:" in ln]
    return _verdict(rc == 0 and not raw, f"exit {rc}, {len(raw)} raw multi-line warning line(s) on stderr")


@probe
def solution_json_in_folder(ctx: Ctx) -> dict:
    d = _gen(ctx, "sj", "2x10", 2)
    (d / "some.sol.json").write_text(json.dumps({"format": "mssbcr.solution.v1", "instance": "x", "tours": [[], []]}))
    out = ctx.work / "sj.csv"
    rc, _, _err, _ = ctx.cli("solve", str(d), "--method", "greedy", "--out", str(out), "--no-progress")
    rows = _rows(out)
    errs = [r for r in rows if r["error"]]
    ok = rc == 0 and len(rows) == 2 and not errs
    return _verdict(
        ok, f"folder with 2 instances + 1 solution: exit {rc}, {len(rows)} row(s), {len(errs)} error row(s)"
    )


@probe
def readme_commands(ctx: Ctx) -> dict:
    import re

    text = (ctx.root / "README.md").read_text()
    blocks = re.findall(r"```bash\n(.*?)```", text, re.S)
    work = ctx.work / "readme"
    work.mkdir(exist_ok=True)
    if not (work / "instances").exists():
        (work / "instances").symlink_to(ctx.root / "instances")
    env = {**ctx.env, "PATH": f"{Path(sys.executable).parent}{os.pathsep}{os.environ['PATH']}"}
    failed, ran = [], 0
    for block in blocks:
        for line in block.splitlines():
            line = line.split("  #")[0].strip()
            if not line.startswith("mssbcr "):
                continue
            ran += 1
            shell = line.replace("mssbcr ", f"{sys.executable} -m mssbcr ", 1)  # through bash: globs expand
            p = subprocess.run(["bash", "-c", shell], capture_output=True, text=True, cwd=work, env=env, timeout=600)
            rc = p.returncode
            if rc != 0:
                failed.append(f"`{line[:50]}` exit {rc}")
    return _verdict(
        not failed,
        f"{ran - len(failed)}/{ran} README CLI lines ran" + (f"; first failure {failed[0]}" if failed else ""),
    )


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--root", type=Path, default=Path(__file__).resolve().parents[2])
    ap.add_argument("--out", type=Path, help="JSON file of probe results (merged into if it exists)")
    ap.add_argument("--only", nargs="+", default=None, help="run these probes only")
    ap.add_argument("--skip", nargs="+", default=(), help="skip these probes")
    ap.add_argument("--table", nargs=2, type=Path, metavar=("BEFORE", "AFTER"), help="print the comparison table")
    a = ap.parse_args()
    if a.table:
        before, after = (json.loads(p.read_text()) for p in a.table)
        print("| probe | before | after |\n|---|---|---|")
        for name in PROBES:
            b, f = before.get(name), after.get(name)

            def cell(r):
                return "—" if r is None else f"{'ok' if r['ok'] else 'FAIL'}: {r['result']}"

            print(f"| {name} | {cell(b)} | {cell(f)} |")
        return 0
    results = json.loads(a.out.read_text()) if a.out and a.out.exists() else {}
    names = [n for n in (a.only or PROBES) if n not in a.skip]
    with tempfile.TemporaryDirectory(prefix="probes_") as tmp:
        ctx = Ctx(a.root.resolve(), Path(tmp))
        for name in names:
            t0 = time.perf_counter()
            try:
                r = PROBES[name](ctx)
            except Exception as e:  # a probe that breaks is a failed probe, reported as such
                r = _verdict(False, f"probe error: {type(e).__name__}: {e}"[:200])
            r["probe_s"] = round(time.perf_counter() - t0, 1)
            results[name] = r
            print(f"{name}: {'ok' if r['ok'] else 'FAIL'} ({r['probe_s']} s) {r['result']}", flush=True)
            if a.out:
                a.out.write_text(json.dumps(results, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
