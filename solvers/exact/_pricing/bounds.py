"""Completion bounds of the pricing labels: the fractional knapsack over the unreached prizes (with its
weights, :func:`_weights`) and the q-path table of 2-cycle-free walks to the end depot (:func:`_qpath_table`)."""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _knap(order, prize, weight, U, cap):
    """Fractional knapsack over positive-prize vertices (in ``order``: best ratio first) outside ``U``."""
    if cap < 0.0:
        return 0.0
    acc = 0.0
    for k in range(order.shape[0]):
        v = order[k]
        if (U[v >> 6] >> np.uint64(v & 63)) & np.uint64(1):
            continue
        w = weight[v]
        if w <= cap:
            acc += prize[v]
            cap -= w
        else:
            acc += prize[v] * (cap / w)
            break
    return acc


@njit(cache=True, nogil=True)
def _two_cheapest(first, first_at, costs):
    """``(cheapest, where, second cheapest)`` of ``first`` (at index ``first_at``) and ``costs[u]`` (at ``u``),
    taken in that order (ties keep the earlier one)."""
    c1 = first
    at = first_at
    c2 = np.inf
    for u in range(costs.shape[0]):
        c = costs[u]
        if c < c1:
            c2 = c1
            c1 = c
            at = u
        elif c < c2:
            c2 = c
    return c1, at, c2


@njit(cache=True, nogil=True)
def _weights(cs, cc, ce, prize):
    """Knapsack weights of the completion bound: ``w_v = min over predecessor p != successor s of
    (c(p, v) + c(v, s)) / 2`` (p may be the start depot, s the end depot: distinct vertices even at one
    location), a lower bound on the length a path's visit to ``v`` takes when each arc is split half to its
    tail and half to its head. Returns ``(weights, positive-prize vertices by ratio, min out-arc, min in-arc
    of the end depot)``."""
    n = cs.shape[0]
    weight = np.empty(n)
    minout = np.empty(n)
    for v in range(n):
        i1, i1a, i2 = _two_cheapest(cs[v], -1, cc[:, v])  # arcs into v: from the start depot or a vertex
        o1, o1a, o2 = _two_cheapest(ce[v], -2, cc[v])  # arcs out of v: to the end depot or a vertex
        minout[v] = o1
        if i1a != o1a:
            weight[v] = 0.5 * (i1 + o1)
        else:
            weight[v] = 0.5 * min(i1 + o2, i2 + o1)
    minin_end = np.inf
    for v in range(n):
        if ce[v] < minin_end:
            minin_end = ce[v]
    if not minin_end < np.inf:
        minin_end = 0.0
    ratio = np.empty(n)
    npos = 0
    for v in range(n):
        if prize[v] > 0.0 and weight[v] < np.inf:
            npos += 1
            ratio[v] = np.inf if weight[v] <= 0.0 else prize[v] / weight[v]
        else:
            ratio[v] = -1.0
    order = np.argsort(-ratio)[:npos]
    return weight, order, minout, minin_end


#: Length buckets of the q-path completion bound (:func:`_qpath_table`); 0 turns it off.
QPATH_BUCKETS = 256
#: Slack in the bucket arithmetic: arc weights are rounded down after subtracting it and a remaining length's
#: bucket rounded down after adding it, so float error in the divisions can only loosen the bound.
_QPATH_EPS = 1e-6


@njit(cache=True, nogil=True)
def _qpath_table(cc, ce, prize, budget, buckets, stop):
    """The q-path completion bound: ``F[v, k]``, an upper bound on the prize a walk from ``v`` to the end depot
    collects after ``v`` (vertices may repeat, but never ``u, w, u``: 2-cycle elimination) when its length is
    at most ``(k + eps) * delta``, and ``delta`` (``F`` is None-like and ``delta <= 0`` when the bound is off).

    Lengths are measured in buckets of ``delta = budget / buckets``: an arc weighs
    ``floor(c / delta - eps)`` (at most its length in buckets), and a walk of length ``<= r`` weighs at most
    ``floor(r / delta + eps)`` buckets, so every walk that fits is counted: a relaxation. Every elementary (and
    ng-) completion of a label is such a walk, so ``P + F[x, k]`` bounds it whatever the label's set ``U``. The
    bound needs every arc to weigh at least one bucket (a zero-weight cycle could be walked for ever); when the
    shortest arc is shorter than a bucket, ``delta`` shrinks to it, and below ``budget / (8 buckets)`` the bound
    is off. ``F[v, k]`` keeps the best value and the best over a different first vertex (``F2``), the standard
    2-cycle elimination of Christofides, Mingozzi & Toth (1981). The table costs ``O(K n^2)`` (seconds at a few
    hundred vertices): once ``stop[0]`` is set it is abandoned and the bound is off (no pruning, still valid),
    so a pricing call asked to stop returns within milliseconds."""
    n = ce.shape[0]
    off = (np.zeros((1, 1)), -1.0)
    if buckets <= 0 or n == 0 or not budget > 0.0:
        return off
    shortest = np.inf
    for v in range(n):
        for w in range(n):
            if v != w and cc[v, w] < shortest:
                shortest = cc[v, w]
    delta = budget / buckets
    if shortest < delta:
        delta = shortest
    if not delta >= budget / (8.0 * buckets) or not delta > 0.0:
        return off
    K = int(budget / delta + _QPATH_EPS)  # every remaining length's bucket is <= K (see the docstring)
    if K > 8 * buckets:
        return off
    big = K + 1
    W = np.empty((n, n), dtype=np.int64)
    for v in range(n):
        for w in range(n):
            c = cc[v, w]
            if v == w or not c < np.inf:
                W[v, w] = big
            else:
                W[v, w] = max(1, int(np.floor(c / delta - _QPATH_EPS)))
    wE = np.empty(n, dtype=np.int64)
    for v in range(n):
        wE[v] = max(0, int(np.floor(ce[v] / delta - _QPATH_EPS))) if ce[v] < np.inf else big
    neg = -np.inf
    F1 = np.full((n, K + 1), neg)
    F1at = np.full((n, K + 1), -1, dtype=np.int64)
    F2 = np.full((n, K + 1), neg)
    for k in range(K + 1):
        if stop[0] != 0:
            return off
        for v in range(n):
            b1 = 0.0 if wE[v] <= k else neg  # end the walk at v
            at = -2
            b2 = neg
            for u in range(n):
                w = W[v, u]
                if w > k:
                    continue
                r = k - w
                f = F1[u, r] if F1at[u, r] != v else F2[u, r]  # from u, not straight back to v
                if f == neg:
                    continue
                val = prize[u] + f
                if val > b1:
                    if at != u:
                        b2 = b1
                    b1 = val
                    at = u
                elif val > b2 and u != at:
                    b2 = val
            F1[v, k] = b1
            F1at[v, k] = at
            F2[v, k] = b2
    return F1, delta
