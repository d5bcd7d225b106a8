"""Tour quality of the routing kernel against LKH-3 (the ``elkai`` bindings): is LKH worth a dependency?

For each tour size n, ``--count`` random uniform instances (one depot, start = end, n nodes): the kernel's
``build_tour`` (cheapest insertion + 2-opt + or-opt) and LKH-3 through ``elkai`` (``runs`` restarts; the float
matrix scaled by 1e6 and rounded, since elkai truncates floats to integers; LKH's tour re-measured on the float
matrix). With ``--kicks K ...`` also the kernel's iterated local search (``perturb_route_nb`` with ``K``
kicks, from the same constructed tour), GRIP's ``polish`` option. Reports the mean length ratio to LKH and the
mean seconds per tour of each, measured side by side in one process.

    pip install elkai
    OMP_NUM_THREADS=1 python -m benchmarks.tsp_lkh --sizes 20 50 100 200 --count 10 --runs 1 --kicks 10 30 100

Writes ``benchmarks/results/tsp_lkh.md``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

from solvers.routing import build_tour, tour_length
from solvers.routing.kernel import make_route_nb, perturb_route_nb, route_length_nb

RESULTS = Path(__file__).parent / "results" / "tsp_lkh.md"


def lkh_tour(dist: np.ndarray, runs: int) -> np.ndarray:
    """LKH-3's closed tour through every location, as location indices 1..n in visiting order from depot 0."""
    import elkai

    scaled = np.rint(dist * (1e6 / max(float(dist.max()), 1e-12))).astype(np.int64)
    cities = elkai.DistanceMatrix(scaled.tolist()).solve_tsp(runs=runs)
    return np.asarray(cities[1:-1], dtype=np.int64)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", type=int, nargs="+", default=[20, 50, 100, 200])
    ap.add_argument("--count", type=int, default=10)
    ap.add_argument("--runs", type=int, default=1, help="LKH restarts per tour")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--kicks", type=int, nargs="*", default=[], help="also the iterated local search, K kicks")
    ap.add_argument("--out", type=Path, default=RESULTS)
    a = ap.parse_args(argv)
    try:
        import elkai  # noqa: F401
    except ImportError:
        print("tsp_lkh: needs elkai (pip install elkai)", file=sys.stderr)
        return 2
    rng = np.random.default_rng(a.seed)
    warm = rng.random((6, 2))
    wd = np.sqrt(((warm[:, None] - warm[None]) ** 2).sum(-1))
    build_tour(wd, 0, 0, np.arange(1, 6))  # compile first
    perturb_route_nb(wd, make_route_nb(0, 0, np.arange(1, 6)), 7, 1, 0)
    rows = []
    for n in a.sizes:
        ratios, t_kernel, t_lkh = [], [], []
        ils = {k: ([], []) for k in a.kicks}
        for i in range(a.count):
            pts = rng.random((n + 1, 2))
            dist = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
            t0 = time.perf_counter()
            tour, ours = build_tour(dist, 0, 0, np.arange(1, n + 1))
            t1 = time.perf_counter()
            lkh = tour_length(dist, 0, 0, lkh_tour(dist, a.runs))
            t2 = time.perf_counter()
            ratios.append(ours / lkh)
            t_kernel.append(t1 - t0)
            t_lkh.append(t2 - t1)
            for k in a.kicks:
                r = make_route_nb(0, 0, tour)
                t3 = time.perf_counter()
                perturb_route_nb(dist, r, r.shape[0], k, i)
                ils[k][1].append(t1 - t0 + time.perf_counter() - t3)
                ils[k][0].append(route_length_nb(dist, r, r.shape[0]) / lkh)
        extra = [(k, float(np.mean(v[0])), float(np.mean(v[1]))) for k, v in ils.items()]
        rows.append(
            (n, float(np.mean(ratios)), float(np.max(ratios)), float(np.mean(t_kernel)), float(np.mean(t_lkh)), extra)
        )
        print(
            f"n={n}: kernel/LKH length {rows[-1][1]:.4f} (max {rows[-1][2]:.4f}), "
            f"kernel {rows[-1][3] * 1e3:.1f} ms, LKH {rows[-1][4] * 1e3:.0f} ms per tour; "
            + ", ".join(f"{k} kicks {r:.4f} in {t * 1e3:.1f} ms" for k, r, t in extra),
            flush=True,
        )
    lines = [
        "# Routing kernel against LKH-3 (elkai)",
        "",
        f"`python -m benchmarks.tsp_lkh {' '.join(argv if argv is not None else sys.argv[1:])}`; "
        f"{a.count} random uniform tours per size, LKH runs={a.runs}, one process, side by side.",
        "",
        "| n | kernel / LKH length (mean) | max | kernel ms/tour | LKH ms/tour |"
        + "".join(f" kernel + {k} kicks / LKH | ms/tour |" for k in a.kicks),
        "|---|---|---|---|---|" + "---|---|" * len(a.kicks),
        *(
            f"| {n} | {r:.4f} | {mx:.4f} | {tk * 1e3:.1f} | {tl * 1e3:.0f} |"
            + "".join(f" {rk:.4f} | {tt * 1e3:.1f} |" for _, rk, tt in ex)
            for n, r, mx, tk, tl, ex in rows
        ),
        "",
    ]
    a.out.write_text("\n".join(lines))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
