"""Granular routing kernels: distances without a dense matrix, moves only along candidate lists.

The city-scale counterpart of :mod:`solvers.routing.kernel`. An instance above
:data:`mssbcr.instance.DENSE_LIMIT` locations has no ``dist`` matrix; its distances reach the kernels as a
*space* built by :func:`make_space`: the candidate lists ``nbr`` (int64) and one float64 array ``geo`` that
packs everything a distance needs behind a header of :data:`HEADER` entries (one array, so that numba can
inline the distance function without reference-counting five arrays at every call):

- ``xy`` ``(L, 2)``: location coordinates (depots first); ``flags[1] == 1`` (Euclidean) computes every
  distance from them as ``sqrt(dx*dx + dy*dy)``, exactly as :meth:`mssbcr.Instance.legs` does.
- ``nbr``, ``nd`` ``(N, k)``: each node's ``k`` nearest other nodes (node indices) and the exact distances
  to them (:meth:`mssbcr.Instance.neighbours`): the candidate lists.
- ``dep_out``, ``dep_back`` ``(D, N)``: depot-to-node and node-to-depot distances (for a street network;
  empty for a Euclidean space).
- ``flags``: ``[D, euclidean, symmetric]``.

On a street network only the legs in those tables are known (exactly: they are shortest paths); a move that
needs any other leg sees ``inf`` and is never taken, so every tour the kernels build has only known legs,
and its length is the network's shortest-path length. Insertion positions are the two sides of each
candidate neighbour already in a tour, plus the empty tours; re-evaluation after a change touches only the
nodes that have a changed node among their candidates (the reverse lists ``rptr``, ``ridx``). A tour is
re-optimised with the kernel's 2-opt + or-opt (:func:`solvers.routing.kernel.improve_route_nb`) on the small
dense matrix of its own locations.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .kernel import IMPROVE_EPS, _xorshift, improve_route_nb, njit_cached

RATIO_REWARD_PER_LENGTH = 0
RATIO_REWARD = 1

#: Candidates per node the granular 2-opt and or-opt try (the nearest of the candidate list).
LS_K = 12

#: Free nodes offered to a ruin-and-recreate refill: those among the first REFILL_K candidates of each removed node
#: (all of them by default; 8 gave 1.063 x insertion against 1.066 x with all, uniform ⟨50,10000⟩ seed 5, 10 s).
REFILL_K = 64

#: Agents per node whose depot-side positions are candidates (their start or end depot is nearest).
NEAR_AGENTS = 4

#: Default candidate-list size (nearest nodes per node).
DEFAULT_K = 24


#: Entries of ``geo``'s header: euclidean, symmetric, D, N, k, and the offsets of xy, nbr, nd, dout, dback.
HEADER = 10


def make_space(instance: Any, k: int = DEFAULT_K) -> tuple[np.ndarray, np.ndarray]:
    """``(nbr, geo)`` of ``instance`` (see the module docstring) with ``k`` candidates per node."""
    N, D = instance.num_nodes, instance.num_depots
    if N > 1:
        nbr, nd = instance.neighbours(max(1, k))
    else:
        nbr, nd = np.zeros((N, 0), np.int64), np.zeros((N, 0))
    euclid = instance.metric == "euclidean"
    if euclid:
        dep_out = dep_back = np.zeros((0, 0))
    else:
        dep_out, dep_back = instance.depot_distances()
    sym = euclid or (instance.metric == "network" and not instance.network.directed)
    xy = np.asarray(instance.coords, dtype=np.float64)
    blocks = [
        xy.ravel(),
        nbr.ravel().astype(np.float64),
        np.asarray(nd, np.float64).ravel(),
        np.asarray(dep_out, np.float64).ravel(),
        np.asarray(dep_back, np.float64).ravel(),
    ]
    offsets = np.cumsum([HEADER] + [b.size for b in blocks[:-1]])
    header = np.array([1.0 if euclid else 0.0, 1.0 if sym else 0.0, D, N, nbr.shape[1], *offsets], dtype=np.float64)
    geo = np.concatenate([header, *blocks])
    cand = np.concatenate([nbr, -1 - nearest_agents(instance, NEAR_AGENTS)], axis=1)
    return np.ascontiguousarray(cand, dtype=np.int64), geo


def nearest_agents(instance: Any, kd: int) -> np.ndarray:
    """``(N, kd')``: for every node the ``kd' = min(kd, M)`` agents whose start or end depot is nearest to it
    (ties by agent index)."""
    N, M = instance.num_nodes, instance.num_agents
    kd = min(kd, M)
    if N == 0 or kd == 0:
        return np.zeros((N, 0), dtype=np.int64)
    out, back = instance.depot_distances()
    starts = np.asarray(instance.starts)
    ends = np.asarray(instance.ends)
    near = np.minimum(out, back)  # (D, N): a depot's distance to each node, either way
    if M * N <= 50_000_000:
        per_agent = np.minimum(near[starts], near[ends])  # (M, N)
        idx = np.argsort(per_agent, axis=0, kind="stable")[:kd].T
    else:  # in column blocks
        idx = np.empty((N, kd), dtype=np.int64)
        step = max(1, 50_000_000 // M)
        for a in range(0, N, step):
            block = np.minimum(near[starts, a : a + step], near[ends, a : a + step])
            idx[a : a + step] = np.argsort(block, axis=0, kind="stable")[:kd].T
    return np.ascontiguousarray(idx, dtype=np.int64)


def reverse_lists(nbr: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(rptr, ridx)``: CSR of the reverse candidate lists (``ridx[rptr[v]:rptr[v+1]]`` = nodes that have
    node ``v`` among their candidates; agent entries, negative, are left out)."""
    N, k = nbr.shape
    src = np.repeat(np.arange(N, dtype=np.int64), k)
    dst = nbr.ravel()
    keep = dst >= 0
    src, dst = src[keep], dst[keep]
    order = np.argsort(dst, kind="stable")
    ridx = src[order]
    rptr = np.zeros(N + 1, dtype=np.int64)
    np.cumsum(np.bincount(dst, minlength=N), out=rptr[1:])
    return rptr, ridx


@njit_cached
def dist_nb(geo, a, b):
    """Distance from location ``a`` to location ``b`` (``inf`` when a network does not know the leg)."""
    if a == b:
        return 0.0
    if geo[0] == 1.0:
        o = HEADER
        dx = geo[o + 2 * a] - geo[o + 2 * b]
        dy = geo[o + 2 * a + 1] - geo[o + 2 * b + 1]
        return np.sqrt(dx * dx + dy * dy)
    D = int(geo[2])
    N = int(geo[3])
    if a < D:
        if b < D:
            return np.inf
        return geo[int(geo[8]) + a * N + (b - D)]
    if b < D:
        return geo[int(geo[9]) + b * N + (a - D)]
    k = int(geo[4])
    on = int(geo[6])
    od = int(geo[7])
    u = a - D
    v = b - D
    for t in range(k):
        if geo[on + u * k + t] == v:
            return geo[od + u * k + t]
    if geo[1] == 1.0:
        for t in range(k):
            if geo[on + v * k + t] == u:
                return geo[od + v * k + t]
    return np.inf


@njit_cached
def depots_of(geo):
    """D, the number of depots of the space."""
    return int(geo[2])


@njit_cached
def tour_len_nb(geo, s, e, T, j, n):
    """Length of agent ``j``'s tour ``s -> T[j, :n] -> e``, summed in order (0 for an empty tour)."""
    if n == 0:
        return 0.0
    total = dist_nb(geo, s, T[j, 0])
    for t in range(n - 1):
        total += dist_nb(geo, T[j, t], T[j, t + 1])
    return total + dist_nb(geo, T[j, n - 1], e)


@njit_cached
def _key(mode, r, c):
    if mode == RATIO_REWARD_PER_LENGTH:
        return np.inf if c <= 0.0 else r / c
    return r


@njit_cached
def best_for_nb(geo, nbr, u, T, cnt, lens, caps, starts, ends, where, posn, rewards, mode):
    """Best fitting insertion of node ``u``: ``(agent, position, delta, key)``, agent -1 if none fits.

    Positions: either side of each candidate neighbour that is in a tour, and beside the depots of each
    nearby agent (candidate entries ``-(agent + 1)``, see :func:`make_space`); empty tours are seeded by
    :func:`seed_for_nb`. Ties go to the smaller delta, then the lower agent."""
    D = depots_of(geo)
    loc = D + u
    r = rewards[u]
    bj = -1
    bp = -1
    bc = np.inf
    bkey = -np.inf
    for t in range(nbr.shape[1]):
        v = nbr[u, t]
        if v < 0:  # a nearby agent: the two positions beside its depots
            j = -v - 1
            n = cnt[j]
            if n == 0:
                continue
            for side in range(2):
                if side == 0:
                    a = starts[j]
                    b = T[j, 0]
                    q = 0
                else:
                    a = T[j, n - 1]
                    b = ends[j]
                    q = n
                c = dist_nb(geo, a, loc) + dist_nb(geo, loc, b) - dist_nb(geo, a, b)
                if not lens[j] + c <= caps[j]:
                    continue
                key = _key(mode, r, c)
                if bj < 0 or key > bkey or (key == bkey and (c < bc or (c == bc and j < bj))):
                    bj = j
                    bp = q
                    bc = c
                    bkey = key
            continue
        j = where[v]
        if j < 0:
            continue
        p = posn[v]
        n = cnt[j]
        vl = D + v
        a = starts[j] if p == 0 else T[j, p - 1]
        for side in range(2):
            if side == 0:
                c = dist_nb(geo, a, loc) + dist_nb(geo, loc, vl) - dist_nb(geo, a, vl)
                q = p
            else:
                b = ends[j] if p == n - 1 else T[j, p + 1]
                c = dist_nb(geo, vl, loc) + dist_nb(geo, loc, b) - dist_nb(geo, vl, b)
                q = p + 1
            if not lens[j] + c <= caps[j]:
                continue
            key = _key(mode, r, c)
            if bj < 0 or key > bkey or (key == bkey and (c < bc or (c == bc and j < bj))):
                bj = j
                bp = q
                bc = c
                bkey = key
    return bj, bp, bc, bkey


# ---------------------------------------------------------------------------------------------- heap
@njit_cached
def heap_push_nb(hk, hn, hv, hsize, key, node, ver):
    """Push onto the max-heap ``(hk, hn, hv)`` of size ``hsize[0]``; when it is full the entry is dropped and
    ``hsize[1]`` set (the caller grows the heap and pushes everything again)."""
    i = hsize[0]
    if i >= hk.shape[0]:
        hsize[1] = 1
        return
    hsize[0] = i + 1
    while i > 0:
        parent = (i - 1) // 2
        if hk[parent] >= key:
            break
        hk[i] = hk[parent]
        hn[i] = hn[parent]
        hv[i] = hv[parent]
        i = parent
    hk[i] = key
    hn[i] = node
    hv[i] = ver


@njit_cached
def heap_pop_nb(hk, hn, hv, hsize):
    """Pop the largest key: ``(key, node, ver)``."""
    key, node, ver = hk[0], hn[0], hv[0]
    n = hsize[0] - 1
    hsize[0] = n
    if n > 0:
        lk, ln, lv = hk[n], hn[n], hv[n]
        i = 0
        while True:
            c = 2 * i + 1
            if c >= n:
                break
            if c + 1 < n and hk[c + 1] > hk[c]:
                c += 1
            if hk[c] <= lk:
                break
            hk[i] = hk[c]
            hn[i] = hn[c]
            hv[i] = hv[c]
            i = c
        hk[i] = lk
        hn[i] = ln
        hv[i] = lv
    return key, node, ver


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
def far_sweep_nb(geo, T, cnt, lens, caps, starts, ends, where, rewards, mode, ver, nkey, far, hk, hn, hv, hsize):
    """For every unvisited node, its best fitting position over *all* tours (not only beside its candidates):
    where it beats the key of the node's live entry, push it as a far entry (``far[u] = [version, agent,
    position, location before, location after]``, checked again when popped). ``O(unvisited x served)``:
    run once a round has run dry. Euclidean spaces only (a network knows only its candidate legs); returns
    how many were pushed."""
    if geo[0] != 1.0:
        return 0
    D = depots_of(geo)
    M = cnt.shape[0]
    pushed = 0
    for u in range(where.shape[0]):
        if where[u] >= 0 or rewards[u] <= 0.0:
            continue
        loc = D + u
        r = rewards[u]
        bkey = nkey[u]
        bj = -1
        bp = -1
        for j in range(M):
            n = cnt[j]
            if n == 0:
                continue
            slack = caps[j] - lens[j]
            if dist_nb(geo, starts[j], loc) + dist_nb(geo, loc, ends[j]) > caps[j]:
                continue
            prev = starts[j]
            for p in range(n + 1):
                nxt = ends[j] if p == n else T[j, p]
                c = dist_nb(geo, prev, loc) + dist_nb(geo, loc, nxt) - dist_nb(geo, prev, nxt)
                if c <= slack:
                    k = _key(mode, r, c)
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
def _refresh_near(
    geo,
    nbr,
    rptr,
    ridx,
    w,
    T,
    cnt,
    lens,
    caps,
    starts,
    ends,
    where,
    posn,
    rewards,
    mode,
    ver,
    nkey,
    hk,
    hn,
    hv,
    hsize,
):
    """Re-evaluate the unvisited nodes that have node ``w`` among their candidates (and ``w`` if unvisited),
    pushing each one's new best (``nkey``: the key of each node's live entry, -inf when it has none)."""
    for t in range(rptr[w], rptr[w + 1] + 1):
        x = w if t == rptr[w + 1] else ridx[t]
        if where[x] >= 0 or rewards[x] <= 0.0:
            continue
        j, _p, _c, key = best_for_nb(geo, nbr, x, T, cnt, lens, caps, starts, ends, where, posn, rewards, mode)
        ver[x] += 1
        nkey[x] = -np.inf
        if j >= 0:
            heap_push_nb(hk, hn, hv, hsize, key, x, ver[x])
            nkey[x] = key


@njit_cached
def _new_edge_cost(geo, a, x, b):
    return dist_nb(geo, a, x) + dist_nb(geo, x, b) - dist_nb(geo, a, b)


@njit_cached
def refresh_edges_nb(geo, rptr, ridx, j, a, u, b, lens, caps, where, rewards, mode, ver, nkey, hk, hn, hv, hsize):
    """After node ``u`` went into agent ``j``'s tour between locations ``a`` and ``b``: every unvisited node
    that has ``a``, ``u`` or ``b`` among its candidates gets the two new positions (on the edges ``(a, u)``
    and ``(u, b)``) priced, and is pushed again when one beats the key of its live entry. (Positions that got
    worse or stopped fitting are found when the node is popped and re-evaluated.)"""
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
def push_all_nb(
    geo, nbr, T, cnt, lens, caps, starts, ends, where, posn, rewards, mode, ver, nkey, aver, hk, hn, hv, hsize
):
    """Empty the heap, push every unvisited node with a fitting insertion and every empty tour's best
    opening node (heap node ``-(agent + 1)``); returns how many entries."""
    hsize[0] = 0
    pushed = 0
    for u in range(where.shape[0]):
        ver[u] += 1
        nkey[u] = -np.inf
        if where[u] >= 0 or rewards[u] <= 0.0:
            continue
        j, _p, _c, key = best_for_nb(geo, nbr, u, T, cnt, lens, caps, starts, ends, where, posn, rewards, mode)
        if j >= 0:
            heap_push_nb(hk, hn, hv, hsize, key, u, ver[u])
            nkey[u] = key
            pushed += 1
    for j in range(cnt.shape[0]):
        aver[j] += 1
        if cnt[j] != 0:
            continue
        u, _c, key = seed_for_nb(geo, nbr, j, where, caps, starts, ends, rewards, mode)
        if u >= 0:
            heap_push_nb(hk, hn, hv, hsize, key, -(j + 1), aver[j])
            pushed += 1
    return pushed


@njit_cached
def fill_nb(
    geo,
    nbr,
    rptr,
    ridx,
    T,
    cnt,
    lens,
    caps,
    starts,
    ends,
    where,
    posn,
    rewards,
    mode,
    improve_max,
    ls_moves,
    ver,
    nkey,
    aver,
    far,
    hk,
    hn,
    hv,
    hsize,
    max_steps,
):
    """Lazy cost-benefit insertion from the heap: pop the best key, re-evaluate that node, insert it if its
    key still holds (else push it back with its current key), re-optimise its tour (2-opt + or-opt on its
    own dense matrix when it has at most ``improve_max`` nodes, else up to ``ls_moves`` granular moves
    around the inserted node; neither when ``ls_moves`` is 0), and re-evaluate the nodes near what changed.
    Returns ``(insertions, code)``: code 0 when the heap ran empty, 1 after ``max_steps`` pops, 2 when the
    heap overflowed (``hsize[1]``)."""
    D = depots_of(geo)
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
        key, u, vv = heap_pop_nb(hk, hn, hv, hsize)
        if u < 0:  # an empty tour's opening
            j = -u - 1
            if cnt[j] != 0 or vv != aver[j]:
                continue
            u, _c, k2 = seed_for_nb(geo, nbr, j, where, caps, starts, ends, rewards, mode)
            aver[j] += 1
            if u < 0:
                continue
            if k2 < key - 1e-12 * abs(key):
                heap_push_nb(hk, hn, hv, hsize, k2, -(j + 1), aver[j])
                continue
            p = 0
            ver[u] += 1
        else:
            if where[u] >= 0 or vv != ver[u]:
                continue
            if far[u, 0] == vv:  # a position found by the full sweep: insert there if it is still as good
                far[u, 0] = -1
                j = far[u, 1]
                p = far[u, 2]
                n = cnt[j]
                a = starts[j] if p == 0 else (T[j, p - 1] if p <= n else -1)
                b = ends[j] if p == n else (T[j, p] if p < n else -1)
                if a == far[u, 3] and b == far[u, 4]:
                    c = dist_nb(geo, a, D + u) + dist_nb(geo, D + u, b) - dist_nb(geo, a, b)
                    if lens[j] + c <= caps[j] and _key(mode, rewards[u], c) >= key - 1e-12 * abs(key):
                        ver[u] += 1
                        nkey[u] = -np.inf
                        _insert_at(geo, T, cnt, lens, starts, ends, posn, where, j, p, u)
                        inserted += 1
                        a = starts[j] if p == 0 else T[j, p - 1]
                        b = ends[j] if p == cnt[j] - 1 else T[j, p + 1]
                        refresh_edges_nb(
                            geo, rptr, ridx, j, a, u, b, lens, caps, where, rewards, mode, ver, nkey, hk, hn, hv, hsize
                        )
                        continue
            j, p, _c, k2 = best_for_nb(geo, nbr, u, T, cnt, lens, caps, starts, ends, where, posn, rewards, mode)
            ver[u] += 1
            nkey[u] = -np.inf
            if j < 0:
                continue
            if k2 < key - 1e-12 * abs(key):
                heap_push_nb(hk, hn, hv, hsize, k2, u, ver[u])
                nkey[u] = k2
                continue
        n = cnt[j]
        for t in range(n, p, -1):
            T[j, t] = T[j, t - 1]
            posn[T[j, t] - D] = t
        T[j, p] = D + u
        posn[u] = p
        where[u] = j
        cnt[j] = n + 1
        inserted += 1
        n += 1
        # the nodes whose tour neighbours changed: the inserted one and its two sides, and after an
        # improvement those whose pair of tour neighbours differs from before it
        lens[j] = tour_len_nb(geo, starts[j], ends[j], T, j, n)
        lo = max(p - 1, 0)
        hi = min(p + 1, n - 1)
        a = starts[j] if p == 0 else T[j, p - 1]
        b = ends[j] if p == n - 1 else T[j, p + 1]
        refresh_edges_nb(geo, rptr, ridx, j, a, u, b, lens, caps, where, rewards, mode, ver, nkey, hk, hn, hv, hsize)
        improved = False
        if ls_moves > 0 and n >= 3:
            for t in range(n):
                oldp[t] = T[j, t]
            if n <= improve_max:
                improved = improve_tour_nb(geo, nbr, T, cnt, lens, starts, ends, j, -1, posn)
            else:
                qn = 0
                for t in range(lo, hi + 1):
                    queue[qn] = T[j, t] - D
                    inq[T[j, t] - D] = True
                    qn += 1
                improved = (
                    local_search_nb(
                        geo, nbr, T, cnt, lens, caps, starts, ends, where, posn, j, queue, qn, inq, ls_moves
                    )
                    > 0
                )
        if not improved:
            continue
        for q in range(n):  # oldp: the tour before the improvement; posn: after it
            w = oldp[q] - D
            t = posn[w]
            opw = oldp[q - 1] if q > 0 else -1
            onw = oldp[q + 1] if q < n - 1 else -1
            pw = T[j, t - 1] if t > 0 else -1
            nw = T[j, t + 1] if t < n - 1 else -1
            if (opw == pw and onw == nw) or (opw == nw and onw == pw):
                continue
            _refresh_near(
                geo,
                nbr,
                rptr,
                ridx,
                w,
                T,
                cnt,
                lens,
                caps,
                starts,
                ends,
                where,
                posn,
                rewards,
                mode,
                ver,
                nkey,
                hk,
                hn,
                hv,
                hsize,
            )
    return inserted, 0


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


# ---------------------------------------------------------------------------------------------- ruin and recreate
@njit_cached
def remove_nodes_nb(geo, T, cnt, lens, starts, ends, where, posn, nodes, sides):
    """Take ``nodes`` out of their tours (those not in a tour are skipped) and refresh the changed tours'
    ``lens`` and ``posn``. Returns ``(agents, ns)``: the agents whose tours changed, and the number of nodes
    written to ``sides`` (at least ``2 * len(nodes)`` long): the kept nodes next to a gap, whose edges
    changed."""
    D = depots_of(geo)
    M = cnt.shape[0]
    hit = np.zeros(M, dtype=np.bool_)
    for t in range(nodes.shape[0]):
        u = nodes[t]
        j = where[u]
        if j < 0:
            continue
        hit[j] = True
        where[u] = -2  # marked: dropped below
    agents = np.flatnonzero(hit)
    ns = 0
    for a in range(agents.shape[0]):
        j = agents[a]
        w = 0
        gap = False
        for t in range(cnt[j]):
            loc = T[j, t]
            if where[loc - D] == -2:
                if not gap and w > 0 and ns < sides.shape[0]:
                    sides[ns] = T[j, w - 1] - D
                    ns += 1
                gap = True
                continue
            if gap and ns < sides.shape[0]:
                sides[ns] = loc - D
                ns += 1
            gap = False
            T[j, w] = loc
            posn[loc - D] = w
            w += 1
        cnt[j] = w
        lens[j] = tour_len_nb(geo, starts[j], ends[j], T, j, w)
    for t in range(nodes.shape[0]):
        if where[nodes[t]] == -2:
            where[nodes[t]] = -1
    return agents, ns


@njit_cached
def push_nodes_nb(
    geo,
    nbr,
    T,
    cnt,
    lens,
    caps,
    starts,
    ends,
    where,
    posn,
    rewards,
    mode,
    ver,
    nkey,
    aver,
    hk,
    hn,
    hv,
    hsize,
    nodes,
    seed_agents,
):
    """Push the current best insertion of each unvisited node of ``nodes`` (and an opening for each empty
    tour among ``seed_agents``); returns how many entries."""
    pushed = 0
    for t in range(nodes.shape[0]):
        u = nodes[t]
        if where[u] >= 0 or rewards[u] <= 0.0:
            continue
        j, _p, _c, key = best_for_nb(geo, nbr, u, T, cnt, lens, caps, starts, ends, where, posn, rewards, mode)
        ver[u] += 1
        nkey[u] = -np.inf
        if j >= 0:
            heap_push_nb(hk, hn, hv, hsize, key, u, ver[u])
            nkey[u] = key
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
def lns_nb(
    geo,
    nbr,
    rptr,
    ridx,
    T,
    cnt,
    lens,
    caps,
    starts,
    ends,
    where,
    posn,
    rewards,
    mode,
    ver,
    nkey,
    aver,
    far,
    hk,
    hn,
    hv,
    hsize,
    bT,
    bcnt,
    blens,
    arew,
    region,
    iterations,
    state,
    out,
):
    """``iterations`` ruin-and-recreate steps (see :mod:`solvers.heuristics.city`) on the state, whose copy
    ``(bT, bcnt, blens)`` and per-agent rewards ``arew`` it keeps equal to the state between steps. Random
    draws from the xorshift ``state`` (returned). ``out`` accumulates ``[improvements, reward delta,
    length delta, heap overflows, iterations]``; a heap overflow ends the call early (the caller grows the heap)."""
    D = depots_of(geo)
    N = where.shape[0]
    M = cnt.shape[0]
    K = nbr.shape[1]
    sides = np.empty(2 * region + 2, dtype=np.int64)
    queue = np.empty(N + 1, dtype=np.int64)
    inq = np.zeros(N, dtype=np.bool_)
    reg = np.empty(region, dtype=np.int64)
    cand = np.empty(region * (K + 1), dtype=np.int64)
    mark = np.zeros(N, dtype=np.bool_)
    seen = np.zeros(M, dtype=np.bool_)
    touched = np.empty(M, dtype=np.int64)
    reward = 0.0
    length = 0.0
    for j in range(M):
        reward += arew[j]
        length += blens[j]
    for _ in range(iterations):
        # a random served node (a few draws; none served: stop)
        x = -1
        for _t in range(64):
            state = _xorshift(state)
            u = np.int64(state % np.uint64(N))
            if where[u] >= 0:
                x = u
                break
        if x < 0:
            break
        out[4] += 1
        state = _xorshift(state)
        lo = max(1, region // 3)
        size = lo + np.int64(state % np.uint64(region - lo + 1))
        nr = 1
        reg[0] = x
        for t in range(K):
            if nr >= size:
                break
            v = nbr[x, t]
            if v >= 0 and where[v] >= 0:
                reg[nr] = v
                nr += 1
        agents, ns = remove_nodes_nb(geo, T, cnt, lens, starts, ends, where, posn, reg[:nr], sides)
        for a in range(agents.shape[0]):
            j = agents[a]
            qn = 0
            for t in range(ns):
                if where[sides[t]] == j and not inq[sides[t]]:
                    queue[qn] = sides[t]
                    inq[sides[t]] = True
                    qn += 1
            if qn > 0 and cnt[j] >= 3:
                local_search_nb(geo, nbr, T, cnt, lens, caps, starts, ends, where, posn, j, queue, qn, inq, 4 * cnt[j])
            else:
                for t in range(qn):
                    inq[queue[t]] = False
        nc = 0
        for t in range(nr):
            u = reg[t]
            if not mark[u]:
                mark[u] = True
                cand[nc] = u
                nc += 1
            for q in range(min(K, REFILL_K)):
                v = nbr[u, q]
                if v >= 0 and where[v] < 0 and not mark[v]:
                    mark[v] = True
                    cand[nc] = v
                    nc += 1
        for t in range(nc):
            mark[cand[t]] = False
        hsize[0] = 0
        push_nodes_nb(
            geo,
            nbr,
            T,
            cnt,
            lens,
            caps,
            starts,
            ends,
            where,
            posn,
            rewards,
            mode,
            ver,
            nkey,
            aver,
            hk,
            hn,
            hv,
            hsize,
            cand[:nc],
            agents,
        )
        fill_nb(
            geo,
            nbr,
            rptr,
            ridx,
            T,
            cnt,
            lens,
            caps,
            starts,
            ends,
            where,
            posn,
            rewards,
            mode,
            0,
            0,
            ver,
            nkey,
            aver,
            far,
            hk,
            hn,
            hv,
            hsize,
            1 << 62,
        )
        # the tours that differ from the kept copy
        nt = 0
        for a in range(agents.shape[0]):
            j = agents[a]
            if not seen[j]:
                seen[j] = True
                touched[nt] = j
                nt += 1
        for j in range(M):
            if not seen[j] and (cnt[j] != bcnt[j] or lens[j] != blens[j]):
                seen[j] = True
                touched[nt] = j
                nt += 1
        new_reward = reward
        new_length = length
        for t in range(nt):
            j = touched[t]
            seen[j] = False
            r = 0.0
            for q in range(cnt[j]):
                r += rewards[T[j, q] - D]
            new_reward += r - arew[j]
            new_length += lens[j] - blens[j]
        tol = 1e-9 * max(1.0, abs(reward))
        better = new_reward > reward + tol or (new_reward >= reward - tol and new_length < length - 1e-12)
        if better:
            if new_reward > reward + tol:
                out[0] += 1
            out[1] += new_reward - reward
            out[2] += new_length - length
            reward = new_reward
            length = new_length
            for t in range(nt):
                j = touched[t]
                r = 0.0
                for q in range(cnt[j]):
                    bT[j, q] = T[j, q]
                    r += rewards[T[j, q] - D]
                bcnt[j] = cnt[j]
                blens[j] = lens[j]
                arew[j] = r
        else:
            for t in range(nt):
                j = touched[t]
                for q in range(cnt[j]):
                    where[T[j, q] - D] = -1
            for t in range(nt):
                j = touched[t]
                for q in range(bcnt[j]):
                    T[j, q] = bT[j, q]
                    where[T[j, q] - D] = j
                    posn[T[j, q] - D] = q
                cnt[j] = bcnt[j]
                lens[j] = blens[j]
        if hsize[1] != 0:
            out[3] += 1
            break
    return state
