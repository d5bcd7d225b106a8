"""Lazy cost-benefit insertion from the heap, the full sweep, and tour re-optimisation (see
:mod:`solvers.routing.granular`)."""

from __future__ import annotations

import numpy as np

from ..kernel import improve_route_nb, njit_cached
from .ls import local_search_nb
from .space import _key, best_for_nb, depots_of, dist_nb, heap_pop_nb, heap_push_nb, tour_len_nb


# The kernels below that run once per call, per pop or per changed node take the search state and the heap as
# two tuples, unpacked once (the per-candidate helpers, best_for_nb and dist_nb, take arrays):
#   st = (T, cnt, lens, caps, starts, ends, where, posn, rewards)   (see solvers.heuristics._granular)
#   hp = (ver, nkey, aver, far, hk, hn, hv, hsize)                 (versions, live keys, the max-heap)
# ---------------------------------------------------------------------------------------------- tours
@njit_cached
def _insert_at(geo, T, cnt, lens, starts, ends, posn, where, j, p, u):
    """Insert node ``u`` before tour position ``p`` of agent ``j``; refreshes ``posn``, ``where``, ``lens``."""
    D = depots_of(geo)
    n = cnt[j]
    for t in range(n, p, -1):
        T[j, t] = T[j, t - 1]
        posn[T[j, t] - D] = t
    T[j, p] = D + u
    posn[u] = p
    where[u] = j
    cnt[j] = n + 1
    lens[j] = tour_len_nb(geo, starts[j], ends[j], T, j, n + 1)


@njit_cached
def _new_edge_cost(geo, a, x, b):
    return dist_nb(geo, a, x) + dist_nb(geo, x, b) - dist_nb(geo, a, b)


@njit_cached
def far_sweep_nb(geo, st, hp, mode):
    """For every unvisited node, its best fitting position over *all* tours (not only beside its candidates):
    where it beats the key of the node's live entry, push it as a far entry (``far[u] = [version, agent,
    position, location before, location after]``, checked again when popped). ``O(unvisited x served)``:
    run once a round has run dry. Euclidean spaces only (a network knows only its candidate legs); returns
    how many were pushed."""
    T, cnt, lens, caps, starts, ends, where, _posn, rewards = st
    ver, nkey, _aver, far, hk, hn, hv, hsize = hp
    if geo[0] != 1.0:
        return 0
    D = depots_of(geo)
    pushed = 0
    for u in range(where.shape[0]):
        if where[u] >= 0 or rewards[u] <= 0.0:
            continue
        loc = D + u
        bkey = nkey[u]
        bj = -1
        bp = -1
        for j in range(cnt.shape[0]):
            n = cnt[j]
            if n == 0 or dist_nb(geo, starts[j], loc) + dist_nb(geo, loc, ends[j]) > caps[j]:
                continue
            prev = starts[j]
            for p in range(n + 1):
                nxt = ends[j] if p == n else T[j, p]
                c = _new_edge_cost(geo, prev, loc, nxt)
                if c <= caps[j] - lens[j]:
                    k = _key(mode, rewards[u], c)
                    if k > bkey + 1e-12 * abs(bkey) or (bkey == -np.inf and k > -np.inf):
                        bkey = k
                        bj = j
                        bp = p
                prev = nxt
        if bj >= 0:
            ver[u] += 1
            far[u, 0] = ver[u]
            far[u, 1] = bj
            far[u, 2] = bp
            far[u, 3] = starts[bj] if bp == 0 else T[bj, bp - 1]
            far[u, 4] = ends[bj] if bp == cnt[bj] else T[bj, bp]
            heap_push_nb(hk, hn, hv, hsize, bkey, u, ver[u])
            nkey[u] = bkey
            pushed += 1
    return pushed


@njit_cached
def improve_tour_nb(geo, nbr, T, cnt, lens, starts, ends, j, max_iter, posn):
    """2-opt + or-opt agent ``j``'s tour on the dense matrix of its own locations; refreshes ``lens[j]``
    and ``posn``. Returns whether the tour changed."""
    D = depots_of(geo)
    n = cnt[j]
    if n < 2:
        return False
    m = n + 2
    locs = np.empty(m, dtype=np.int64)
    locs[0] = starts[j]
    for t in range(n):
        locs[t + 1] = T[j, t]
    locs[m - 1] = ends[j]
    sub = np.empty((m, m), dtype=np.float64)
    for a in range(m):
        for b in range(m):
            sub[a, b] = 0.0 if a == b else dist_nb(geo, locs[a], locs[b])
    r = np.arange(m).astype(np.int64)
    rounds = improve_route_nb(sub, r, m, max_iter)
    if rounds == 0:
        return False
    for t in range(n):
        T[j, t] = locs[r[t + 1]]
        posn[T[j, t] - D] = t
    lens[j] = tour_len_nb(geo, starts[j], ends[j], T, j, n)
    return True


@njit_cached
def _refresh_near(geo, nbr, rptr, ridx, w, st, hp, mode):
    """Re-evaluate the unvisited nodes that have node ``w`` among their candidates (and ``w`` if unvisited),
    pushing each one's new best (``nkey``: the key of each node's live entry, -inf when it has none)."""
    for t in range(rptr[w], rptr[w + 1] + 1):
        _reprice(geo, nbr, st, hp, w if t == rptr[w + 1] else ridx[t], mode)


@njit_cached
def _reprice(geo, nbr, st, hp, x, mode):
    """Push unvisited node ``x``'s current best insertion (a new version; ``nkey[x]`` its key, -inf when none
    fits). Returns whether it pushed."""
    T, cnt, lens, caps, starts, ends, where, posn, rewards = st
    ver, nkey, _aver, _far, hk, hn, hv, hsize = hp
    if where[x] >= 0 or rewards[x] <= 0.0:
        return False
    j, _p, _c, key = best_for_nb(geo, nbr, x, T, cnt, lens, caps, starts, ends, where, posn, rewards, mode)
    ver[x] += 1
    nkey[x] = -np.inf
    if j < 0:
        return False
    heap_push_nb(hk, hn, hv, hsize, key, x, ver[x])
    nkey[x] = key
    return True


@njit_cached
def refresh_edges_nb(geo, rptr, ridx, j, a, u, b, st, hp, mode):
    """After node ``u`` went into agent ``j``'s tour between locations ``a`` and ``b``: every unvisited node
    that has ``a``, ``u`` or ``b`` among its candidates gets the two new positions (on the edges ``(a, u)``
    and ``(u, b)``) priced, and is pushed again when one beats the key of its live entry. (Positions that got
    worse or stopped fitting are found when the node is popped and re-evaluated.)"""
    _T, _cnt, lens, caps, _starts, _ends, where, _posn, rewards = st
    ver, nkey, _aver, _far, hk, hn, hv, hsize = hp
    D = depots_of(geo)
    loc = D + u
    for side in range(3):
        w = a if side == 0 else (loc if side == 1 else b)
        if w < D:
            continue
        w -= D
        for t in range(rptr[w], rptr[w + 1] + 1):
            x = w if t == rptr[w + 1] else ridx[t]
            if where[x] >= 0 or rewards[x] <= 0.0:
                continue
            xl = D + x
            best = -np.inf
            for e in range(2):
                c = _new_edge_cost(geo, a, xl, loc) if e == 0 else _new_edge_cost(geo, loc, xl, b)
                if lens[j] + c <= caps[j]:
                    k = _key(mode, rewards[x], c)
                    if k > best:
                        best = k
            if best > nkey[x] + 1e-12 * abs(nkey[x]) or (nkey[x] == -np.inf and best > -np.inf):
                ver[x] += 1
                heap_push_nb(hk, hn, hv, hsize, best, x, ver[x])
                nkey[x] = best


@njit_cached
def seed_for_nb(geo, nbr, j, where, caps, starts, ends, rewards, mode):
    """The best unvisited node to open agent ``j``'s empty tour with: ``(node, delta, key)``, node -1 if none
    fits. Ties go to the smaller delta, then the lower node."""
    D = depots_of(geo)
    bu = -1
    bc = np.inf
    bkey = -np.inf
    for u in range(where.shape[0]):
        if where[u] >= 0 or rewards[u] <= 0.0:
            continue
        c = dist_nb(geo, starts[j], D + u) + dist_nb(geo, D + u, ends[j])
        if not c <= caps[j]:
            continue
        key = _key(mode, rewards[u], c)
        if bu < 0 or key > bkey or (key == bkey and c < bc):
            bu = u
            bc = c
            bkey = key
    return bu, bc, bkey


@njit_cached
def push_nodes_nb(geo, nbr, st, hp, mode, nodes, seed_agents):
    """Push the current best insertion of each unvisited node of ``nodes`` and an opening for each empty
    tour among ``seed_agents`` (heap node ``-(agent + 1)``); returns how many entries."""
    _T, cnt, _lens, caps, starts, ends, where, _posn, rewards = st
    _ver, _nkey, aver, _far, hk, hn, hv, hsize = hp
    pushed = 0
    for t in range(nodes.shape[0]):
        if _reprice(geo, nbr, st, hp, nodes[t], mode):
            pushed += 1
    for a in range(seed_agents.shape[0]):
        j = seed_agents[a]
        if cnt[j] != 0:
            continue
        aver[j] += 1
        u, _c, key = seed_for_nb(geo, nbr, j, where, caps, starts, ends, rewards, mode)
        if u >= 0:
            heap_push_nb(hk, hn, hv, hsize, key, -(j + 1), aver[j])
            pushed += 1
    return pushed


@njit_cached
def push_all_nb(geo, nbr, st, hp, mode):
    """Empty the heap and push every unvisited node and every empty tour (:func:`push_nodes_nb`)."""
    hp[7][0] = 0
    return push_nodes_nb(geo, nbr, st, hp, mode, np.arange(st[6].shape[0]), np.arange(st[1].shape[0]))


@njit_cached
def _pop(
    geo, nbr, T, cnt, lens, caps, starts, ends, where, posn, rewards, ver, nkey, aver, far, hk, hn, hv, hsize, mode
):
    """Pop the best entry and re-evaluate it: ``(agent, position, node)`` to insert, agent -1 when the entry
    was stale, no longer fits, or went back on the heap with its current (lower) key. (Called once per pop:
    it takes the arrays, ``fill_nb`` splats ``*st, *hp``; with the two tuples 4,000 ``city`` iterations at
    ⟨50,10000⟩ took 8-10% longer.)"""
    D = depots_of(geo)
    key, u, vv = heap_pop_nb(hk, hn, hv, hsize)
    tol = 1e-12 * abs(key)
    if u < 0:  # an empty tour's opening
        j = -u - 1
        if cnt[j] != 0 or vv != aver[j]:
            return -1, 0, 0
        u, _c, k2 = seed_for_nb(geo, nbr, j, where, caps, starts, ends, rewards, mode)
        aver[j] += 1
        if u < 0:
            return -1, 0, 0
        if k2 < key - tol:
            heap_push_nb(hk, hn, hv, hsize, k2, -(j + 1), aver[j])
            return -1, 0, 0
        ver[u] += 1
        return j, 0, u
    if where[u] >= 0 or vv != ver[u]:
        return -1, 0, 0
    if far[u, 0] == vv:  # a position found by the full sweep: taken if its edge is there and as good
        far[u, 0] = -1
        j = far[u, 1]
        p = far[u, 2]
        n = cnt[j]
        a = starts[j] if p == 0 else (T[j, p - 1] if p <= n else -1)
        b = ends[j] if p == n else (T[j, p] if p < n else -1)
        if a == far[u, 3] and b == far[u, 4]:
            c = _new_edge_cost(geo, a, D + u, b)
            if lens[j] + c <= caps[j] and _key(mode, rewards[u], c) >= key - tol:
                ver[u] += 1
                nkey[u] = -np.inf
                return j, p, u
    j, p, _c, k2 = best_for_nb(geo, nbr, u, T, cnt, lens, caps, starts, ends, where, posn, rewards, mode)
    ver[u] += 1
    nkey[u] = -np.inf
    if j < 0:
        return -1, 0, 0
    if k2 < key - tol:
        heap_push_nb(hk, hn, hv, hsize, k2, u, ver[u])
        nkey[u] = k2
        return -1, 0, 0
    return j, p, u


@njit_cached
def _improve_after(geo, nbr, rptr, ridx, st, hp, mode, improve_max, ls_moves, j, p, oldp, queue, inq):
    """Re-optimise agent ``j``'s tour after an insertion at position ``p`` (2-opt + or-opt on its own dense
    matrix up to ``improve_max`` nodes, else up to ``ls_moves`` granular moves around the inserted node) and
    re-evaluate the nodes near each node whose pair of tour neighbours changed."""
    T, cnt, lens, caps, starts, ends, where, posn, _rewards = st
    D = depots_of(geo)
    n = cnt[j]
    for t in range(n):
        oldp[t] = T[j, t]
    if n <= improve_max:
        improved = improve_tour_nb(geo, nbr, T, cnt, lens, starts, ends, j, -1, posn)
    else:
        qn = 0
        for t in range(max(p - 1, 0), min(p + 1, n - 1) + 1):
            queue[qn] = T[j, t] - D
            inq[T[j, t] - D] = True
            qn += 1
        improved = (
            local_search_nb(geo, nbr, T, cnt, lens, caps, starts, ends, where, posn, j, queue, qn, inq, ls_moves) > 0
        )
    if not improved:
        return
    for q in range(n):  # oldp: the tour before the improvement; posn: after it
        w = oldp[q] - D
        t = posn[w]
        opw = oldp[q - 1] if q > 0 else -1
        onw = oldp[q + 1] if q < n - 1 else -1
        pw = T[j, t - 1] if t > 0 else -1
        nw = T[j, t + 1] if t < n - 1 else -1
        if not ((opw == pw and onw == nw) or (opw == nw and onw == pw)):
            _refresh_near(geo, nbr, rptr, ridx, w, st, hp, mode)


@njit_cached
def fill_nb(geo, nbr, rptr, ridx, st, hp, mode, improve_max, ls_moves, max_steps):
    """Lazy cost-benefit insertion from the heap: pop the best key, re-evaluate that node, insert it if its
    key still holds (else push it back with its current key; :func:`_pop`), re-optimise its tour unless
    ``ls_moves`` is 0 (:func:`_improve_after`), and price the new edges for the nodes near them
    (:func:`refresh_edges_nb`). Returns ``(insertions, code)``: code 0 when the heap ran empty, 1 after
    ``max_steps`` pops, 2 when the heap overflowed (``hsize[1]``)."""
    T, cnt, lens, _caps, starts, ends, where, posn, _rewards = st
    hsize = hp[7]
    N = where.shape[0]
    big = ls_moves > 0  # the improvement's buffers, only when it runs
    oldp = np.empty(N + 2 if big else 1, dtype=np.int64)
    queue = np.empty(N + 1 if big else 1, dtype=np.int64)
    inq = np.zeros(N if big else 1, dtype=np.bool_)
    inserted = 0
    pops = 0
    while True:
        if hsize[0] == 0:
            return inserted, 0
        if pops >= max_steps:
            return inserted, 1
        if hsize[1] != 0:
            return inserted, 2
        pops += 1
        j, p, u = _pop(geo, nbr, *st, *hp, mode)
        if j < 0:
            continue
        _insert_at(geo, T, cnt, lens, starts, ends, posn, where, j, p, u)
        inserted += 1
        a = starts[j] if p == 0 else T[j, p - 1]
        b = ends[j] if p == cnt[j] - 1 else T[j, p + 1]
        refresh_edges_nb(geo, rptr, ridx, j, a, u, b, st, hp, mode)
        if big and cnt[j] >= 3:
            _improve_after(geo, nbr, rptr, ridx, st, hp, mode, improve_max, ls_moves, j, p, oldp, queue, inq)
