"""The set packing over the routes an enumeration listed (:mod:`.enumeration`): the pool is first reduced by its
own LP, then solved as a MIP, by CP-SAT where every reward is a multiple of a unit and by HiGHS otherwise.

**The reduction.** For row duals ``y`` (any sign) and a packing ``S`` of the pool's columns (node rows in
``[lo_i, 1]``, type rows in ``[0, m_t]``), ``v(S) = sum_{c in S} rc_c + sum_i y_i a_i(S) <= D(y) + sum_{c in S} rc_c``
with ``rc_c = r_c - y . a_c`` and ``D(y) = sum_i max(y_i hi_i, y_i lo_i)``. A solution worth at least the
target ``tau`` (better than the incumbent) has at most ``M`` routes, so each of them has
``rc_c >= tau - D(y) - (M - 1) max(0, max rc)``: the others are dropped, and ``D(y) + M max(0, max rc)`` bounds
every packing of the pool. This holds for any ``y``; the pool's LP optimum makes it strong. It is found by
pricing the pool by inspection (simplex rounds over a growing subset, :data:`LP_BATCH` columns a time), and its
duals are then taken from an interior point solve without crossover on the LP's columns (central optimal duals).
Rounds of clique cuts (sets of columns that pairwise share a node) tighten the LP and reduce the pool again.

**The MIP.** With a reward unit, CP-SAT (``linearization_level=2``, the workers of ``bnp``) maximises the
integer weights under the node rows as at-most-one (exactly-one where forced) constraints, the cliques, and the
objective at least the target: a proof of infeasibility says that no listed solution beats the incumbent. On the
pools of TOP p4.3.o and p4.2.g it proves in 10 and 60 s what HiGHS did not in more than three times a 120 s limit
(``python -m benchmarks.probes.enumeration_packing``: HiGHS's presolve is out of reach of its interrupt callbacks).
Without a unit the MIP stays HiGHS's, with its presolve and sub-MIP heuristics off for that reason.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numba import njit

from mssbcr import Deadline

from .._skeleton import interruptible, new_highs, run_highs

#: Columns the pool's LP starts with, and most columns one round of its pricing by inspection adds.
LP_BATCH = 3000
#: A column enters the pool's LP when its reduced prize is above this.
LP_PRICE_TOL = 1e-7
#: Rounds of clique cuts on the pool's LP; most cuts a round, most columns a cut is lifted to, and by how much a
#: clique's LP value must exceed 1.
CLIQUE_ROUNDS, CLIQUES_PER_ROUND, CLIQUE_MEMBERS, CLIQUE_VIOLATION = 8, 20, 600, 1e-3


def pool_matrix(cols: list[tuple[int, tuple[int, ...]]], N: int, T: int):
    """The ``(N + T) x K`` column matrix of ``cols`` (``(type, route)`` pairs) as a SciPy CSC matrix."""
    import scipy.sparse as sp

    starts = np.zeros(len(cols) + 1, dtype=np.int64)
    starts[1:] = np.cumsum([len(route) + 1 for _, route in cols])
    index = np.fromiter((v for t, route in cols for v in (*route, N + t)), dtype=np.int64, count=int(starts[-1]))
    return sp.csc_matrix((np.ones(index.size), index, starts), shape=(N + T, len(cols)))


def _lp(B, cost, lo, hi, sel: np.ndarray, ipm: bool, within: Deadline, log: bool, threads: int):
    """``(row duals, column values)`` of the LP ``max cost . x, lo <= B x <= hi, x >= 0`` over the columns
    ``sel``, or None when HiGHS does not end optimal."""
    import highspy

    h = new_highs(log)
    h.setOptionValue("output_flag", bool(log))
    h.setOptionValue("threads", int(threads))  # (as every HiGHS of the solve: its scheduler is shared)
    if ipm:
        h.setOptionValue("solver", "ipm")
        h.setOptionValue("run_crossover", "off")
    h.changeObjectiveSense(highspy.ObjSense.kMaximize)
    h.addRows(lo.size, lo, hi, 0, np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0))
    sub = B[:, sel].tocsc()
    h.addCols(sel.size, cost[sel], np.zeros(sel.size), np.full(sel.size, np.inf), sub.nnz,
              sub.indptr[:-1].astype(np.int32), sub.indices.astype(np.int32), sub.data)  # fmt: skip
    run_highs(h, max(0.05, within.remaining()) if within.limited else None)
    if h.getModelStatus() != highspy.HighsModelStatus.kOptimal:
        return None
    sol = h.getSolution()
    return np.asarray(sol.row_dual, dtype=float), np.asarray(sol.col_value, dtype=float)


def _lp_optimum(B, cost, lo, hi, sel: np.ndarray, ipm: bool, within: Deadline, log: bool, threads: int):
    """The LP of :func:`_lp` over every column of ``B``, priced by inspection from the columns ``sel``: ``(row
    duals, values of all columns, their reduced prizes, the columns it ended with)``, or None (time, HiGHS)."""
    while True:
        if within.expired():
            return None
        out = _lp(B, cost, lo, hi, sel, ipm, within, log, threads)
        if out is None:
            return None
        y, xs = out
        rc = cost - B.T @ y
        new = np.setdiff1d(np.flatnonzero(rc > LP_PRICE_TOL), sel)
        if new.size == 0:
            x = np.zeros(cost.size)
            x[sel] = xs
            return y, x, rc, sel
        sel = np.union1d(sel, new[np.argsort(-rc[new], kind="stable")][:LP_BATCH])


@njit(cache=True, nogil=True)
def _node_bits(indptr, indices, N):
    """Each column's node set as a bitset (``(K, W)`` words), from a CSC matrix's ``indptr, indices`` (rows
    ``< N``)."""
    K, W = indptr.size - 1, max(1, (N + 63) // 64)
    bits = np.zeros((K, W), dtype=np.uint64)
    for c in range(K):
        for p in range(indptr[c], indptr[c + 1]):
            i = indices[p]
            if i < N:
                bits[c, i >> 6] |= np.uint64(1) << np.uint64(i & 63)
    return bits


@njit(cache=True, nogil=True)
def _meets_all(bits, j, members, m):
    """Whether column ``j`` shares a node with each of ``members[:m]``."""
    for k in range(m):
        c = members[k]
        hit = False
        for w in range(bits.shape[1]):
            if bits[j, w] & bits[c, w]:
                hit = True
                break
        if not hit:
            return False
    return True


@njit(cache=True, nogil=True)
def _clique_cuts(bits, frac, xf, cand, max_cuts, max_members, eps):
    """Violated clique cuts: from each fractional column ``frac`` (by LP value ``xf``, largest first) not in an
    earlier cut's core, the greedy clique of fractional columns that pairwise share a node; where its value
    exceeds ``1 + eps`` and no node is common to all of it (a node row already holds that), it is lifted greedily
    over ``cand`` (best reduced prize first) to at most ``max_members`` columns. Returns ``(ptr, members)``: cut
    ``k`` is ``members[ptr[k]:ptr[k + 1]]``."""
    F, K, W = frac.size, bits.shape[0], bits.shape[1]
    members = np.empty(max_cuts * max_members, dtype=np.int64)
    ptr = np.zeros(max_cuts + 1, dtype=np.int64)
    seen = np.zeros(K, dtype=np.bool_)
    inq = np.zeros(K, dtype=np.bool_)
    core = np.empty(F, dtype=np.int64)
    n = 0
    for s in range(F):
        if n == max_cuts:
            break
        if seen[frac[s]]:
            continue
        core[0], q, w = frac[s], 1, xf[s]
        for f in range(F):
            if f != s and _meets_all(bits, frac[f], core, q):
                core[q] = frac[f]
                q += 1
                w += xf[f]
        if w <= 1.0 + eps:
            continue
        common = False
        for b in range(W):
            acc = bits[core[0], b]
            for k in range(1, q):
                acc &= bits[core[k], b]
            if acc:
                common = True
        if common:
            continue
        base = ptr[n]
        for k in range(q):
            members[base + k] = core[k]
            inq[core[k]] = True
            seen[core[k]] = True
        m = q
        for j in cand:
            if m >= max_members:
                break
            if not inq[j] and _meets_all(bits, j, members[base:], m):
                members[base + m] = j
                inq[j] = True
                m += 1
        for k in range(m):
            inq[members[base + k]] = False
        ptr[n + 1] = base + m
        n += 1
    return ptr[: n + 1], members[: ptr[n]]


def _separate(A, N: int, idx: np.ndarray, x: np.ndarray, rc: np.ndarray) -> list[np.ndarray]:
    """The clique cuts :func:`_clique_cuts` finds at the LP values ``x`` of the columns ``idx`` of ``A`` (the
    reduced prizes ``rc`` order the lifting): each as indices into ``idx``."""
    sub = A[:, idx].tocsc()
    bits = _node_bits(sub.indptr.astype(np.int64), sub.indices.astype(np.int64), N)
    frac = np.flatnonzero(x > 1e-6)
    frac = frac[np.argsort(-x[frac], kind="stable")]
    cand = np.argsort(-rc, kind="stable").astype(np.int64)
    ptr, members = _clique_cuts(
        bits, frac.astype(np.int64), x[frac], cand, CLIQUES_PER_ROUND, CLIQUE_MEMBERS, CLIQUE_VIOLATION
    )
    return [np.sort(members[ptr[k] : ptr[k + 1]]) for k in range(ptr.size - 1)]


def with_cuts(A, cliques: list[np.ndarray]):
    """``A`` with a row ``<= 1`` per clique (its columns' coefficient 1)."""
    import scipy.sparse as sp

    if not cliques:
        return A
    data = np.concatenate(cliques)
    ptr = np.concatenate([[0], np.cumsum([q.size for q in cliques])])
    C = sp.csr_matrix((np.ones(data.size), data, ptr), shape=(len(cliques), A.shape[1]))
    return sp.vstack([A, C]).tocsc()


def reduce_pool(
    A,
    cost: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    N: int,
    M: int,
    target: float,
    tol: float,
    within: Deadline,
    log: bool = False,
    threads: int = 1,
) -> tuple[float, np.ndarray, list[np.ndarray]] | None:
    """``(bound, keep, cliques)``: a bound on every packing of the pool worth at least ``target``, the mask of
    the columns that can be in one, and the clique cuts found (column indices of the pool, each a set of
    columns that pairwise share a node); None when its LP could not be solved in time (module docstring)."""
    order = np.argsort(-cost / np.maximum(1.0, np.asarray(A.sum(axis=0)).ravel()), kind="stable")
    keep = np.ones(cost.size, dtype=bool)
    cliques: list[np.ndarray] = []
    sel = np.sort(order[:LP_BATCH])
    bound = math.inf
    for rnd in range(CLIQUE_ROUNDS + 1):
        idx = np.flatnonzero(keep)
        B = with_cuts(A[:, idx], [np.searchsorted(idx, q) for q in cliques])
        lo_b = np.concatenate([lo, np.zeros(len(cliques))])
        hi_b = np.concatenate([hi, np.ones(len(cliques))])
        sub_sel = np.flatnonzero(np.isin(idx, sel))
        if sub_sel.size == 0:
            sub_sel = np.arange(min(idx.size, LP_BATCH))
        found = _lp_optimum(B, cost[idx], lo_b, hi_b, sub_sel, False, within, log, threads)
        if found is None:
            return None
        _, x, rc, last = found
        sel = idx[last]
        # the central duals reduce the pool (over the columns kept so far, with the cuts so far)
        central = _lp_optimum(B, cost[idx], lo_b, hi_b, last, True, within, log, threads)
        if central is None:
            return None
        y, _, rc, _ = central
        new = [] if rnd == CLIQUE_ROUNDS else _separate(A, N, idx, x, rc)  # (at the vertex: the centre meets none)
        D = float(np.maximum(y * hi_b, y * lo_b).sum())
        worst = max(0.0, float(rc.max()))
        bound = min(bound, D + M * worst)
        out = rc < target - D - (M - 1) * worst - tol
        keep[idx[out]] = False
        cliques = [q[keep[q]] for q in cliques + [idx[q] for q in new]]
        cliques = [q for q in cliques if q.size > 1]
        if not new or bound < target or not keep.any():
            break
    return bound, keep, cliques


def solve_cpsat(
    A,
    weights: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    N: int,
    target: int,
    workers: int,
    within: Deadline,
    cliques: list[np.ndarray] | None = None,
) -> tuple[str, np.ndarray | None, float]:
    """The packing of the columns of ``A`` (integer ``weights``) worth most, among those worth at least
    ``target``, by CP-SAT within ``within``: ``(status, chosen columns or None, bound on the weight)``, status
    ``"optimal"``, ``"feasible"``, ``"infeasible"`` (no packing reaches ``target``), ``"unknown"`` or
    ``"invalid"``. ``cliques``: sets of columns that pairwise share a node, each an at-most-one constraint."""
    import time

    from ortools.sat.python import cp_model

    model = cp_model.CpModel()
    K = A.shape[1]
    x = [model.NewBoolVar(f"c{c}") for c in range(K)]
    rows: list[list[Any]] = [[] for _ in range(A.shape[0])]
    for c in range(K):
        for i in A.indices[A.indptr[c] : A.indptr[c + 1]]:
            rows[int(i)].append(x[c])
    for i, row in enumerate(rows):
        if i < N and lo[i] >= 1.0:
            model.AddExactlyOne(row)
        elif i < N and len(row) > 1:
            model.AddAtMostOne(row)
        elif i >= N and len(row) > hi[i]:
            model.Add(sum(row) <= int(hi[i]))
    for q in cliques or []:
        model.AddAtMostOne([x[int(c)] for c in q])
    objective = sum(int(w) * v for w, v in zip(weights, x, strict=True))
    model.Add(objective >= int(target))
    model.Maximize(objective)
    solver = cp_model.CpSolver()
    p = solver.parameters
    p.num_workers = max(1, int(workers))
    p.linearization_level = 2
    p.catch_sigint_signal = False
    p.max_time_in_seconds = max(0.05, within.remaining() - 0.1) if within.limited else 1e9
    deadline = time.perf_counter() + within.remaining() if within.limited else None
    status = solver.StatusName(interruptible(lambda: solver.Solve(model), solver.StopSearch, deadline))
    if status in ("OPTIMAL", "FEASIBLE"):
        chosen = np.array([c for c in range(K) if solver.BooleanValue(x[c])], dtype=np.int64)
        bound = float(solver.ObjectiveValue()) if status == "OPTIMAL" else float(solver.BestObjectiveBound())
        return status.lower(), chosen, bound
    if status == "INFEASIBLE":
        return "infeasible", None, -math.inf
    if status == "UNKNOWN":
        return "unknown", None, float(solver.BestObjectiveBound())
    return "invalid", None, math.inf


def warm_up() -> None:
    """Compile the clique separation on a pool of four columns over three nodes (one type of two agents)."""
    cols = [(0, (0, 1)), (0, (1, 2)), (0, (0, 2)), (0, (0,))]
    A = pool_matrix(cols, 3, 1)
    bits = _node_bits(A.indptr.astype(np.int64), A.indices.astype(np.int64), 3)
    order = np.arange(4, dtype=np.int64)
    _clique_cuts(bits, order[:3], np.full(3, 0.5), order, 2, 4, CLIQUE_VIOLATION)
