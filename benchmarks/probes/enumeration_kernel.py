"""Probe (issue #25): the route-enumeration kernel (``solvers.exact._pricing.enumeration``) on seeded random graphs
and on the captured root listing of a TOP file.

Five Euclidean graphs of 60-90 vertices in the unit square (the depot a random point, prizes uniform in
``[-0.3, 1)``), each with a budget and a prize threshold; prints per graph whether the listing finished, the labels
stored, the routes listed, the distinct visited sets among them and their summed prize (a fingerprint: two kernels
that list the same sets print the same count and sum; a kernel may list a set more than once) and the seconds. Run
it from two worktrees to compare two kernels on the same graphs:

    OMP_NUM_THREADS=1 python -m benchmarks.probes.enumeration_kernel

``--capture p4.3.o --save FILE.npz`` runs ``bnp`` on that TOP file with the anchor's cutoff (the proven optimum
less one), ``enumeration_gap=0.05`` and ``enumeration_wait=0``, and saves the arguments of its listing of the
lowest threshold (the root's enumeration lists at several levels: the last, longest one); ``--load FILE.npz``
lists that graph as well as the random ones, so that two kernels are timed on the same root
(``PYTHONPATH=<worktree> python benchmarks/probes/enumeration_kernel.py --load FILE.npz`` from two worktrees).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

#: ``(vertices, budget, threshold)`` of each graph (seed 1 for all: the first vertices are shared).
CASES = ((60, 1.6, 8.0), (60, 1.6, 5.0), (90, 1.6, 8.0), (90, 1.3, 6.0), (70, 1.8, 9.0))
#: A captured listing's graph must have at least this many vertices (the warm-up's tiny ones are skipped).
CAPTURE_MIN_VERTICES = 30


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


def capture(name: str, save: Path) -> None:
    """Save the arguments of the lowest-threshold listing of ``bnp`` on TOP file ``name`` (the module docstring)."""
    import mssbcr
    import solvers.exact._pricing.enumeration as E
    from benchmarks import _common as C
    from mssbcr.top import read_top_best_known

    bk = read_top_best_known()[name]
    inst = mssbcr.read_instance(next(f for f in C.top_files([int(name[1])], 1) if f.name == f"{name}.txt"))
    real = E.enumerate_routes

    lowest = [np.inf]

    def keep(g, budget, thr, max_labels, max_routes, stop, qbuckets):
        if g.cs.shape[0] >= CAPTURE_MIN_VERTICES and thr < lowest[0]:
            lowest[0] = thr
            np.savez(save, *g, budget=budget, thr=thr, qbuckets=qbuckets)
        return real(g, budget, thr, max_labels, max_routes, stop, qbuckets)

    E.enumerate_routes = keep
    try:
        res = mssbcr.solve(
            inst, method="bnp", time_limit=400, cutoff=bk.value - 1, enumeration_gap=0.05, enumeration_wait=0.0
        )  # fmt: skip
    finally:
        E.enumerate_routes = real
    print(f"{res.status}, {res.reward} / {res.bound}; saved {save}, the listing of the lowest threshold {lowest[0]}")


def loaded(path: Path):
    """``(graph, budget, threshold, q-path buckets)`` saved by :func:`capture`."""
    from solvers.exact._pricing import Graph

    z = np.load(path)
    return Graph(*(z[f"arr_{k}"] for k in range(7))), float(z["budget"]), float(z["thr"]), int(z["qbuckets"])


def listing(g, budget: float, thr: float, qbuckets: int) -> list:
    """One timed listing: ``[complete, labels, routes, distinct sets, their summed prize, seconds]``."""
    from solvers.exact._pricing.enumeration import enumerate_routes

    t0 = time.perf_counter()
    starts, verts, prizes, _, complete, labels = enumerate_routes(
        g, budget, thr, 5_000_000, 500_000, np.zeros(1, np.int64), qbuckets
    )
    seconds = time.perf_counter() - t0
    sets = {frozenset(verts[starts[q] : starts[q + 1]].tolist()): float(prizes[q]) for q in range(len(prizes))}
    return [complete, labels, len(prizes), len(sets), round(sum(sets.values()), 6), round(seconds, 3)]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--capture", help="a TOP file's name (p4.3.o): save its first listing's arguments to --save")
    ap.add_argument("--save", type=Path)
    ap.add_argument("--load", type=Path, help="also list the graph saved by --capture")
    args = ap.parse_args(argv)
    if args.capture:
        if args.save is None:
            ap.error("--capture needs --save")
        capture(args.capture, args.save)
        return 0
    from solvers.exact._pricing.enumeration import enumerate_routes

    enumerate_routes(graph(10, 0), 1.0, 0.0, 100_000, 100_000, np.zeros(1, np.int64), 64)  # (the compile)
    print("graph budget threshold complete labels routes sets prize_sum seconds")
    for n, budget, thr in CASES:
        print(f"random-{n}", budget, thr, *listing(graph(n, 1), budget, thr, 64))
    if args.load:
        g, budget, thr, qbuckets = loaded(args.load)
        print(args.load.stem, round(budget, 6), round(thr, 6), *listing(g, budget, thr, qbuckets))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
