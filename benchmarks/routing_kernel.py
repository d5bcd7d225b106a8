"""Benchmark of the routing kernel: throughput of ``build_tour`` and tour quality against OR-Tools' TSP.

For each tour size n, random uniform points in the unit square (one depot, start = end, n nodes):

- throughput: tours per second of ``build_tour(method, improve=True)`` over ``--tours`` tours (after a warm-up
  call, so numba compilation is not counted), single-threaded, best of ``--repeat`` passes;
- quality: on the first ``--ortools-tours`` of them, the ratio of our tour length to OR-Tools' (routing
  solver, PATH_CHEAPEST_ARC then guided local search for ``--ortools-time`` seconds; the distance matrix
  scaled to integers and registered once with ``RegisterTransitMatrix``; OR-Tools' tour is re-measured on
  the float matrix).

Reduced scale (what produced the committed table on a shared 2-core machine)::

    OMP_NUM_THREADS=1 python -m benchmarks.routing_kernel --tours 200 --ortools-tours 5 --ortools-time 0.5

Full scale::

    OMP_NUM_THREADS=1 python -m benchmarks.routing_kernel --tours 2000 --ortools-tours 20 --ortools-time 2
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from solvers.routing import build_tour, tour_length

RESULTS = Path(__file__).parent / "results" / "routing_kernel.md"


def random_matrix(n: int, rng: np.random.Generator) -> np.ndarray:
    pts = rng.random((n + 1, 2))
    d = np.sqrt(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1))
    d.setflags(write=False)
    return d


def ortools_tsp(dist: np.ndarray, time_limit: float) -> np.ndarray:
    """OR-Tools' TSP tour (location indices 1..n, depot 0) under guided local search."""
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    scale = 1e6 / max(float(dist.max()), 1e-12)
    matrix = np.rint(dist * scale).astype(np.int64).tolist()
    manager = pywrapcp.RoutingIndexManager(dist.shape[0], 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    cb = routing.RegisterTransitMatrix(matrix)
    routing.SetArcCostEvaluatorOfAllVehicles(cb)
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(1, int(time_limit * 1000)))
    sol = routing.SolveWithParameters(params)
    if sol is None:
        raise RuntimeError("OR-Tools found no TSP tour")
    tour = []
    idx = sol.Value(routing.NextVar(routing.Start(0)))
    while not routing.IsEnd(idx):
        tour.append(manager.IndexToNode(idx))
        idx = sol.Value(routing.NextVar(idx))
    return np.asarray(tour, dtype=np.int64)


_FIRST_CALLS = """
import time
t0 = time.perf_counter()
import numpy as np
from solvers.routing import build_tour, insertion_costs, removal_gains
d = np.random.default_rng(0).random((8, 8)); np.fill_diagonal(d, 0.0); d.setflags(write=False)
build_tour(d, 0, 0, np.arange(1, 8)); insertion_costs(d, 0, 0, [1, 2], [3, 4]); removal_gains(d, 0, 0, [1, 2])
print(time.perf_counter() - t0)
"""


def first_call_seconds() -> tuple[float, float]:
    """Seconds of import + first calls of the kernel API in a fresh process: with an empty numba cache (the
    compile) and again with the cache it left (what a test process pays once the cache exists)."""
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache}
        out = []
        for _ in range(2):
            res = subprocess.run(
                [sys.executable, "-c", _FIRST_CALLS], env=env, capture_output=True, text=True, check=True
            )
            out.append(float(res.stdout.strip().splitlines()[-1]))
    return out[0], out[1]


def main(argv: list[str] | None = None) -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--sizes", type=int, nargs="+", default=[10, 20, 50, 200])
    ap.add_argument("--methods", nargs="+", default=["cheapest", "farthest", "nearest"])
    ap.add_argument("--tours", type=int, default=200, help="tours per size for the throughput")
    ap.add_argument("--ortools-tours", type=int, default=5, help="tours per size compared with OR-Tools")
    ap.add_argument("--ortools-time", type=float, default=0.5, help="OR-Tools seconds per tour")
    ap.add_argument("--repeat", type=int, default=3, help="throughput: best of this many passes")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    cold, warm_s = first_call_seconds()
    print(f"import + first calls: {cold:.2f} s with an empty numba cache, {warm_s:.2f} s with the cache")

    rng = np.random.default_rng(args.seed)
    warm = random_matrix(5, rng)
    for m in args.methods:
        build_tour(warm, 0, 0, np.arange(1, 6), method=m)
    rows = []
    for n in args.sizes:
        mats = [random_matrix(n, rng) for _ in range(max(args.tours, args.ortools_tours))]
        locs = np.arange(1, n + 1, dtype=np.int64)
        ref = [tour_length(d, 0, 0, ortools_tsp(d, args.ortools_time)) for d in mats[: args.ortools_tours]]
        for m in args.methods:
            best = np.inf
            for _ in range(args.repeat):  # best of a few: the machine is shared
                lengths = []
                t = time.perf_counter()
                for d in mats[: args.tours]:
                    lengths.append(build_tour(d, 0, 0, locs, method=m)[1])
                best = min(best, time.perf_counter() - t)
            rate = args.tours / best
            ratios = np.array(lengths[: args.ortools_tours]) / np.array(ref)
            rows.append((n, m, rate, float(ratios.mean()), float(ratios.max())))
            print(
                f"n={n:4d} {m:9s} {rate:10.0f} tours/s  length / OR-Tools: mean {ratios.mean():.4f} "
                f"max {ratios.max():.4f}",
                flush=True,
            )

    lines = [
        "# Routing kernel benchmark",
        "",
        "`build_tour(method, improve=True)` (insertion, then 2-opt + or-opt to a local optimum) on",
        "random uniform points in the unit square, one depot (start = end). Throughput single-threaded",
        f"after warm-up, best of {args.repeat} passes; quality against OR-Tools {_ortools_version()} TSP",
        f"(guided local search, {args.ortools_time:g} s per tour, integer-scaled matrix registered once),",
        "OR-Tools' tour re-measured on the float matrix.",
        "",
        f"Command: `OMP_NUM_THREADS=1 python -m benchmarks.routing_kernel --tours {args.tours} "
        f"--ortools-tours {args.ortools_tours} --ortools-time {args.ortools_time:g}`",
        f"Machine: {platform.processor() or platform.machine()}, {os.cpu_count()} logical CPUs (shared; load "
        f"average {os.getloadavg()[0]:.1f} at the end of the run, so timings are pessimistic).",
        "",
        f"Import + first calls of `build_tour`, `insertion_costs`, `removal_gains` in a fresh process: "
        f"{cold:.2f} s with an empty numba cache (compilation), {warm_s:.2f} s once the cache exists.",
        "",
        f"| n | method | tours/s ({args.tours} tours) | length / OR-Tools, mean ({args.ortools_tours} tours) | max |",
        "|---:|:---|---:|---:|---:|",
    ]
    for n, m, rate, mean, worst in rows:
        lines.append(f"| {n} | {m} | {rate:,.0f} | {mean:.4f} | {worst:.4f} |")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")


def _ortools_version() -> str:
    import ortools

    return ortools.__version__


if __name__ == "__main__":
    main()
