"""Numba kernels of the routing primitives (the one routing kernel of the toolkit).

Conventions shared by every function here:

- ``dist`` is an ``(L, L)`` float64 matrix of location-to-location distances; it may be asymmetric.
- A *tour* is an int64 array of location indices without depots; agent ``j`` travels
  ``start -> tour[0] -> ... -> tour[-1] -> end``. An empty tour has length 0 (the agent stays idle).
- A *route* is the tour with its depots, ``[start, *tour, end]`` (length ``n + 2``); the local searches work
  on routes in place.
- Deltas are exact for any matrix: reversing a segment (2-opt, reversed or-opt) adds the difference between
  the segment's backward and forward internal lengths, read from prefix sums. On a symmetric matrix that
  difference is exactly 0 (the same additions in the same order), so no separate symmetric path is needed.

The functions are compiled lazily with numba's on-disk cache where one can be written (:func:`njit_cached`;
the cache makes later processes start fast), or run interpreted for a process's first small calls
(:mod:`solvers.routing.jit`). ``mssbcr.solve`` compiles or loads them before its clock starts
(the methods' warm-ups, :mod:`solvers.heuristics.warmup`), so compilation is never charged to a time limit.
"""

from __future__ import annotations

import numpy as np

from .jit import njit_cached

#: A move is applied only if it shortens the route by more than ``IMPROVE_EPS * (1 + route length)``; this
#: keeps floating-point noise from cycling the local searches.
IMPROVE_EPS = 1e-10

CHEAPEST, FARTHEST, NEAREST = 0, 1, 2


@njit_cached
def tour_length_nb(dist, start, end, tour):
    """Length of ``start -> tour -> end``; 0.0 for an empty tour."""
    n = tour.shape[0]
    if n == 0:
        return 0.0
    s = dist[start, tour[0]]
    for t in range(n - 1):
        s += dist[tour[t], tour[t + 1]]
    return s + dist[tour[n - 1], end]


@njit_cached
def route_length_nb(dist, route, m):
    """Length of the first ``m`` entries of ``route`` (depots included); 0.0 when ``m <= 2``."""
    if m <= 2:
        return 0.0
    s = 0.0
    for t in range(m - 1):
        s += dist[route[t], route[t + 1]]
    return s


@njit_cached
def make_route_nb(start, end, tour):
    """``[start, *tour, end]`` as a new int64 array."""
    n = tour.shape[0]
    r = np.empty(n + 2, dtype=np.int64)
    r[0] = start
    for t in range(n):
        r[t + 1] = tour[t]
    r[n + 1] = end
    return r


@njit_cached
def _prefix(dist, r, m, F, B):
    """Forward ``F[k] = sum_{t<k} d[r_t, r_{t+1}]`` and backward ``B[k] = sum_{t<k} d[r_{t+1}, r_t]``."""
    F[0] = 0.0
    B[0] = 0.0
    for t in range(m - 1):
        F[t + 1] = F[t] + dist[r[t], r[t + 1]]
        B[t + 1] = B[t] + dist[r[t + 1], r[t]]


@njit_cached
def _lengths(dist, r, m):
    """``(F, B, eps)`` of the route ``r[:m]``: its prefix lengths ``F`` and reversed-prefix lengths ``B``
    (:func:`_prefix`) and the smallest gain that counts as an improvement."""
    F = np.empty(m, dtype=np.float64)
    B = np.empty(m, dtype=np.float64)
    _prefix(dist, r, m, F, B)
    return F, B, IMPROVE_EPS * (1.0 + F[m - 1])


@njit_cached
def two_opt_route_nb(dist, r, m):
    """First-improvement 2-opt on ``r[:m]`` in place (depots ``r[0]``, ``r[m-1]`` fixed). True if improved.

    Reversing ``r[i..j]`` changes the length by
    ``d[r_{i-1}, r_j] + d[r_i, r_{j+1}] - d[r_{i-1}, r_i] - d[r_j, r_{j+1}] + (B_j - B_i) - (F_j - F_i)``.
    """
    n = m - 2
    if n < 2:
        return False
    F, B, eps = _lengths(dist, r, m)
    any_improved = False
    improved = True
    while improved:
        improved = False
        for i in range(1, n):
            a = r[i - 1]
            for j in range(i + 1, n + 1):
                b = r[i]
                c = r[j]
                e = r[j + 1]
                delta = dist[a, c] + dist[b, e] - dist[a, b] - dist[c, e] + (B[j] - B[i]) - (F[j] - F[i])
                if delta < -eps:
                    lo, hi = i, j
                    while lo < hi:
                        tmp = r[lo]
                        r[lo] = r[hi]
                        r[hi] = tmp
                        lo += 1
                        hi -= 1
                    _prefix(dist, r, m, F, B)
                    improved = True
                    any_improved = True
    return any_improved


@njit_cached
def _move_segment(r, m, i, k, a, reverse, buf):
    """Move ``r[i:i+k]`` to after ``r[a]`` (``a`` outside ``[i-1, i+k-1]``), reversed if asked. In place."""
    seg = buf[:k]
    for t in range(k):
        seg[t] = r[i + k - 1 - t] if reverse else r[i + t]
    if a >= i + k:
        # shift r[i+k..a] left by k, then put the segment after it
        for t in range(i + k, a + 1):
            r[t - k] = r[t]
        base = a - k + 1
    else:
        # a <= i-2: shift r[a+1..i-1] right by k
        for t in range(i - 1, a, -1):
            r[t + k] = r[t]
        base = a + 1
    for t in range(k):
        r[base + t] = seg[t]


@njit_cached
def or_opt_route_nb(dist, r, m):
    """First-improvement or-opt on ``r[:m]`` in place: move a segment of 1..3 nodes elsewhere, either
    orientation. True if improved."""
    n = m - 2
    if n < 2:
        return False
    buf = np.empty(3, dtype=np.int64)
    F, B, eps = _lengths(dist, r, m)
    any_improved = False
    improved = True
    while improved:
        improved = False
        for k in range(1, 4):
            if k >= n:
                break
            i = 1
            while i + k - 1 <= n:
                p = r[i - 1]
                q = r[i + k]
                s0 = r[i]
                s1 = r[i + k - 1]
                gain = dist[p, s0] + dist[s1, q] - dist[p, q]
                rev_int = (B[i + k - 1] - B[i]) - (F[i + k - 1] - F[i])
                best = -eps
                best_a = -1
                best_rev = False
                for a in range(0, m - 1):
                    if i - 1 <= a <= i + k - 1:
                        continue
                    u = r[a]
                    v = r[a + 1]
                    duv = dist[u, v]
                    d_fwd = dist[u, s0] + dist[s1, v] - duv - gain
                    if d_fwd < best:
                        best = d_fwd
                        best_a = a
                        best_rev = False
                    if k > 1:
                        d_rev = dist[u, s1] + dist[s0, v] - duv + rev_int - gain
                        if d_rev < best:
                            best = d_rev
                            best_a = a
                            best_rev = True
                if best_a >= 0:
                    _move_segment(r, m, i, k, best_a, best_rev, buf)
                    _prefix(dist, r, m, F, B)
                    improved = True
                    any_improved = True
                i += 1
    return any_improved


@njit_cached
def improve_route_nb(dist, r, m, max_iter):
    """Alternate 2-opt and or-opt on ``r[:m]`` until neither improves (or ``max_iter`` rounds, < 0 = no
    limit). Returns the number of rounds that improved."""
    rounds = 0
    while max_iter < 0 or rounds < max_iter:
        a = two_opt_route_nb(dist, r, m)
        b = or_opt_route_nb(dist, r, m)
        if not (a or b):
            break
        rounds += 1
    return rounds


@njit_cached
def _xorshift(state):
    """One step of a 64-bit xorshift generator: the new state, which is also the value drawn."""
    x = state
    x ^= (x << np.uint64(13)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    x ^= x >> np.uint64(7)
    x ^= (x << np.uint64(17)) & np.uint64(0xFFFFFFFFFFFFFFFF)
    return x


@njit_cached
def perturb_route_nb(dist, r, m, kicks, seed):
    """Iterated local search on ``r[:m]`` in place: :func:`improve_route_nb`, then ``kicks`` times exchange
    two adjacent random segments (a double bridge with fixed depots, ``A B C D -> A C B D``: no segment is
    reversed, so it is the same move on an asymmetric matrix) and improve again; a kicked route is kept only
    when it is shorter than the best by more than the improvement threshold. The segment lengths are drawn
    from ``1..min(n // 3, 30)`` (local kicks: 2-opt and or-opt repair them cheaply). Deterministic for a given
    ``seed``; the route never gets longer. Returns the number of kicks kept."""
    n = m - 2
    improve_route_nb(dist, r, m, -1)
    if n < 6 or kicks <= 0:
        return 0
    best_len = route_length_nb(dist, r, m)
    eps = IMPROVE_EPS * (1.0 + best_len)
    cur = r[:m].copy()
    smax = min(n // 3, 30)
    state = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15) + np.uint64(0x632BE59BD9B4E019)
    if state == np.uint64(0):
        state = np.uint64(1)
    kept = 0
    for _ in range(kicks):
        state = _xorshift(state)
        l1 = 1 + int(state % np.uint64(smax))
        state = _xorshift(state)
        l2 = 1 + int(state % np.uint64(smax))
        state = _xorshift(state)
        i = 1 + int(state % np.uint64(n - l1 - l2 + 1))
        for t in range(l2):
            r[i + t] = cur[i + l1 + t]
        for t in range(l1):
            r[i + l2 + t] = cur[i + t]
        improve_route_nb(dist, r, m, -1)
        length = route_length_nb(dist, r, m)
        if length < best_len - eps:
            best_len = length
            eps = IMPROVE_EPS * (1.0 + best_len)
            for t in range(m):
                cur[t] = r[t]
            kept += 1
        else:
            for t in range(m):
                r[t] = cur[t]
    return kept


@njit_cached
def insertion_after_insert_nb(dist, a, x, b, q, y, pos, cost, prefer_earlier):
    """``(pos, cost)``: the best insertion of ``y`` after ``x`` was inserted at position ``q``, between ``a``
    and ``b``, given ``y``'s best ``(pos, cost)`` from before, whose edge must not be the replaced ``(a, b)``
    (the caller rescans those). Positions after ``q`` shift by one, and only the two new edges can beat the
    old best: ``(a, x)`` at position ``q``, ``(x, b)`` at ``q + 1``. Position ``p`` means whatever the caller
    counts (before ``tour[p]``, or after ``route[p]``); ties go to the earlier position when
    ``prefer_earlier``, otherwise the old best stays (identical to a rescan with that tie rule)."""
    if pos > q:
        pos += 1
    c1 = dist[a, y] + dist[y, x] - dist[a, x]
    if c1 < cost or (prefer_earlier and c1 == cost and q < pos):
        cost = c1
        pos = q
    c2 = dist[x, y] + dist[y, b] - dist[x, b]
    if c2 < cost or (prefer_earlier and c2 == cost and q + 1 < pos):
        cost = c2
        pos = q + 1
    return pos, cost


@njit_cached
def best_insertion_nb(dist, start, end, tour, n, loc):
    """Best position to insert ``loc`` into ``tour[:n]``: ``(p, delta)``, insert before ``tour[p]``.

    Into an empty tour the delta is ``d[start, loc] + d[loc, end]`` (the empty tour has length 0). Ties go to
    the lowest position.
    """
    if n == 0:
        return 0, dist[start, loc] + dist[loc, end]
    best = dist[start, loc] + dist[loc, tour[0]] - dist[start, tour[0]]
    best_p = 0
    for p in range(1, n):
        u = tour[p - 1]
        v = tour[p]
        c = dist[u, loc] + dist[loc, v] - dist[u, v]
        if c < best:
            best = c
            best_p = p
    u = tour[n - 1]
    c = dist[u, loc] + dist[loc, end] - dist[u, end]
    if c < best:
        best = c
        best_p = n
    return best_p, best


@njit_cached
def insertion_costs_nb(dist, start, end, tour, n, locs, pos_out, delta_out):
    """``best_insertion_nb`` for every entry of ``locs`` (written into ``pos_out``, ``delta_out``)."""
    for t in range(locs.shape[0]):
        p, c = best_insertion_nb(dist, start, end, tour, n, locs[t])
        pos_out[t] = p
        delta_out[t] = c


@njit_cached
def removal_gains_nb(dist, start, end, tour, n, out):
    """Length saved by removing ``tour[p]`` for each ``p < n`` (the only node: the whole tour length)."""
    if n == 1:
        out[0] = dist[start, tour[0]] + dist[tour[0], end]
        return
    for p in range(n):
        u = start if p == 0 else tour[p - 1]
        w = end if p == n - 1 else tour[p + 1]
        x = tour[p]
        out[p] = dist[u, x] + dist[x, w] - dist[u, w]


@njit_cached
def _select_nb(done, cost, near, method):
    """The next location of :func:`build_tour_nb`: the undone one of least ``cost`` (``CHEAPEST``), of
    largest (``FARTHEST``) or least (``NEAREST``) ``near``; ties to the first."""
    sel = -1
    for v in range(done.shape[0]):
        if done[v]:
            continue
        if sel < 0:
            sel = v
        elif method == CHEAPEST:
            if cost[v] < cost[sel]:
                sel = v
        elif method == FARTHEST:
            if near[v] > near[sel]:
                sel = v
        elif near[v] < near[sel]:
            sel = v
    return sel


@njit_cached
def _rescan_nb(dist, loc_of, succ, S, E, ly):
    """``(cost, predecessor)`` of the cheapest insertion of location ``ly`` into the linked route ``S .. E``."""
    best = np.inf
    bp = S
    a = S
    while a != E:
        b = succ[a]
        c = dist[loc_of[a], ly] + dist[ly, loc_of[b]] - dist[loc_of[a], loc_of[b]]
        if c < best:
            best = c
            bp = a
        a = b
    return best, bp


@njit_cached
def build_tour_nb(dist, start, end, locs, method):
    """Insertion construction of a tour through all of ``locs``.

    ``method``: ``CHEAPEST`` (insert the location of least insertion cost), ``FARTHEST`` / ``NEAREST`` (insert
    the location farthest from / nearest to the partial route, measured as ``min_t d[t, x]``, at its cheapest
    position). Best positions are kept per location on a linked list and only recomputed in full when the edge
    they pointed at is broken, so the construction is about ``O(k^2)``.
    """
    k = locs.shape[0]
    out = np.empty(k, dtype=np.int64)
    if k == 0:
        return out
    S = k
    E = k + 1
    loc_of = np.empty(k + 2, dtype=np.int64)
    for v in range(k):
        loc_of[v] = locs[v]
    loc_of[S] = start
    loc_of[E] = end
    succ = np.full(k + 2, -1, dtype=np.int64)
    succ[S] = E
    done = np.zeros(k, dtype=np.bool_)
    cost = np.empty(k, dtype=np.float64)
    pred = np.empty(k, dtype=np.int64)
    near = np.empty(k, dtype=np.float64)
    for v in range(k):
        x = locs[v]
        cost[v] = dist[start, x] + dist[x, end] - dist[start, end]
        pred[v] = S
        near[v] = min(dist[start, x], dist[end, x])
    for _step in range(k):
        sel = _select_nb(done, cost, near, method)
        u = pred[sel]
        w = succ[u]
        succ[sel] = w
        succ[u] = sel
        done[sel] = True
        lu = loc_of[u]
        lv = loc_of[sel]
        lw = loc_of[w]
        for y in range(k):
            if done[y]:
                continue
            ly = locs[y]
            if dist[lv, ly] < near[y]:
                near[y] = dist[lv, ly]
            if pred[y] == u:
                # its best edge (u, w) is gone: rescan the whole route
                cost[y], pred[y] = _rescan_nb(dist, loc_of, succ, S, E, ly)
            else:
                c1 = dist[lu, ly] + dist[ly, lv] - dist[lu, lv]
                if c1 < cost[y]:
                    cost[y] = c1
                    pred[y] = u
                c2 = dist[lv, ly] + dist[ly, lw] - dist[lv, lw]
                if c2 < cost[y]:
                    cost[y] = c2
                    pred[y] = sel
    a = succ[S]
    t = 0
    while a != E:
        out[t] = loc_of[a]
        t += 1
        a = succ[a]
    return out


@njit_cached
def is_symmetric_nb(dist):
    """True when ``dist`` equals its transpose exactly."""
    L = dist.shape[0]
    for a in range(L):
        for b in range(a + 1, L):
            if dist[a, b] != dist[b, a]:
                return False
    return True
