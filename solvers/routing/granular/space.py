"""The granular space: candidate lists, the packed ``geo`` array and its distance function, insertion
pricing and the heap (see :mod:`solvers.routing.granular`)."""

from __future__ import annotations

from typing import Any

import numpy as np

from ..kernel import njit_cached

RATIO_REWARD_PER_LENGTH = 0
RATIO_REWARD = 1

#: Candidates per node the granular 2-opt and or-opt try (the nearest of the candidate list).
LS_K = 12

#: Free nodes offered to a ruin-and-recreate refill: those among the first REFILL_K candidates of each removed node
#: (all of them by default; 8 gave 1.063 x insertion against 1.066 x with all, uniform ⟨50,10000⟩ seed 5, 10 s,
#: in a one-off run of benchmarks/city_tuning.py with the constant edited).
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
        if v < 0:  # a nearby agent: the gaps beside its depots
            j = -v - 1
            if cnt[j] == 0:
                continue
            q0, q1 = 0, cnt[j]
        else:  # a neighbour in a tour: the gaps before and after it
            j = where[v]
            if j < 0:
                continue
            q0, q1 = posn[v], posn[v] + 1
        n = cnt[j]
        for q in (q0, q1):  # the gap before tour position q, between a and b
            a = starts[j] if q == 0 else T[j, q - 1]
            b = ends[j] if q == n else T[j, q]
            c = dist_nb(geo, a, loc) + dist_nb(geo, loc, b) - dist_nb(geo, a, b)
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
def _heap_set(hk, hn, hv, i, key, node, ver):
    """Write entry ``i`` of the heap ``(hk, hn, hv)``."""
    hk[i] = key
    hn[i] = node
    hv[i] = ver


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
        _heap_set(hk, hn, hv, i, hk[parent], hn[parent], hv[parent])
        i = parent
    _heap_set(hk, hn, hv, i, key, node, ver)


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
            _heap_set(hk, hn, hv, i, hk[c], hn[c], hv[c])
            i = c
        _heap_set(hk, hn, hv, i, lk, ln, lv)
    return key, node, ver
