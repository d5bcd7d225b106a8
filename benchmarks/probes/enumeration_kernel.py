"""Probe (issue #25): the route-enumeration kernel (``solvers.exact._pricing.enumeration``) on seeded random graphs.

Five Euclidean graphs of 60-90 vertices in the unit square (the depot a random point, prizes uniform in
``[-0.3, 1)``), each with a budget and a prize threshold; prints per graph whether the listing finished, the labels
stored, the routes listed, their summed prize (a fingerprint: two kernels that list the same routes print the same
sum) and the seconds. Run it from two worktrees to compare two kernels on the same graphs:

    OMP_NUM_THREADS=1 python -m benchmarks.probes.enumeration_kernel
"""

from __future__ import annotations

import time

import numpy as np

#: ``(vertices, budget, threshold)`` of each graph (seed 1 for all: the first vertices are shared).
CASES = ((60, 1.6, 8.0), (60, 1.6, 5.0), (90, 1.6, 8.0), (90, 1.3, 6.0), (70, 1.8, 9.0))


def graph(n: int, seed: int):
    """A random local graph of ``n`` vertices as the pricing kernels take it: arcs, their shortest paths, prizes."""
    from solvers.exact._pricing import Graph

    rng = np.random.default_rng(seed)
    xy = rng.random((n + 1, 2))
    d = np.hypot(*(xy[:, None, :] - xy[None, :, :]).transpose(2, 0, 1))  # Euclidean: its own shortest paths
    inner = d[1:, 1:].copy()
    np.fill_diagonal(inner, np.inf)
    sp = d[1:, 1:].copy()
    c = np.ascontiguousarray
    return Graph(c(d[0, 1:]), c(inner), c(d[1:, 0]), c(sp), c(d[1:, 0]), c(d[0, 1:]), rng.uniform(-0.3, 1.0, n))


def main() -> int:
    from solvers.exact._pricing.enumeration import enumerate_routes

    small = graph(10, 0)
    enumerate_routes(small, 1.0, 0.0, 100_000, 100_000, np.zeros(1, np.int64), 64)  # (the compile, not timed)
    print("vertices budget threshold complete labels routes prize_sum seconds")
    for n, budget, thr in CASES:
        g = graph(n, 1)
        t0 = time.perf_counter()
        _, _, prizes, _, complete, labels = enumerate_routes(
            g, budget, thr, 3_000_000, 500_000, np.zeros(1, np.int64), 64
        )
        print(
            n,
            budget,
            thr,
            complete,
            labels,
            len(prizes),
            round(float(prizes.sum()), 6),
            round(time.perf_counter() - t0, 3),
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
