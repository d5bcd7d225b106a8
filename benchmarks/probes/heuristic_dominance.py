"""Probe (issue #25): the heuristic dominance pricing (``relaxed_pricing``) beside the exact pricing, call by call.

Keeps about ``--calls`` exact pricing calls of ``bnp`` on a TOP file (as :mod:`benchmarks.probes.pricing_calls`
captures them), then runs each twice through ``bidir_pricing``: exactly (the call's ng-neighbourhoods and skip
margin) and under the heuristic dominance (elementary memory, ``skip_delta = RELAXED``); the second pass of each is
timed. Prints per call the seconds, the labels stored, the routes returned, how many of them are elementary and
the best elementary value, then the totals.

    OMP_NUM_THREADS=1 python -m benchmarks.probes.heuristic_dominance --file p4.2.k --time-limit 20 --calls 16
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from benchmarks import _common as C
from benchmarks.probes.pricing_calls import capture


def run(call: tuple, relaxed: bool) -> tuple[float, int, int, int, float]:
    """``(seconds, labels, routes, elementary routes, best elementary value)`` of one call, exact or relaxed."""
    from solvers.exact._pricing import Graph, bidir_pricing, ng_bits
    from solvers.exact._pricing.labels import RELAXED

    g, thr, ng, budget, K, skip, cuts = call
    n = len(g[0])
    mask = np.ones((n, n), dtype=bool) if ng is None or relaxed else ng
    extra = {"cuts": cuts} if cuts is not None and cuts[1].max() > 0 else {}
    t0 = time.perf_counter()
    vals, routes, m, _ub, _work, _complete, labels = bidir_pricing(
        Graph(*g), budget, thr, K, 2**62, 3_000_000, RELAXED if relaxed else skip, ng_bits(mask),
        np.zeros(1, dtype=np.int64), 256, **extra,
    )  # fmt: skip
    seconds = time.perf_counter() - t0
    kept = [routes[q][routes[q] >= 0] for q in range(m)]
    elementary = [float(vals[q]) for q, r in enumerate(kept) if len(set(r.tolist())) == len(r)]
    return seconds, int(labels), int(m), len(elementary), max(elementary, default=-np.inf)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default="p4.2.k", help="a TOP file of instances/top/chao1996")
    ap.add_argument("--time-limit", type=float, default=20.0)
    ap.add_argument("--calls", type=int, default=16)
    args = ap.parse_args(argv)
    calls = capture(args.file, args.time_limit, args.calls)
    totals = {False: [0.0, 0, 0], True: [0.0, 0, 0]}  # seconds, labels, calls with an elementary column
    for rep in range(2):  # the first pass compiles
        for q, call in enumerate(calls):
            out = {relaxed: run(call, relaxed) for relaxed in (False, True)}
            if rep == 0:
                continue
            parts = []
            for relaxed, (s, labels, m, el, best) in out.items():
                tot = totals[relaxed]
                tot[0], tot[1], tot[2] = tot[0] + s, tot[1] + labels, tot[2] + (el > 0)
                name = "relaxed" if relaxed else "exact"
                parts.append(f"{name} {s:.3f} s, {labels} labels, {m} routes, {el} elementary, best {best:.6g}")
            print(f"call {q} (threshold {call[1]:.6g}): " + " | ".join(parts))
    for relaxed, (s, labels, with_col) in totals.items():
        name = "relaxed" if relaxed else "exact"
        print(f"total {name}: {s:.2f} s, {labels} labels, {with_col} of {len(calls)} calls with an elementary column")
    return 0


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
