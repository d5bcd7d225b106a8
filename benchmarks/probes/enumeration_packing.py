"""Probe (issue #25): the set packing over the routes a root enumeration lists (``solvers.exact.bnp.packing``).

Runs ``bnp`` on a TOP file with the anchor's cutoff (the proven optimum less one, as ``benchmarks.bnp --cutoff
best-known``) and ``enumeration_gap`` on, ``enumeration_wait=0`` and a long limit, so that the root's listing
finishes; keeps the listed routes when the packing would start (and stops the solve there), then solves that
packing several ways, each within ``--mip-limit`` seconds:

- ``highs``: the whole pool as a HiGHS MIP with HiGHS's defaults (the packing of 30911f8 and before);
- ``reduce+cpsat``: :func:`~solvers.exact.bnp.packing.reduce_pool` (the pool's LP priced by inspection, its
  central duals, clique rounds) then :func:`~solvers.exact.bnp.packing.solve_cpsat` over the columns it keeps,
  once with ``CLIQUE_ROUNDS = 0`` and once with the default rounds.

Prints per way the columns kept, the bound, the status and the seconds (the wall clock of the whole step; HiGHS's
own presolve does not stop at its time limit, so its seconds can pass ``--mip-limit``).

    OMP_NUM_THREADS=1 python -m benchmarks.probes.enumeration_packing --file p4.3.o
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from benchmarks import _common as C


class _Listed(Exception):
    """Raised by the captured packing step to end the solve once the routes are listed."""


def capture(name: str, limit: float) -> tuple[list, np.ndarray, int, list[int], float]:
    """``(columns, rewards, N, agents per type, incumbent level)`` of the root enumeration of TOP file ``name``."""
    import mssbcr
    from mssbcr.top import read_top_best_known
    from solvers.exact.bnp.enumeration import Enumeration

    bk = read_top_best_known()[name]
    path = next(f for f in C.top_files([int(name[1])], 1) if f.name == f"{name}.txt")
    inst = mssbcr.read_instance(path)
    box: dict = {}

    def keep(self, state, cols, within, forced, *_):
        box.update(cols=list(cols), r=self.r, N=self.N, m=[len(ty.agents) for ty in self.types], z=state.level)
        raise _Listed

    real = Enumeration._packing_mip
    Enumeration._packing_mip = keep
    try:
        mssbcr.solve(
            inst, method="bnp", time_limit=limit, cutoff=bk.value - 1, enumeration_gap=0.05, enumeration_wait=0.0,
            enumeration_labels=30_000_000,
        )  # fmt: skip
    except _Listed:
        pass
    finally:
        Enumeration._packing_mip = real
    if "cols" not in box:
        raise SystemExit(f"{name}: the root's enumeration did not finish within {limit} s")
    return box["cols"], box["r"], box["N"], box["m"], box["z"]


def _highs(cols, r, N, m, seconds: float) -> tuple[int, float, str]:
    import highspy

    from solvers.exact.bnp.packing import pool_matrix

    A = pool_matrix(cols, N, len(m))
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.setOptionValue("time_limit", seconds)
    h.changeObjectiveSense(highspy.ObjSense.kMaximize)
    hi = np.concatenate([np.ones(N), np.asarray(m, float)])
    h.addRows(hi.size, np.zeros(hi.size), hi, 0, np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0))
    K = A.shape[1]
    h.addCols(K, np.asarray(A[:N].T @ r), np.zeros(K), np.ones(K), A.nnz, A.indptr[:-1].astype(np.int32),
              A.indices.astype(np.int32), A.data)  # fmt: skip
    h.changeColsIntegrality(K, np.arange(K, dtype=np.int32), np.array([highspy.HighsVarType.kInteger] * K))
    h.run()
    status = h.modelStatusToString(h.getModelStatus())
    return K, float(h.getInfo().mip_dual_bound), f"{status}, best {h.getInfo().objective_function_value:g}"


def _reduce_cpsat(cols, r, N, m, z: float, seconds: float, rounds: int) -> tuple[int, float, str]:
    import mssbcr
    from solvers.exact.bnp import packing as P

    saved = P.CLIQUE_ROUNDS
    P.CLIQUE_ROUNDS = rounds
    try:
        A = P.pool_matrix(cols, N, len(m))
        cost = np.asarray(A[:N].T @ r)
        lo, hi = np.zeros(N + len(m)), np.concatenate([np.ones(N), np.asarray(m, float)])
        target = math.floor(z + 1e-9) + 1
        out = P.reduce_pool(A, cost, lo, hi, N, sum(m), target, 1e-6, mssbcr.Deadline.after(seconds))
        if out is None:
            return len(cols), math.inf, "reduction ran out of time"
        bound, keep, cliques = out
        idx = np.flatnonzero(keep)
        if bound < target or idx.size == 0:
            return int(idx.size), bound, "reduced"
        status, _, b = P.solve_cpsat(
            A[:, idx], np.rint(cost[idx]).astype(np.int64), lo, hi, N, target, 1, mssbcr.Deadline.after(seconds),
            [np.searchsorted(idx, q) for q in cliques],
        )  # fmt: skip
        return int(idx.size), b, f"{status} ({len(cliques)} cliques, LP bound {bound:.2f})"
    finally:
        P.CLIQUE_ROUNDS = saved


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--file", default="p4.3.o")
    ap.add_argument("--list-limit", type=float, default=400.0, help="time limit of the solve that lists the routes")
    ap.add_argument("--mip-limit", type=float, default=120.0)
    args = ap.parse_args()
    t0 = time.perf_counter()
    cols, r, N, m, z = capture(args.file, args.list_limit)
    print(f"{args.file}: {len(cols)} routes listed above the level {z:g} ({time.perf_counter() - t0:.1f} s)")
    print("way columns bound status seconds")
    from solvers.exact.bnp.packing import CLIQUE_ROUNDS as R

    lim = args.mip_limit
    for way, fn in (
        ("reduce+cpsat rounds=0", lambda: _reduce_cpsat(cols, r, N, m, z, lim, 0)),
        (f"reduce+cpsat rounds={R}", lambda: _reduce_cpsat(cols, r, N, m, z, lim, R)),
        ("highs", lambda: _highs(cols, r, N, m, lim)),
    ):
        t = time.perf_counter()
        k, bound, status = fn()
        print(way, k, round(bound, 3), status, round(time.perf_counter() - t, 2), flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
