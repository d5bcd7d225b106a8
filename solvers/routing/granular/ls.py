"""Granular 2-opt and or-opt along candidate lists, around queued nodes (see :mod:`solvers.routing.granular`)."""

from __future__ import annotations

import numpy as np

from ..kernel import IMPROVE_EPS, njit_cached
from .space import LS_K, depots_of, dist_nb, tour_len_nb


# ---------------------------------------------------------------------------------------------- granular local search
@njit_cached
def _at(T, j, n, s, e, r):
    """Location at route position ``r`` of agent ``j`` (0: start depot, ``n + 1``: end depot)."""
    if r == 0:
        return s
    if r == n + 1:
        return e
    return T[j, r - 1]


@njit_cached
def _reverse(T, j, a, b, posn, D):
    """Reverse tour positions ``a..b`` of agent ``j`` in place."""
    while a < b:
        x = T[j, a]
        T[j, a] = T[j, b]
        T[j, b] = x
        posn[T[j, a] - D] = a
        posn[T[j, b] - D] = b
        a += 1
        b -= 1


@njit_cached
def _relocate(T, j, n, i, L, q, rev, posn, D, buf):
    """Move the segment at tour positions ``i..i+L-1`` to the gap before tour position ``q`` (a position of
    the tour without the segment, ``0..n-L``), reversed if ``rev``."""
    for t in range(L):
        buf[t] = T[j, i + t]
    w = 0
    for t in range(n):
        if i <= t < i + L:
            continue
        T[j, w] = T[j, t]
        w += 1
    for t in range(n - L - 1, q - 1, -1):
        T[j, t + L] = T[j, t]
    for t in range(L):
        T[j, q + t] = buf[L - 1 - t] if rev else buf[t]
    for t in range(n):
        posn[T[j, t] - D] = t


@njit_cached
def _two_opt_at(geo, nbr, T, cnt, starts, ends, where, posn, j, x, D, eps):
    """The first improving 2-opt move of agent ``j``'s tour that links node ``x`` to one of its candidates
    (symmetric distances only); applied in place. Returns the gain (0 if none)."""
    n = cnt[j]
    s = starts[j]
    e = ends[j]
    rx = posn[x] + 1
    for t in range(min(nbr.shape[1], LS_K)):
        y = nbr[x, t]
        if y < 0 or where[y] != j:
            continue
        ry = posn[y] + 1
        ra = min(rx, ry)
        rb = max(rx, ry)
        A = _at(T, j, n, s, e, ra)
        B = _at(T, j, n, s, e, rb)
        # reverse route ra+1..rb: edges (A, sA), (B, sB) -> (A, B), (sA, sB)
        sA = _at(T, j, n, s, e, ra + 1)
        sB = _at(T, j, n, s, e, rb + 1)
        if rb > ra + 1:
            g = dist_nb(geo, A, sA) + dist_nb(geo, B, sB) - dist_nb(geo, A, B) - dist_nb(geo, sA, sB)
            if g > eps:
                _reverse(T, j, ra, rb - 1, posn, D)  # route ra+1..rb = tour ra..rb-1
                return g
        # reverse route ra..rb-1: edges (pA, A), (pB, B) -> (pA, pB), (A, B)
        pA = _at(T, j, n, s, e, ra - 1)
        pB = _at(T, j, n, s, e, rb - 1)
        if rb > ra + 1:
            g = dist_nb(geo, pA, A) + dist_nb(geo, pB, B) - dist_nb(geo, pA, pB) - dist_nb(geo, A, B)
            if g > eps:
                _reverse(T, j, ra - 1, rb - 2, posn, D)  # route ra..rb-1 = tour ra-1..rb-2
                return g
    return 0.0


@njit_cached
def _or_opt_at(geo, nbr, T, cnt, starts, ends, where, posn, j, x, D, eps, buf):
    """The first improving move of a segment of 1-3 nodes starting at node ``x`` (forward) to a gap beside
    one of its candidates in the same tour, reversed too when distances are symmetric; applied in place.
    Returns the gain (0 if none)."""
    n = cnt[j]
    s = starts[j]
    e = ends[j]
    sym = geo[1] == 1.0
    i = posn[x]
    for L in range(1, 4):
        if i + L > n:
            break
        S0 = T[j, i]
        SL = T[j, i + L - 1]
        p = _at(T, j, n, s, e, i)
        nx = _at(T, j, n, s, e, i + L + 1)
        removed = dist_nb(geo, p, S0) + dist_nb(geo, SL, nx) - dist_nb(geo, p, nx)
        if not removed > eps:
            continue
        for end in range(2):
            z0 = S0 if end == 0 else SL
            for t in range(min(nbr.shape[1], LS_K)):
                y = nbr[z0 - D, t]
                if y < 0 or where[y] != j:
                    continue
                py = posn[y]
                if i <= py < i + L:
                    continue
                for side in range(2):  # the gap after y, or before it: after route position gr
                    gr = py + 1 if side == 0 else py
                    if i + 1 <= gr <= i + L or i + 1 <= gr + 1 <= i + L:
                        continue
                    a = _at(T, j, n, s, e, gr)
                    b = _at(T, j, n, s, e, gr + 1)
                    for rev in range(2):
                        if rev == 1 and not sym:
                            break
                        f = SL if rev == 1 else S0
                        l = S0 if rev == 1 else SL
                        added = dist_nb(geo, a, f) + dist_nb(geo, l, b) - dist_nb(geo, a, b)
                        g = removed - added
                        if g > eps:
                            q = gr if gr <= i else gr - L
                            _relocate(T, j, n, i, L, q, rev == 1, posn, D, buf)
                            return g
    return 0.0


@njit_cached
def local_search_nb(geo, nbr, T, cnt, lens, caps, starts, ends, where, posn, j, queue, qn, inq, max_moves):
    """Granular 2-opt + or-opt on agent ``j``'s tour around the nodes in ``queue[:qn]`` (flagged in ``inq``):
    each node is examined, an improving move applied, and the nodes it touched queued again, until the queue
    is empty or ``max_moves`` moves were made. Refreshes ``lens[j]``; returns the number of moves."""
    D = depots_of(geo)
    sym = geo[1] == 1.0
    buf = np.empty(4, dtype=np.int64)
    moves = 0
    head = 0
    size = queue.shape[0]
    count = qn
    while count > 0 and moves < max_moves:
        x = queue[head]
        head = (head + 1) % size
        count -= 1
        inq[x] = False
        if where[x] != j:
            continue
        eps = IMPROVE_EPS * (1.0 + lens[j])
        g = 0.0
        if sym:
            g = _two_opt_at(geo, nbr, T, cnt, starts, ends, where, posn, j, x, D, eps)
        if g <= 0.0:
            g = _or_opt_at(geo, nbr, T, cnt, starts, ends, where, posn, j, x, D, eps, buf)
        if g <= 0.0:
            continue
        moves += 1
        lens[j] = tour_len_nb(geo, starts[j], ends[j], T, j, cnt[j])
        # queue x and its neighbours in the tour again (their edges changed)
        for t in range(-1, nbr.shape[1]):
            y = x if t < 0 else nbr[x, t]
            if y >= 0 and where[y] == j and not inq[y]:
                inq[y] = True
                queue[(head + count) % size] = y
                count += 1
    while count > 0:  # leave the flags clean
        inq[queue[head]] = False
        head = (head + 1) % size
        count -= 1
    return moves
