"""City scale: 10,000 to 100,000 sites, one process per run, peak memory and time side by side.

Each row is one fresh Python process (``--worker``) that builds one instance and, unless the row is a build
row, solves it with one method through :func:`mssbcr.solve` (every reward from the checker). The process
reports the build seconds, the solve's ``runtime`` and its own peak RSS (``resource.getrusage``, which
covers imports, the instance and the solve), plus, where ``grip`` forked workers for its cells, their number
times the largest worker's peak (an upper bound: the pages a worker shares with its parent count twice). Cases:

- ``uniform:M:N:SEED``: :func:`mssbcr.generators.uniform`;
- ``CITY:M:N:SEED`` (e.g. ``seattle:50:10000:0``): :func:`mssbcr.generators.incidents`;
- ``grid:R:C:D:N:SEED``: an ``R x C`` street grid (:func:`mssbcr.network.street_grid`, unit spacing, 2%
  jitter), ``D`` depot and ``N`` site crossings drawn without replacement, rewards ``U[0, 1]``, budgets
  ``U[0, 2] * max(R, C)`` (the uniform generator's range on the grid's scale), built with
  :meth:`mssbcr.Instance.from_graph` from a networkx graph (tours measured as the graph's shortest paths).

Methods: ``build`` (the instance only), ``insertion``, ``city`` (at ``--time-limit``), ``grip`` (one pass: GRIP
on cells, then ``city`` for ``N // 2`` iterations, ``solvers/compose/cells.py``), ``insertion-polish``
(``insertion`` with as many ruin-and-recreate iterations, ``polish=N // 2``: the same effort after the
construction), ``grip-search`` (``search=True`` at ``--time-limit``), ``city-dask`` (the same
``city`` run through :func:`mssbcr.batch.run_batch` on a 2-worker Dask ``LocalCluster``, the instance shipped
to a worker as its JSON file; peak RSS there is the largest sum over the process tree, sampled every 0.2 s),
and
``insertion-dense``: today's dense ``insertion`` (``granular=False`` with the dense limit lifted: the
baseline of the issue's ratios; minutes and GB at 10,000 sites). The table prints each row's reward, its
ratio to ``insertion-dense`` and to ``insertion`` of the same case, the certified knapsack bound, time and
peak RSS. Resumable: a rerun runs only the rows the CSV lacks. ``--readme`` prints the README's table from
the CSV.

    python -m benchmarks.city_scale --cases uniform:50:10000:0,seattle:50:10000:0 \\
        --methods build,insertion,city,insertion-dense --time-limit 10
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

FIELDS = [
    "case",
    "method",
    "time_limit",
    "reward",
    "bound",
    "build_s",
    "solve_s",
    "peak_rss_mb",
    "feasible",
    "num_nodes",
    "num_agents",
    "stats",
]
RESULTS = Path(__file__).resolve().parent / "results"

#: Methods run at ``--time-limit`` (the others without one).
TIMED = ("city", "grip-search")


def build(case: str):
    """The instance of ``case`` (see the module docstring)."""
    import numpy as np

    import mssbcr

    kind, *rest = case.split(":")
    if kind == "grid":
        from mssbcr.network import street_grid

        R, C, D, N, seed = (int(v) for v in rest)
        rng = np.random.default_rng(seed)
        graph = street_grid(R, C, jitter=0.02, seed=seed)
        chosen = rng.choice(R * C, size=D + N, replace=False)
        return mssbcr.Instance.from_graph(
            graph,
            depots=[int(v) for v in chosen[:D]],
            sites=[int(v) for v in chosen[D:]],
            rewards=rng.uniform(0.0, 1.0, N),
            budgets=rng.uniform(0.0, 2.0, D) * max(R, C),
            name=f"grid{R}x{C}_M{D}_N{N}_s{seed}",
        )
    M, N, seed = (int(v) for v in rest)
    return mssbcr.generators.generate(kind, M, N, seed)


def _dask_row(inst, time_limit: float) -> dict:
    """``city`` on a 2-worker Dask LocalCluster through the batch: the row's reward, runtime and peak RSS of
    this process and its children together."""
    import tempfile
    import threading

    import psutil

    import mssbcr
    from mssbcr.batch import make_tasks, run_batch
    from mssbcr.dask_executor import DaskExecutor

    me, peak, done = psutil.Process(), [0], threading.Event()

    def sample() -> None:
        while not done.wait(0.2):
            procs = [me, *me.children(recursive=True)]
            total = 0
            for p in procs:
                try:
                    total += p.memory_info().rss
                except psutil.Error:
                    pass
            peak[0] = max(peak[0], total)

    threading.Thread(target=sample, daemon=True).start()
    with tempfile.TemporaryDirectory() as tmp:
        path = mssbcr.write_instance(inst, Path(tmp) / f"{inst.name}.json")
        executor = DaskExecutor(n_workers=2)
        try:
            run_batch(
                make_tasks([path], "city", time_limit=time_limit), Path(tmp) / "out.csv", executor, progress=False
            )
        finally:
            executor.close()
        (rec,) = mssbcr.read_results(Path(tmp) / "out.csv")
    done.set()
    if rec.get("error"):
        raise RuntimeError(f"city on the Dask cluster failed: {rec['error']}")
    return {
        "reward": float(rec["reward"]),
        "bound": rec.get("bound", ""),
        "solve_s": round(float(rec["time_s"]), 3),
        "feasible": str(rec["feasible"]) in ("True", "true", "1"),
        "stats": rec.get("stats", ""),
        "peak_rss_mb": round(peak[0] / 2**20, 1),
    }


def worker(case: str, method: str, time_limit: float) -> dict:
    """One row, in this process."""
    import mssbcr
    import mssbcr.instance

    if method == "insertion-dense":
        mssbcr.instance.DENSE_LIMIT = 10**9
    t0 = time.perf_counter()
    inst = build(case)
    build_s = time.perf_counter() - t0
    row = {
        "case": case,
        "method": method,
        "time_limit": time_limit if method.startswith(TIMED) else "",
        "build_s": round(build_s, 3),
        "num_nodes": inst.num_nodes,
        "num_agents": inst.num_agents,
    }
    if method == "city-dask":
        row.update(_dask_row(inst, time_limit))
        return row
    if method != "build":
        from solvers.compose.cells import ONE_PASS_ITERATIONS

        name = {"insertion-dense": "insertion", "insertion-polish": "insertion", "grip-search": "grip"}
        name = name.get(method, method)
        params = {
            "insertion-dense": {"granular": False},
            "insertion-polish": {"polish": int(inst.num_nodes * ONE_PASS_ITERATIONS)},  # grip's one-pass effort
            "grip-search": {"search": True},
        }.get(method, {})
        res = mssbcr.solve(inst, name, time_limit=time_limit if method in TIMED else None, **params)
        row.update(
            reward=res.evaluation.reward,
            bound="" if res.bound is None else res.bound,
            solve_s=round(res.runtime, 3),
            feasible=res.evaluation.feasible,
            stats=json.dumps({k: v for k, v in res.stats.items() if isinstance(v, int | float | bool)}),
        )
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    workers = int(json.loads(row.get("stats") or "{}").get("workers") or 0)
    if workers > 1:  # grip's forked cell workers
        peak += workers * resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    row["peak_rss_mb"] = round(peak / 1024, 1)
    return row


def _read(path: Path) -> list[dict]:
    if not path.exists():
        return []
    with path.open(newline="") as f:
        return list(csv.DictReader(f))


def _ratio(a: str, b: str) -> str:
    try:
        return f"{float(a) / float(b):.3f}"
    except (ValueError, ZeroDivisionError):
        return ""


def table(rows: list[dict]) -> str:
    """The markdown summary: one line per row, ratios to the same case's dense and granular insertion."""
    by = {(r["case"], r["method"]): r for r in rows}
    out = [
        "| case | method | reward | / insertion-dense | / insertion | bound | build s | solve s | peak RSS MB |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        dense = by.get((r["case"], "insertion-dense"), {}).get("reward", "")
        gran = by.get((r["case"], "insertion"), {}).get("reward", "")
        label = r["method"] + (f" ({r['time_limit']} s)" if r.get("time_limit") else "")
        reward = f"{float(r['reward']):.1f}" if r.get("reward") else ""
        bound = f"{float(r['bound']):.1f}" if r.get("bound") else ""
        out.append(
            f"| {r['case']} | {label} | {reward} | {_ratio(r.get('reward', ''), dense)} | "
            f"{_ratio(r.get('reward', ''), gran)} | {bound} | {r['build_s']} | {r.get('solve_s', '')} | "
            f"{r['peak_rss_mb']} |"
        )
    return "\n".join(out) + "\n"


#: The README's city-scale table: (case, label, what the dense baseline was when it did not run).
README_CASES = (
    ("uniform:50:10000:0", "⟨50,10000⟩ uniform s0", ""),
    ("uniform:50:10000:1", "⟨50,10000⟩ uniform s1", ""),
    ("seattle:50:10000:0", "Seattle ⟨50,10000⟩", ""),
    ("grid:300:300:50:10000:0", "300×300 street grid, 10,000 sites", "not run"),
    ("uniform:100:20000:0", "⟨100,20000⟩ uniform", "does not fit (> 12 GB)"),
    ("uniform:200:100000:0", "⟨200,100000⟩ uniform", "does not fit (80 GB matrix)"),
)


def _result(r: dict | None, base: float, timed: bool = False) -> str:
    """One method's cell: reward, its ratio to ``base``, the solve time (unless ``timed``: it spent its limit)
    and peak RSS."""
    if r is None:
        return "not run"
    took = "" if timed else f" in {float(r['solve_s']):.1f} s"
    return f"{float(r['reward']):,.0f} (×{float(r['reward']) / base:.3f}){took}, {float(r['peak_rss_mb']):.0f} MB"


def _cases(rows: list[dict], *needed: str):
    """``(label, missing, row_of, base)`` for each README case whose ``needed`` methods all ran; ``row_of(method)``
    its row (or ``None``), ``base`` the reward the ratios are to (the dense ``insertion`` where it ran, else the
    granular one)."""
    by = {(r["case"], r["method"]): r for r in rows}
    for case, label, missing in README_CASES:
        if all((case, m) in by for m in needed):
            base = float((by.get((case, "insertion-dense")) or by[(case, "insertion")])["reward"])
            yield label, missing, (lambda m, case=case: by.get((case, m))), base


def _markdown(columns: tuple[str, ...], lines: list[tuple[str, ...]]) -> str:
    head = "| " + " | ".join(columns) + " |\n" + "|" + "---|" * len(columns) + "\n"
    return head + "".join("| " + " | ".join(line) + " |\n" for line in lines)


def readme_table(rows: list[dict]) -> str:
    """The README's table from the results rows: ratios to the dense ``insertion`` where it ran, else to the
    granular ``insertion`` of the same run."""
    lines = []
    for label, missing, row, base in _cases(rows, "insertion", "city", "build"):
        d, c = row("insertion-dense"), row("city")
        dense = (
            f"{float(d['reward']):,.0f} in {float(d['solve_s']):.0f} s, {float(d['peak_rss_mb']) / 1024:.1f} GB"
            if d
            else missing
        )
        build = f"{float(row('build')['build_s']):.2f}"
        lines.append(
            (label, build, dense, _result(row("insertion"), base), _result(c, base, True), f"{float(c['bound']):,.0f}")
        )
    columns = ("instance", "build s", "dense `insertion` (before)", "`insertion`", "`city` at 10 s (60 s at 100k)")
    return _markdown((*columns, "certified bound"), lines)


def grip_table(rows: list[dict]) -> str:
    """GRIP at city scale beside ``insertion`` and ``city`` of the same cases: reward, its ratio to the dense
    ``insertion`` where it ran (else the granular one), time and peak RSS."""
    lines = [
        (
            label,
            *(
                _result(row(m), base, m not in ("grip", "insertion", "insertion-polish"))
                for m in ("insertion", "insertion-polish", "grip", "grip-search", "city")
            ),
        )
        for label, _, row, base in _cases(rows, "insertion", "grip")
    ]
    columns = ("instance", "`insertion`", "`insertion`, `polish` = N/2", "`grip` one pass (cells, then `city` N/2)")
    return _markdown((*columns, "`grip` search at 10 s", "`city` at 10 s"), lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", default="uniform:50:10000:0")
    ap.add_argument("--methods", default="build,insertion,city")
    ap.add_argument("--time-limit", type=float, default=10.0)
    ap.add_argument("--out", type=Path, default=RESULTS / "city_scale.csv")
    ap.add_argument("--readme", action="store_true", help="print the README's table from --out and stop")
    ap.add_argument("--worker", nargs=3, metavar=("CASE", "METHOD", "TIME_LIMIT"), help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        case, method, tl = args.worker
        print(json.dumps(worker(case, method, float(tl))))
        return 0
    rows = _read(args.out)
    if args.readme:
        print(readme_table(rows), end="")
        return 0
    done = {(r["case"], r["method"], r["time_limit"]) for r in rows}
    for case in args.cases.split(","):
        for method in args.methods.split(","):
            tl = str(args.time_limit) if method.startswith(TIMED) else ""
            if (case, method, tl) in done:
                continue
            cmd = [sys.executable, "-m", "benchmarks.city_scale", "--worker", case, method, str(args.time_limit)]
            proc = subprocess.run(
                cmd,
                capture_output=True,
                text=True,
                cwd=Path(__file__).resolve().parent.parent,
                env={**os.environ, "OMP_NUM_THREADS": "1"},
            )
            if proc.returncode != 0:
                print(f"{case} {method}: failed ({proc.stderr.strip().splitlines()[-1:]})", file=sys.stderr)
                continue
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            row["time_limit"] = tl
            rows.append(row)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            with args.out.open("w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=FIELDS, extrasaction="ignore")
                w.writeheader()
                w.writerows(rows)
            print(
                f"{case} {method}: reward {row.get('reward', '-')} solve {row.get('solve_s', '-')} s "
                f"build {row['build_s']} s rss {row['peak_rss_mb']} MB",
                flush=True,
            )
    args.out.with_suffix(".md").write_text(table(rows))
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
