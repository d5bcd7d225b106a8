"""Probe (issue #11, item 1): exact backends on explicit matrices that break the triangle inequality.

Random instances with N <= 7 nodes, 1-3 agents, an explicit (D+N)x(D+N) matrix (Euclidean, optionally
asymmetric noise, integer or float), a few direct arcs made 5-12x longer, sometimes start != end. Every
exact backend's certificate is compared with ``bruteforce``: a wrong certificate is an OPTIMAL status with a
value below the true optimum, or any bound below it.

    python -m benchmarks.probes.nonmetric_exact --count 300 [--methods cpsat,milp] [--seed 0] [--save DIR]

``--save DIR`` writes each instance that some backend got wrong as ``DIR/<name>.json``.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

import mssbcr
from mssbcr import Status


def instance(seed: int) -> mssbcr.Instance:
    rng = np.random.default_rng(seed)
    M = int(rng.integers(1, 4))
    N = int(rng.integers(3, 8))
    open_paths = bool(rng.random() < 0.4)
    D = 2 * M if open_paths else M
    starts = np.arange(M)
    ends = np.arange(M, 2 * M) if open_paths else starts
    pts = rng.random((D + N, 2))
    d = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
    if rng.random() < 0.5:
        d = d * rng.uniform(0.7, 1.3, size=d.shape)  # asymmetric
    # a few direct arcs made 5-12x longer: now a detour is shorter than the arc
    k = int(rng.integers(2, 2 + (D + N)))
    a, b = rng.integers(0, D + N, size=k), rng.integers(0, D + N, size=k)
    d[a, b] *= rng.uniform(5, 12, size=k)
    integer = bool(rng.random() < 0.5)
    if integer:
        d = np.round(d * 20)
        budgets = np.round(rng.uniform(15, 45, size=M))
        rewards = rng.integers(1, 10, size=N).astype(float)
    else:
        budgets = rng.uniform(0.8, 2.2, size=M)
        rewards = rng.uniform(0.1, 1.0, size=N)
    np.fill_diagonal(d, 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", mssbcr.InstanceWarning)
        return mssbcr.Instance(
            depots=pts[:D],
            nodes=pts[D:],
            rewards=rewards,
            budgets=budgets,
            starts=starts,
            ends=ends,
            distances=d,
            name=f"probe_nonmetric_s{seed}_M{M}_N{N}{'_open' if open_paths else ''}{'_int' if integer else ''}",
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", default="cpsat,milp")
    ap.add_argument("--time-limit", type=float, default=20.0)
    ap.add_argument("--save", default=None)
    ap.add_argument("--param", action="append", default=[], help="KEY=VALUE (Python literal) for every method")
    args = ap.parse_args(argv)
    import ast

    extra = {k: ast.literal_eval(v) for k, v in (p.split("=", 1) for p in args.param)}
    methods = args.methods.split(",")
    wrong = {m: 0 for m in methods}
    not_opt = {m: 0 for m in methods}
    t0 = time.perf_counter()
    for s in range(args.seed, args.seed + args.count):
        inst = instance(s)
        opt = mssbcr.solve(inst, "bruteforce").reward
        tol = 1e-6 * max(1.0, opt)
        for m in methods:
            res = mssbcr.solve(inst, m, time_limit=args.time_limit, seed=0, **extra)
            bad = (res.status is Status.OPTIMAL and res.reward < opt - tol) or (
                res.bound is not None and res.bound < opt - tol
            )
            if res.status is not Status.OPTIMAL:
                not_opt[m] += 1
            if bad:
                wrong[m] += 1
                print(
                    f"WRONG {m} {inst.name}: status {res.status.value} reward {res.reward:.6g} "
                    f"bound {res.bound} optimum {opt:.6g}",
                    flush=True,
                )
                if args.save:
                    import pathlib

                    pathlib.Path(args.save).mkdir(parents=True, exist_ok=True)
                    mssbcr.write_instance(inst, f"{args.save}/{inst.name}.json")
    dt = time.perf_counter() - t0
    for m in methods:
        print(
            f"{m}: {wrong[m]}/{args.count} wrong certificates, {not_opt[m]} not optimal "
            f"(seeds {args.seed}..{args.seed + args.count - 1}, {dt:.0f} s)"
        )
    return 1 if any(wrong.values()) else 0


if __name__ == "__main__":
    sys.exit(main())
