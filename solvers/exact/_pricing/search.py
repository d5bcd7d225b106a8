"""The labelling searches of the pricing: one-directional (:func:`label_pricing`, also the restricted
heuristic pricing) and bidirectional (:func:`bidir_pricing`, forward and backward halves joined over every arc);
see :mod:`solvers.exact._pricing`."""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import literally, njit

from mssbcr._heap import heap_pop, heap_push

from .bounds import (
    _QPATH_EPS,
    NG_WALK,
    QPATH_BUCKETS,
    _bucket_width,
    _join_at,
    _join_table,
    _knap,
    _ng_nearest,
    _ng_state,
    _ngpath_table,
    _weights,
)
from .labels import (
    _assemble,
    _best,
    _bitsum,
    _cut_step,
    _dominated,
    _grow,
    _grow_sets,
    _masked,
    _new_segments,
    _new_store,
    _offer,
    _prize_bits,
    _reach_order,
    _seg_insert,
    _skip_rule,
    _store,
    _unreachable_sorted,
)


class Graph(NamedTuple):
    """The local graph of one pricing call, ``n`` vertices (see :mod:`solvers.exact._pricing`): costs from the
    start depot (``cs``), between vertices (``cc``; ``inf`` on the diagonal and on removed arcs) and to the end
    depot (``ce``); lower bounds on the length of any walk between vertices (``sp``), to the end (``tail``) and
    from the start (``head``); and the reduced prizes (``prize``). Every array C-contiguous float64."""

    cs: np.ndarray
    cc: np.ndarray
    ce: np.ndarray
    sp: np.ndarray
    tail: np.ndarray
    head: np.ndarray
    prize: np.ndarray


@njit(cache=True, nogil=True)
def _reverse(g):
    """The graph of the backward search: every arc turned round, start and end depots swapped."""
    return Graph(g.ce, np.ascontiguousarray(g.cc.T), g.cs, np.ascontiguousarray(g.sp.T), g.head, g.tail, g.prize)


def no_cuts(n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``cuts`` argument of the kernels without subset-row cuts: ``(cS (n, 1) zeros, sig (64,) zeros, cM (n, 1)
    ones)``."""
    return np.zeros((n, 1), dtype=np.uint64), np.zeros(64), np.full((n, 1), ~np.uint64(0), dtype=np.uint64)


def label_pricing(
    g, budget, thr, succ, nsucc, K, work_limit, max_labels, skip_delta, ng, stop, qbuckets=QPATH_BUCKETS, cuts=None
):
    """Best routes of prize > ``thr`` on the local graph ``g`` (a :class:`Graph`); see the module docstring.
    ``cuts``: ``(cS, sig, cM)``, the subset-row cuts (:func:`solvers.exact._pricing.cut_bits`; None: none).

    Returns ``(vals (K,), routes (K, >= n) padded with -1, count, ub, work, complete, labels stored)``;
    ``complete`` is False when the work or label limit stopped the search (``ub`` still bounds every route).
    """
    cS, sig, cM = no_cuts(g.cs.shape[0]) if cuts is None else cuts
    return _label_pricing(
        g, budget, thr, succ, nsucc, K, work_limit, max_labels, skip_delta, ng, stop, qbuckets, cS, sig, cM
    )


@njit(cache=True, nogil=True)
def _label_pricing(g, budget, thr, succ, nsucc, K, work_limit, max_labels, skip_delta, ng, stop, qbuckets, cS, sig, cM):
    """:func:`label_pricing` itself."""
    n = g.cs.shape[0]
    vals = np.full(K, -np.inf)
    ends = np.full(K, -1, dtype=np.int32)
    unused = np.full(K, -1, dtype=np.int32)
    W = max(1, (n + 63) // 64)
    pre = _prologue(g, n, W, budget, qbuckets, stop, ng, NG_WALK)
    if sig.max() > 0.0:  # (a constant flag: each case compiles its own search)
        found = _search(
            True, g, budget, np.inf, skip_delta, ng, vals, ends, unused, thr, False, work_limit, max_labels, stop,
            succ, nsucc, False, False, pre, cS, sig, cM, np.zeros((1, 1, 1)), -1, -1.0, False, _no_join(W)
        )  # fmt: skip
    else:
        found = _search(
            False, g, budget, np.inf, skip_delta, ng, vals, ends, unused, thr, False, work_limit, max_labels, stop,
            succ, nsucc, False, False, pre, cS, sig, cM, np.zeros((1, 1, 1)), -1, -1.0, False, _no_join(W)
        )  # fmt: skip
    lv, _lL, _lP, lB, lpar, lalive, _lU, _lV, _lC, count, pending, _kth, work, complete = found
    ub = _best(vals, thr)
    if not complete:
        for c in pending:
            if lalive[c] and lB[c] > ub:
                ub = lB[c]
    out_vals, routes, m = _assemble(vals, ends, unused, lv, lpar, lv, lpar, n)
    return out_vals, routes, m, ub, work, complete, count


# --------------------------------------------------------------------------------------------- bidirectional


@njit(cache=True, nogil=True)
def _prologue(g, n, W, budget, qbuckets, stop, ng, walk):
    """What a search computes once: the positive-prize bitset and prizes (:func:`_prize_bits`), the knapsack's
    weights and order (:func:`_weights`), the ng-path table (:func:`_ngpath_table`, over the ``walk`` nearest of
    each ng-neighbourhood ``ng``; the pricing's :data:`NG_WALK`), its last bucket and those neighbours."""
    pos, ppos = _prize_bits(g.prize, n, W)
    weight, order, minout, minin_end = _weights(g.cs, g.cc, g.ce, g.prize)
    N = _ng_nearest(g.cc, ng, walk)
    qF, qdelta = _ngpath_table(g.cc, g.ce, g.prize, budget, qbuckets, stop, N)
    return pos, ppos, weight, order, minout, minin_end, qF, qdelta, qF.shape[2] - 1, N


@njit(cache=True, nogil=True)
def _symmetric(g):
    """Whether ``g`` is its own reverse (:func:`_reverse`) in what :func:`_prologue` reads: ``cc`` equal to its
    transpose and the same costs from the start depot as to the end."""
    n = g.cs.shape[0]
    for v in range(n):
        if g.cs[v] != g.ce[v]:
            return False
        for u in range(v + 1, n):
            if g.cc[v, u] != g.cc[u, v]:
                return False
    return True


@njit(cache=True, nogil=True)
def _state_bounds(q, qF, qN, kq, hT, hK, hdelta, x, U, half, L1):
    """``q`` lowered to the ng-path table's entry (bucket ``kq``) and the join table's for the memory state that a
    label at ``x`` with set ``U`` has (:func:`_ng_state`); ``q`` as it is without memory columns."""
    if qN.shape[1] > 0:
        st = _ng_state(qN, x, U)
        if kq >= 0:
            q = min(q, max(qF[x, st, kq], 0.0))
        q = min(q, _join_at(hT, hK, hdelta, x, st, half, L1))
    return q


# the binary heap of the labels to extend (shortest first), shared with the street network's Dijkstra
_heap_push = njit(cache=True)(heap_push)  # (as the network compiles them: one cache entry per signature)
_heap_pop = njit(cache=True)(heap_pop)


@njit(cache=True, nogil=True)
def _drop_done(hk, hi, hs, lalive, lB, kth):
    """Pop the labels at the top of the heap that are dead or whose bound no longer beats ``kth``; the size."""
    while hs > 0 and (not lalive[hi[0]] or lB[hi[0]] <= kth):
        _, _, hs = _heap_pop(hk, hi, hs)
    return hs


@njit(cache=True, nogil=True)
def _qpath_at(qF, qdelta, qK, x, budget, L1):
    """``(bucket, bound >= 0)`` of the ng-path table for a label at ``x`` of length ``L1``, with no vertex of its
    memory known (the state any label may take); ``(-1, inf)`` without the table."""
    if qdelta > 0.0:
        kq = min(qK, int(np.floor((budget - L1) / qdelta + _QPATH_EPS)))
        if kq >= 0:
            return kq, max(qF[x, 0, kq], 0.0)
    return -1, np.inf


# a hand-laid numba kernel, kept as written (the formatter would spread it over 97 lines)
# fmt: off
@njit(cache=True, nogil=True)
def _search(anycut, g, budget, half, skip_delta, ng, kv, kf, kb, kth0, backward, work_limit, max_labels, stop, succ,
            nsucc, full, track_v, pre, cS, sig, cM, hT, hK, hdelta, joining, fj):
    """The labelling on ``g`` (``ng``, cuts ``cS, sig``, parities ``lC``: module docstring): labels up to ``half``
    from the depot, a route closed at creation entered into the K best ``kv`` (``backward``: as a backward half);
    to every vertex from the depot or when ``full``, else to ``succ[v, :nsucc]``; ``track_v``: visits apart from
    ``U``; ``pre``: :func:`_prologue`; ``hT, hK, hdelta``: join bound; ``joining``: join ``fj`` (:func:`_join_one`)."""
    cs, cc, ce, sp, tail, prize, n = g.cs, g.cc, g.ce, g.sp, g.tail, g.prize, g.cs.shape[0]
    W, one = max(1, (n + 63) // 64), np.uint64(1)
    pos, ppos, weight, order, minout, minin_end, qF, qdelta, qK, qN = pre
    skip, nskip, pos = _skip_rule(anycut, pos, ppos, prize, cM, sig, n, skip_delta)  # (and RELAXED)
    uord, uval = _reach_order(sp, tail, n)
    cap, first = 1024, True
    lv, lL, lP, lB, lpar, lalive, lU, lV = _new_store(cap, W, track_v)
    lC, Cnew, zeroC = np.empty((cap, cS.shape[1]), np.uint64), np.zeros(cS.shape[1], np.uint64), np.zeros_like(cS[0])
    literally(anycut)  # (a constant: without a cut dual the parities stay 0 and nothing below touches them)
    hk, hi, hs = np.empty(cap), np.empty(cap, dtype=np.int32), 0  # the labels to extend, shortest first
    s0, sn, sc, sL, sP, sI, send = _new_segments(n, 16)
    count, kth, work, complete, ptr = 0, kth0, 0, True, -1
    Unew, Vnew, zeroW = np.empty(W, dtype=np.uint64), np.empty(W, dtype=np.uint64), np.zeros(W, dtype=np.uint64)
    while True:
        if first:
            v0, L0, P0, U0, V0, C0 = -1, 0.0, 0.0, zeroW, zeroW, zeroC
            first = False
        else:
            hs = _drop_done(hk, hi, hs, lalive, lB, kth)
            if hs == 0:
                break
            ptr = hi[0]
            if work > work_limit or count >= max_labels or stop[0] != 0:
                complete = False
                break
            _, _, hs = _heap_pop(hk, hi, hs)
            v0, L0, P0, U0, C0, V0 = lv[ptr], lL[ptr], lP[ptr], lU[ptr], lC[ptr], (lV[ptr] if track_v else V0)
        every = v0 < 0 or full
        for k in range(n if every else nsucc):
            x = k if every else succ[v0, k]
            if (U0[x >> 6] >> np.uint64(x & 63)) & one:
                continue
            L1 = cs[x] if v0 < 0 else L0 + cc[v0, x]
            work += 1
            if not L1 <= half or not L1 + tail[x] <= budget:
                continue
            P1 = P0 + prize[x] - (_cut_step(C0, cS, cM, x, sig, Cnew) if anycut else 0.0)  # (an even parity pays)
            kq, q = _qpath_at(qF, qdelta, qK, x, budget, L1)
            q = min(q, _join_at(hT, hK, hdelta, x, 0, half, L1))
            if P1 + q + 1e-11 * (abs(P1) + q + 1.0) <= kth:  # the q-path bound alone first: no set needed
                continue
            _masked(Unew, U0, ng, x, W)
            if track_v:
                _masked(Vnew, V0, ng, x, W)
            _unreachable_sorted(Unew, x, L1, sp, tail, budget, uord, uval)
            work += n // 8 + 1
            q = _state_bounds(q, qF, qN, kq, hT, hK, hdelta, x, Unew, half, L1)
            rest = min(_knap(order, prize, weight, Unew, budget - L1 - 0.5 * (minout[x] + minin_end)), q)
            B1 = P1 + rest + 1e-11 * (abs(P1) + rest + 1.0)  # bounds sum in another order: a margin
            if B1 <= kth:
                continue
            dominated, dwork = _dominated(x, L1, P1, Unew, Cnew, s0, sn, sL, sP, sI, lU, lC, sig, lalive, W, skip,
                                          nskip, pos, ppos, anycut)
            work += dwork
            if dominated:
                continue
            if count >= cap:
                lv, lL, lP, lB, lpar, lalive, hk, hi = _grow(lv, lL, lP, lB, lpar, lalive, hk, hi)
                lU, lV, lC = _grow_sets(lU), (_grow_sets(lV) if track_v else lV), _grow_sets(lC)
                if ptr >= 0:  # the label being extended, in the new store
                    U0, V0, C0 = lU[ptr], (lV[ptr] if track_v else V0), lC[ptr]
                cap = 2 * cap
            c = count
            count += 1
            _store(c, x, L1, P1, B1, ptr, Unew, lv, lL, lP, lB, lpar, lalive, lU, Cnew, lC)
            sL, sP, sI, send = _seg_insert(x, L1, P1, c, s0, sn, sc, sL, sP, sI, send)
            if track_v:
                lV[c, :] = Vnew
            hs = _heap_push(hk, hi, hs, L1, c)
            if P1 > kth and L1 + ce[x] <= budget:  # a closed route: the forward (or backward) half of a pair
                kth = _offer(kv, kf, kb, kth, P1, -1 if backward else c, c if backward else -1)
            if joining:  # joined with the forward labels at once: the threshold rises during the search
                kth, work = _join_one(x, L1, P1, Vnew, Cnew, c, cc, budget, fj, kv, kf, kb, kth, work, sig, anycut)
    return lv, lL, lP, lB, lpar, lalive, lU, lV, lC, count, hi[:hs].copy(), kth, work, complete
# fmt: on


@njit(cache=True, nogil=True)
def _by_vertex(bv, bP, balive, bcount, n):
    """The live backward labels grouped by vertex, best prize first: ``(start (n+1,), labels, best prize per
    vertex)``; vertex ``v``'s labels are ``labels[start[v]:start[v + 1]]``."""
    bstart = np.zeros(n + 1, dtype=np.int64)
    for c in range(bcount):
        if balive[c]:
            bstart[bv[c] + 1] += 1
    for v in range(n):
        bstart[v + 1] += bstart[v]
    fill = bstart[:n].copy()
    blist = np.empty(bstart[n], dtype=np.int64)
    for c in range(bcount):
        if balive[c]:
            blist[fill[bv[c]]] = c
            fill[bv[c]] += 1
    bmax = np.full(n, -np.inf)
    for v in range(n):
        seg = blist[bstart[v] : bstart[v + 1]]
        if seg.shape[0]:
            o = np.argsort(-bP[seg])
            blist[bstart[v] : bstart[v + 1]] = seg[o]
            bmax[v] = bP[blist[bstart[v]]]
    return bstart, blist, bmax


@njit(cache=True, nogil=True)
def _no_join(W):
    """The ``fj`` argument of :func:`_search` when it joins nothing (every array empty)."""
    return (
        np.zeros(1, dtype=np.int64),
        np.zeros(0, dtype=np.int64),
        np.zeros(0),
        np.zeros(0),
        np.zeros(0),
        np.zeros((1, W), dtype=np.uint64),
        np.zeros((1, 1), dtype=np.uint64),
    )


@njit(cache=True, nogil=True)
def _forward_join(fv, fL, fP, falive, fU, fC, fcount, n):
    """The complete forward search's live labels as :func:`_join_one` reads them: ``(start, labels, best prize per
    vertex, lengths, prizes, sets, cut parities)``, each vertex's labels best prize first (:func:`_by_vertex`)."""
    fstart, flist, fmax = _by_vertex(fv, fP, falive, fcount, n)
    return fstart, flist, fmax, fL, fP, fU, fC


@njit(cache=True, nogil=True)
def _join_one(x, Lb, Pb, bV, bC, b, cc, budget, fj, kv, kf, kb, kth, work, sig, anycut):
    """Join the new backward label ``b`` (at ``x``, length ``Lb``, prize ``Pb``, visited set ``bV``, cut parities
    ``bC``) with every live forward label ``fj`` (:func:`_forward_join`) over each arc ``u -> x`` of the route
    (``cc`` is the backward graph: ``cc[x, u]``), as :func:`_join` does for all pairs at the end: disjoint sets,
    within ``budget``, a cut odd on both halves paid once more. Returns ``(kth, work)``, the work added to ``work``."""
    fstart, flist, fmax, fL, fP, fU, fC = fj
    W = bV.shape[0]
    for u in range(fmax.shape[0]):
        c = cc[x, u]
        if Pb + fmax[u] <= kth or not Lb + c <= budget:
            continue
        for q in range(fstart[u], fstart[u + 1]):
            f = flist[q]
            work += 1
            if fP[f] + Pb <= kth:
                break
            if not fL[f] + c + Lb <= budget:
                continue
            ok = True
            for w in range(W):
                if fU[f, w] & bV[w]:
                    ok = False
                    break
            if ok:
                val = fP[f] + Pb - (_bitsum(fC[f], bC, sig, False) if anycut else 0.0)
                if val > kth:
                    kth = _offer(kv, kf, kb, kth, val, f, b)
    return kth, work


@njit(cache=True, nogil=True)
def _join(
    fv,
    fL,
    fP,
    fB,
    falive,
    fU,
    fC,
    fcount,
    bv,
    bL,
    bP,
    bV,
    bC,
    sig,
    balive,
    bcount,
    cc,
    budget,
    kv,
    kf,
    kb,
    kth,
    work,
    work_limit,
    stop,
):
    """Join every live forward label with the backward labels over each arc (disjoint visited sets, within
    ``budget``), entering the joins into the K best (a cut both halves visited an odd number of times pays its
    dual once more). Returns ``(kth, work, joined)``; ``joined`` is False when
    the work limit or ``stop`` ended the join early."""
    n = cc.shape[0]
    W = fU.shape[1]
    bstart, blist, bmax = _by_vertex(bv, bP, balive, bcount, n)
    anycut = sig.max() > 0.0
    for f in range(fcount):
        if not falive[f] or fB[f] <= kth:
            continue
        if work > work_limit or stop[0] != 0:
            return kth, work, False
        u = fv[f]
        Lf = fL[f]
        Pf = fP[f]
        for v in range(n):
            cuv = cc[u, v]
            if Pf + bmax[v] <= kth or not Lf + cuv <= budget:
                continue
            if (fU[f, v >> 6] >> np.uint64(v & 63)) & np.uint64(1):
                continue
            for q in range(bstart[v], bstart[v + 1]):
                b = blist[q]
                work += 1
                if Pf + bP[b] <= kth:
                    break
                if not Lf + cuv + bL[b] <= budget:
                    continue
                ok = True
                for w in range(W):
                    if fU[f, w] & bV[b, w]:
                        ok = False
                        break
                if ok:
                    val = Pf + bP[b] - (_bitsum(fC[f], bC[b], sig, False) if anycut else 0.0)
                    if val > kth:
                        kth = _offer(kv, kf, kb, kth, val, f, b)
    return kth, work, True


# a hand-laid numba kernel, kept as written (the formatter would spread it over 97 lines)
# fmt: off
@njit(cache=True, nogil=True)
def _halves(anycut, g, budget, half_f, half_b, skip_delta, ng, kv, kf, kb, thr, wl, work_limit, max_labels, stop,
            qbuckets, cS, sig, cM, join_bound):
    """The forward search (work ``wl`` at most) and then the backward one of :func:`_bidir_pricing` (the rest of
    ``work_limit``), each up to ``max_labels``, sharing the K best; ``anycut``: a constant, as in :func:`_search`."""
    literally(anycut)
    n = g.cs.shape[0]
    every = np.zeros((1, 1), dtype=np.int64)  # no successor lists: every vertex follows every vertex
    W = max(1, (n + 63) // 64)
    pre = _prologue(g, n, W, budget, qbuckets, stop, ng, NG_WALK)
    fwd = _search(anycut, g, budget, half_f, skip_delta, ng, kv, kf, kb, thr, False, wl, max_labels, stop, every, n,
                  True, True, pre, cS, sig, cM, np.zeros((1, 1, 1)), -1, -1.0, False, _no_join(W))
    gr = _reverse(g)
    if not _symmetric(g):  # (a symmetric graph is its own reverse: the same tables)
        pre = _prologue(gr, n, W, budget, qbuckets, stop, ng, NG_WALK)
    hdelta = _bucket_width(g.cc, budget, qbuckets) if join_bound and fwd[13] else -1.0
    hT, hK = _join_table(fwd[0], fwd[1], fwd[2], fwd[9], gr, budget - half_b, half_b, hdelta, stop, pre[9])
    joining = join_bound and fwd[13]  # (a complete forward search: every pair is met when its backward label is)
    fj = _forward_join(fwd[0], fwd[1], fwd[2], fwd[5], fwd[6], fwd[8], fwd[9], n) if joining else _no_join(W)
    bwd = _search(anycut, gr, budget, half_b, skip_delta, ng, kv, kf, kb, fwd[11], True,
                  work_limit - fwd[12] - wl, max_labels, stop, every, n, True, True, pre, cS, sig, cM, hT, hK,
                  hdelta, joining, fj)
    return fwd, bwd, joining


def bidir_pricing(
    g, budget, thr, K, work_limit, max_labels, skip_delta, ng, stop, qbuckets=QPATH_BUCKETS, cuts=None, join_bound=True
):
    """Exact pricing by bidirectional labelling (forward and backward labels up to half the budget, then
    joined over every arc); the same contract as :func:`label_pricing` with every successor allowed.
    ``join_bound``: once the forward search is complete, each backward label is joined with the forward labels
    when it is stored (:func:`_join_one`: the K-th best rises during the backward search, not only in a join at
    the end) and is cut by their join bound too (:func:`_join_table`; that one needs ``qbuckets > 0``).
    """
    cS, sig, cM = no_cuts(g.cs.shape[0]) if cuts is None else cuts
    return _bidir_pricing(
        g, budget, thr, K, work_limit, max_labels, skip_delta, ng, stop, qbuckets, cS, sig, cM, join_bound
    )


@njit(cache=True, nogil=True)
def _bidir_pricing(g, budget, thr, K, work_limit, max_labels, skip_delta, ng, stop, qbuckets, cS, sig, cM, join_bound):
    """:func:`bidir_pricing` itself.

    Every route of length <= ``budget`` splits at its arc ``(u, v)`` where the forward length first exceeds
    ``budget / 2``: the prefix up to ``u`` is a forward label of length <= budget/2, the suffix from ``v`` a
    backward one shorter than budget/2 (or the route is closed by one side alone). Dominance on either side
    keeps a label whose join is at least as good: a dominating prefix's set ``U`` is within the dominated
    one's, so it meets the suffix's visited nodes no more than the dominated prefix did.
    """
    n = g.cs.shape[0]
    kv = np.full(K, -np.inf)
    kf = np.full(K, -1, dtype=np.int32)
    kb = np.full(K, -1, dtype=np.int32)
    half_f = 0.5 * budget
    half_b = 0.5 * budget * (1.0 + 1e-12) + 1e-300
    wl = work_limit // 3
    if sig.max() > 0.0:  # (a constant flag: each case compiles its own searches)
        fwd, bwd, joining = _halves(True, g, budget, half_f, half_b, skip_delta, ng, kv, kf, kb, thr, wl, work_limit,
                           max_labels // 2, stop, qbuckets, cS, sig, cM, join_bound)
    else:
        fwd, bwd, joining = _halves(False, g, budget, half_f, half_b, skip_delta, ng, kv, kf, kb, thr, wl, work_limit,
                           max_labels // 2, stop, qbuckets, cS, sig, cM, join_bound)
    fv, fL, fP, fB, fpar, falive, fU, _fV, fC, fcount, _fptr, _kth, wf, cf = fwd
    bv, bL, bP, bB, bpar, balive, _bU, bV, bC, bcount, _bptr, kth, wb, cb = bwd
    work = wf + wb
    complete = cf and cb
    joined = complete and joining  # every pair was joined as its backward label was stored
    if complete and not joining:
        kth, work, joined = _join(fv, fL, fP, fB, falive, fU, fC, fcount, bv, bL, bP, bV, bC, sig, balive, bcount,
                                  g.cc, budget, kv, kf, kb, kth, work, work_limit, stop)
    ub = _best(kv, thr)
    if not joined:
        complete = False
        for f in range(fcount):
            if falive[f] and fB[f] > ub:
                ub = fB[f]
        for c in range(bcount):  # a route closed by the backward side alone
            if balive[c] and bB[c] > ub:
                ub = bB[c]
    out_vals, routes, m = _assemble(kv, kf, kb, fv, fpar, bv, bpar, n)
    return out_vals, routes, m, ub, work, complete, fcount + bcount
# fmt: on
