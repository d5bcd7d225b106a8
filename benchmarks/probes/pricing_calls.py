"""Probe (issue #25): the exact pricing kernel of two checkouts on the same pricing calls.

Runs ``bnp`` on a TOP file for ``--time-limit`` seconds with the current code, keeping every exact pricing
call's arguments (the local graph at that call's duals, its threshold, its ng-neighbourhoods, its subset-row
cuts), and keeps about ``--calls`` of them, evenly spread (``--cut-calls``: of those with a cut dual alone, for
checkouts whose kernels take cuts, 294c47a on). Then each checkout's ``solvers/exact/_pricing`` (copied to a temporary
folder first, so that numba's cache files of the checkout are left alone) runs ``bidir_pricing`` on those
calls, twice; the second pass is timed. Prints per call and checkout the seconds, the labels stored, the bound
``ub`` and the best value found, then the totals; the answers of the two must agree call by call (the routes
among equal values may differ).

    git worktree add /tmp/base 5ab5f25
    OMP_NUM_THREADS=1 python -m benchmarks.probes.pricing_calls --file p4.2.h --time-limit 15 --roots /tmp/base,.
"""

from __future__ import annotations

import argparse
import importlib.util
import shutil
import sys
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np

import mssbcr
from benchmarks import _common as C

ROOT = Path(__file__).resolve().parents[2]


def capture(name: str, limit: float, calls: int, cut_calls: bool = False) -> list[tuple]:
    """The arguments of about ``calls`` exact pricing calls of ``bnp`` on TOP file ``name`` (``cut_calls``: of
    those with a subset-row cut dual alone)."""
    from solvers.exact.bnp import pricing as P

    seen: list[tuple] = []
    orig = P.Pricing._kernel

    def keep(self, t, nodes, g, thr, exact, ng, deadline, *rest):  # (rest: the work slice and the cuts)
        if exact:
            skip = -1.0 if self.skip is None else float(self.skip)
            cuts = rest[1] if len(rest) > 1 else None
            seen.append(
                (tuple(g), float(thr), ng, float(self.types[t].relaxed), self.prm.columns_per_pricing, skip, cuts)
            )
        return orig(self, t, nodes, g, thr, exact, ng, deadline, *rest)

    P.Pricing._kernel = keep
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            mssbcr.solve(mssbcr.read_instance(ROOT / "instances/top/chao1996" / f"{name}.txt"), "bnp", time_limit=limit)
    finally:
        P.Pricing._kernel = orig
    if cut_calls:
        seen = [c for c in seen if c[-1] is not None and c[-1][1].max() > 0]
    return seen[:: max(1, len(seen) // calls)]


def load(root: Path, tag: str, scratch: Path):
    """``solvers/exact/_pricing`` of checkout ``root``, imported from a copy as the package ``tag``."""
    copy = scratch / tag
    shutil.copytree(root / "solvers/exact/_pricing", copy, ignore=shutil.ignore_patterns("__pycache__"))
    spec = importlib.util.spec_from_file_location(tag, copy / "__init__.py", submodule_search_locations=[str(copy)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules[tag] = mod
    spec.loader.exec_module(mod)
    return mod


def run(mod, call: tuple) -> tuple[float, int, float, float]:
    """``(seconds, labels, ub, best value)`` of one call of ``mod.bidir_pricing`` (with the call's subset-row cuts,
    if it had any with a dual)."""
    g, thr, ng, budget, K, skip, cuts = call
    extra = {"cuts": cuts} if cuts is not None and cuts[1].max() > 0 else {}
    n = len(g[0])
    bits = mod.ng_bits(np.ones((n, n), dtype=bool) if ng is None else ng)
    t0 = time.perf_counter()
    vals, _routes, m, ub, _work, _complete, labels = mod.bidir_pricing(
        mod.Graph(*g), budget, thr, K, 2**62, 3_000_000, skip, bits, np.zeros(1, dtype=np.int64), 256, **extra
    )
    return time.perf_counter() - t0, int(labels), float(ub), float(np.max(vals[:m])) if m else -np.inf


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default="p4.2.h", help="a TOP file of instances/top/chao1996")
    ap.add_argument("--time-limit", type=float, default=15.0)
    ap.add_argument("--calls", type=int, default=12)
    ap.add_argument("--cut-calls", action="store_true", help="keep only the calls with subset-row cut duals")
    ap.add_argument("--roots", default=".", help="checkouts, comma separated (each with solvers/exact/_pricing)")
    args = ap.parse_args(argv)
    calls = capture(args.file, args.time_limit, args.calls, args.cut_calls)
    roots = [Path(r).resolve() for r in args.roots.split(",")]
    with tempfile.TemporaryDirectory() as scratch:
        mods = [load(r, f"_pricing_probe{i}", Path(scratch)) for i, r in enumerate(roots)]
        totals = [[0.0, 0] for _ in roots]
        for rep in range(2):  # the first pass compiles
            for q, call in enumerate(calls):
                out = [run(m, call) for m in mods]
                if rep == 1:
                    for k, (s, labels, ub, best) in enumerate(out):
                        totals[k][0] += s
                        totals[k][1] += labels
                        print(f"call {q} {roots[k]}: {s:.3f} s, {labels} labels, ub {ub:.6g}, best {best:.6g}")
                    agree = all(o[2:] == out[0][2:] for o in out)
                    print(f"call {q}: {'same answer' if agree else 'ANSWERS DIFFER'}")
    for k, r in enumerate(roots):
        print(f"total {r}: {totals[k][0]:.2f} s, {totals[k][1]} labels over {len(calls)} calls")
    return 0


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
