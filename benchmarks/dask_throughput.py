"""Throughput of batch solving: the local process pool against a Dask LocalCluster, same batch, same CSV.

For each executor the same tasks (``--instances`` uniform instances, ``--agents`` x ``--nodes``, one seed)
are run twice through :func:`mssbcr.batch.run_batch`:

- *cold*: the executor is created inside the timed region (process pool spawn, or LocalCluster start), and
  every worker imports the backend and compiles its numba kernels;
- *warm*: a second batch on the same, already started executor (the steady-state rate).

Instances per second is ``instances / wall seconds``; the ratio is Dask over local (above 1: Dask is
faster). Both CSVs are compared row for row (except ``time_s``); a mismatch is reported and, for a method
that is not anytime-under-a-time-limit, makes the exit code 1. Workers:
``--workers`` processes with one thread each on both sides (``OMP_NUM_THREADS=1``).

Reduced scale (what ``benchmarks/results/dask_throughput.md`` reports, on a 2-core machine)::

    OMP_NUM_THREADS=1 python -m benchmarks.dask_throughput --instances 64 --nodes 100 --method greedy
    OMP_NUM_THREADS=1 python -m benchmarks.dask_throughput --instances 32 --nodes 100 --method el \\
        --time-limit 0.5

Full scale (a machine with 16+ cores)::

    OMP_NUM_THREADS=1 python -m benchmarks.dask_throughput --instances 2000 --nodes 100 --method greedy \\
        --workers 16
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import tempfile
import time
import warnings
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from mssbcr import InstanceWarning, generators, registry
from mssbcr.batch import LocalExecutor, make_tasks, run_batch
from mssbcr.csvio import read_results, row_key


def _rows(path: Path) -> dict:
    return {row_key(r): {k: v for k, v in r.items() if k != "time_s"} for r in read_results(path)}


def _timed(make_executor, tasks, folder: Path, label: str) -> tuple[float, float]:
    """``(cold seconds, warm seconds)`` of two batches of ``tasks`` on one executor."""
    t0 = time.perf_counter()
    ex = make_executor()
    try:
        cold = run_batch(tasks, folder / f"{label}_cold.csv", ex, progress=False)
        t1 = time.perf_counter()
        warm = run_batch(tasks, folder / f"{label}_warm.csv", ex, progress=False)
        t2 = time.perf_counter()
    finally:
        ex.close()
    for s in (cold, warm):
        if s.ran != len(tasks) or s.failed:
            raise SystemExit(f"{label}: {s.summary()}; failures: {s.failures[:3]}")
    return t1 - t0, t2 - t1


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--instances", type=int, default=64)
    ap.add_argument("--agents", type=int, default=3)
    ap.add_argument("--nodes", type=int, default=100)
    ap.add_argument("--method", default="greedy")
    ap.add_argument("--time-limit", type=float, default=None)
    ap.add_argument("--workers", type=int, default=2, help="processes on both sides (default 2)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=None, help="append a Markdown table row block here")
    args = ap.parse_args(argv)

    from mssbcr.dask_executor import DaskExecutor

    with tempfile.TemporaryDirectory(prefix="mssbcr-dask-bench-") as tmp:
        folder = Path(tmp)
        generators.write_set(
            folder / "set", "uniform", [(args.agents, args.nodes)], count=args.instances, seed=args.seed
        )
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", InstanceWarning)
            tasks = make_tasks([folder / "set"], args.method, seeds=(0,), time_limit=args.time_limit)
        local = _timed(lambda: LocalExecutor(args.workers), tasks, folder, "local")
        dask = _timed(lambda: DaskExecutor(n_workers=args.workers, threads_per_worker=1), tasks, folder, "dask")
        same = _rows(folder / "local_warm.csv") == _rows(folder / "dask_warm.csv")
        same_cold = _rows(folder / "local_cold.csv") == _rows(folder / "dask_cold.csv")

    n = len(tasks)
    anytime = registry.get(args.method).anytime and args.time_limit is not None
    rate = {k: (n / v[0], n / v[1]) for k, v in (("local", local), ("dask", dask))}
    tl = "none" if args.time_limit is None else f"{args.time_limit:g} s"
    head = (
        f"{args.method}, {n} instances M{args.agents} N{args.nodes}, time limit {tl}, "
        f"{args.workers} workers x 1 thread; {os.cpu_count()} CPU cores, load avg "
        f"{os.getloadavg()[0]:.1f} at the end; {platform.python_version()} on {platform.machine()}"
    )
    lines = [
        f"### {head}",
        "",
        "| executor | cold s | cold inst/s | warm s | warm inst/s |",
        "|---|---:|---:|---:|---:|",
        f"| local pool (`LocalExecutor({args.workers})`) | {local[0]:.2f} | {rate['local'][0]:.1f} | "
        f"{local[1]:.2f} | {rate['local'][1]:.1f} |",
        f"| Dask LocalCluster (`DaskExecutor(n_workers={args.workers})`) | {dask[0]:.2f} | "
        f"{rate['dask'][0]:.1f} | {dask[1]:.2f} | {rate['dask'][1]:.1f} |",
        f"| ratio Dask / local | | {rate['dask'][0] / rate['local'][0]:.2f} | | "
        f"{rate['dask'][1] / rate['local'][1]:.2f} |",
        "",
        f"Rows identical to the local ones (except time_s): cold {same_cold}, warm {same}"
        + (" (an anytime method under a time limit may differ run to run)." if anytime else "."),
        "",
        "Command: `OMP_NUM_THREADS=1 python -m benchmarks.dask_throughput " + " ".join(sys.argv[1:]) + "`",
        "",
    ]
    text = "\n".join(lines)
    print(text)
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        with open(args.out, "a", encoding="utf-8") as fh:
            fh.write(text + "\n")
    return 0 if (same and same_cold) or anytime else 1


if __name__ == "__main__":
    raise SystemExit(main())
