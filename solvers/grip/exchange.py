"""Stage V of a GRIP rollout (extension) as numba kernels: relocate, swap and 1-for-k moves that bring
unvisited nodes into the tours, each finished by the one settle step (see :func:`_exchange_nb`)."""

from __future__ import annotations

from collections import namedtuple

import numpy as np

from solvers.routing import kernel as rk
from solvers.routing.kernel import njit_cached

from .stages import _reinsert_nb

#: Most passes of Stage V's exchanges (each only while the previous one swapped).
EXCHANGE_PASSES = 5


@njit_cached
def _insert_prune_nb(dist, r, m, length, u, e, budget, rew_loc, out, removed):
    """``r[:m]`` with ``u`` inserted after position ``e`` into ``out``, then the node (other than ``u``) of
    least reward per unit of length saved removed while the tour is over ``budget``; stops once the removed
    reward reaches ``u``'s. Returns ``(m, length, removed reward, n_removed)`` of ``out``."""
    n = 0
    for t in range(m):
        out[n] = r[t]
        n += 1
        if t == e:
            out[n] = u
            n += 1
    length += dist[r[e], u] + dist[u, r[e + 1]] - dist[r[e], r[e + 1]]
    lost = 0.0
    k = 0
    while length > budget and n > 3 and lost < rew_loc[u]:
        best = -np.inf
        bp = -1
        for p in range(1, n - 1):
            x = out[p]
            if x == u:
                continue
            dL = dist[out[p - 1], x] + dist[x, out[p + 1]] - dist[out[p - 1], out[p + 1]]
            score = dL / max(rew_loc[x], 1e-300)
            if score > best:
                best = score
                bp = p
        if bp < 0:
            break
        x = out[bp]
        length -= dist[out[bp - 1], x] + dist[x, out[bp + 1]] - dist[out[bp - 1], out[bp + 1]]
        lost += rew_loc[x]
        removed[k] = x
        k += 1
        for t in range(bp, n - 1):
            out[t] = out[t + 1]
        n -= 1
    return n, length, lost, k


@njit_cached
def _top3_nb(dist, r, m, u):
    """The three cheapest edges ``t`` of ``r[:m]`` (between ``r[t]`` and ``r[t + 1]``) to insert ``u`` into:
    ``(c1, e1, c2, e2, c3, e3)``, costs ascending (``e = -1``, ``c = inf`` where the tour has fewer edges)."""
    c1 = np.inf
    c2 = np.inf
    c3 = np.inf
    e1 = -1
    e2 = -1
    e3 = -1
    for t in range(m - 1):
        c = dist[r[t], u] + dist[u, r[t + 1]] - dist[r[t], r[t + 1]]
        if c < c1:
            c3, e3 = c2, e2
            c2, e2 = c1, e1
            c1, e1 = c, t
        elif c < c2:
            c3, e3 = c2, e2
            c2, e2 = c, t
        elif c < c3:
            c3, e3 = c, t
    return c1, e1, c2, e2, c3, e3


@njit_cached
def _without_nb(dist, r, p, u, c1, e1, c2, e2, c3, e3):
    """Length change of ``r`` when ``r[p]`` is shortcut and ``u`` inserted at its cheapest place of the
    shortened tour: ``(delta, e)``, ``e = -1`` when ``u`` takes ``r[p]``'s place, else the edge of ``r``."""
    a = r[p - 1]
    v = r[p]
    b = r[p + 1]
    ins = dist[a, u] + dist[u, b] - dist[a, b]
    e = -1
    if e1 >= 0 and e1 != p - 1 and e1 != p:
        if c1 < ins:
            ins, e = c1, e1
    elif e2 >= 0 and e2 != p - 1 and e2 != p:
        if c2 < ins:
            ins, e = c2, e2
    elif e3 >= 0 and e3 != p - 1 and e3 != p:
        if c3 < ins:
            ins, e = c3, e3
    return ins - (dist[a, v] + dist[v, b] - dist[a, b]), e


@njit_cached
def _replace_nb(r, m, p, u, e, tmp):
    """``r[:m]`` with ``r[p]`` removed and ``u`` inserted after ``r[e]`` (``e = -1``: at ``p``), in place."""
    if e < 0:
        r[p] = u
        return
    n = 0
    for t in range(m):
        if t != p:
            tmp[n] = r[t]
            n += 1
        if t == e:
            tmp[n] = u
            n += 1
    for t in range(m):
        r[t] = tmp[t]


@njit_cached
def _movable_nb(dist, routes, ms, lengths, budgets, tour_of, cost, movable, changed, n_changed):
    """``movable[x]``: visited location ``x`` fits into another agent's tour as the tours are now.

    ``cost[x, k]`` caches the cheapest insertion of ``x`` into tour ``k``; with ``n_changed < 0`` it is
    computed in full, else only for the tours ``changed[:n_changed]`` (every node's entry for them, and every
    entry of the nodes now in them), which is what a move changes. ``tour_of`` is refreshed."""
    M = routes.shape[0]
    L = dist.shape[0]
    was = tour_of.copy()
    tour_of[:] = -1
    for j in range(M):
        for t in range(1, ms[j] - 1):
            tour_of[routes[j, t]] = j
    hit = np.zeros(M, dtype=np.bool_)
    for i in range(max(n_changed, 0)):
        hit[changed[i]] = True
    for x in range(L):
        j = tour_of[x]
        movable[x] = False
        if j < 0:
            continue
        full = n_changed < 0 or hit[j] or was[x] != j
        for k in range(M):
            if k == j or not (full or hit[k]):
                continue
            _, c = rk.best_insertion_nb(dist, routes[k, 0], routes[k, ms[k] - 1], routes[k, 1:], ms[k] - 2, x)
            cost[x, k] = c
        for k in range(M):
            if k != j and cost[x, k] <= budgets[k] - lengths[k]:
                movable[x] = True
                break


@njit_cached
def _settle_nb(dist, r, m_old, m_new, backup, budget, reoptimize):
    """Finish a move on tour ``r`` (now ``m_new`` entries; ``backup[:m_old]`` is the tour before it):
    re-improve with ``reoptimize``, measure exactly, and restore the backup if rounding in the incremental
    lengths put the tour over ``budget``. Returns the new length, or ``-1.0`` if the move was undone."""
    if reoptimize and m_new > 3:
        rk.improve_route_nb(dist, r, m_new, -1)
    new = rk.route_length_nb(dist, r, m_new)
    if new > budget:
        r[:m_old] = backup[:m_old]
        return -1.0
    return new


@njit_cached
def _unvisited_nb(visited, phi_loc, pool):
    """The unvisited locations of positive ``phi`` into ``pool``, in index order; returns how many."""
    n = 0
    for x in range(visited.shape[0]):
        if not visited[x] and phi_loc[x] > 0.0:
            pool[n] = x
            n += 1
    return n


@njit_cached
def _scan_nb(dist, routes, ms, lengths, budgets, rew_loc, movable, u):
    """The relocate and swap candidates for ``u`` over every tour position ``p`` (``u`` in for ``routes[j, p]``
    shortcut, at its cheapest place; see :func:`_without_nb`): ``(rj, rp, re)`` the shortest fitting tour
    where the node out is movable, ``(bj, bp, be)`` the largest gain ``r_u - r_v > 0`` that fits (ties: the
    shorter tour); ``-1`` where none."""
    M = routes.shape[0]
    best_gain = 0.0
    best_len = np.inf
    bj = bp = be = -1
    rel_len = np.inf
    rj = rp = re = -1
    for j in range(M):
        m = ms[j]
        if m <= 2:
            continue
        r = routes[j]
        c1, e1, c2, e2, c3, e3 = _top3_nb(dist, r, m, u)
        for p in range(1, m - 1):
            v = r[p]
            gain = rew_loc[u] - rew_loc[v]
            if not movable[v] and (gain <= 0.0 or gain < best_gain):
                continue
            delta, e = _without_nb(dist, r, p, u, c1, e1, c2, e2, c3, e3)
            new = lengths[j] + delta
            if new > budgets[j]:
                continue
            if movable[v] and new < rel_len:
                rel_len = new
                rj, rp, re = j, p, e
            if gain > 0.0 and gain >= best_gain and (gain > best_gain or new < best_len):
                best_gain = gain
                best_len = new
                bj, bp, be = j, p, e
    return rj, rp, re, bj, bp, be


@njit_cached
def _relocate_nb(dist, routes, ms, lengths, budgets, j, p, e, u, reoptimize, ws):
    """Move 1: ``v = routes[j, p]`` to its cheapest fitting place in another tour, ``u`` into ``j`` in its
    place (after edge ``e``, see :func:`_replace_nb`); both tours settled (:func:`_settle_nb`). Returns the
    other tour, or ``-1`` with both tours as they were."""
    M = routes.shape[0]
    r = routes[j]
    m = ms[j]
    v = r[p]
    ws.backup[:m] = r[:m]
    _replace_nb(r, m, p, u, e, ws.tmp)
    bk = -1
    bq = -1
    bc = np.inf
    for k in range(M):
        if k == j:
            continue
        q, c = rk.best_insertion_nb(dist, routes[k, 0], routes[k, ms[k] - 1], routes[k, 1:], ms[k] - 2, v)
        if c <= budgets[k] - lengths[k] and c < bc:
            bc, bk, bq = c, k, q
    if bk < 0:
        r[:m] = ws.backup[:m]
        return -1
    mk = ms[bk]
    other = routes[bk]
    ws.backup_k[:mk] = other[:mk]
    for t in range(mk, bq + 1, -1):
        other[t] = other[t - 1]
    other[bq + 1] = v
    len_k = _settle_nb(dist, other, mk, mk + 1, ws.backup_k, budgets[bk], reoptimize)
    if len_k < 0.0:
        r[:m] = ws.backup[:m]
        return -1
    len_j = _settle_nb(dist, r, m, m, ws.backup, budgets[j], reoptimize)
    if len_j < 0.0:
        other[:mk] = ws.backup_k[:mk]
        return -1
    lengths[j] = len_j
    lengths[bk] = len_k
    ms[bk] = mk + 1
    return bk


@njit_cached
def _one_for_k_nb(dist, routes, ms, lengths, budgets, rew_loc, u, ws):
    """Move 3: ``u`` at its cheapest place of each tour, the tour pruned until it fits
    (:func:`_insert_prune_nb`); applies the tour of the largest gain ``r_u - lost > 0`` (ties: the shorter)
    to ``routes`` (the tour before it in ``ws.backup``, the nodes out in ``ws.out``). Returns ``(j, m, k_out)``,
    ``j = -1`` where none gains."""
    M = routes.shape[0]
    best_gain = 0.0
    best_len = np.inf
    bj = -1
    be = -1
    for j in range(M):
        m = ms[j]
        if m <= 3:
            continue
        r = routes[j]
        e, _ = rk.best_insertion_nb(dist, r[0], r[m - 1], r[1:], m - 2, u)  # after r[e]
        _, new, lost, _ = _insert_prune_nb(dist, r, m, lengths[j], u, e, budgets[j], rew_loc, ws.tmp, ws.out)
        gain = rew_loc[u] - lost
        better = gain > best_gain or (gain == best_gain and new < best_len)
        if new <= budgets[j] and gain > 0.0 and better:
            best_gain, best_len, bj, be = gain, new, j, e
    if bj < 0:
        return -1, 0, 0
    r = routes[bj]
    m = ms[bj]
    ws.backup[:m] = r[:m]
    n, _, _, k_out = _insert_prune_nb(dist, r, m, lengths[bj], u, be, budgets[bj], rew_loc, ws.tmp, ws.out)
    for t in range(n):
        r[t] = ws.tmp[t]
    return bj, n, k_out


@njit_cached
def _swap_nb(routes, ms, j, p, e, u, ws):
    """Move 2: ``u`` in for ``routes[j, p]`` (after edge ``e``); the tour before it in ``ws.backup``, the node
    out in ``ws.out[0]``. Returns ``(m, 1)``: the tour's size and the number of nodes out."""
    r = routes[j]
    m = ms[j]
    ws.backup[:m] = r[:m]
    ws.out[0] = r[p]
    _replace_nb(r, m, p, u, e, ws.tmp)
    return m, 1


Workspace = namedtuple(
    "Workspace", ["pool", "tmp", "out", "backup", "backup_k", "movable", "tour_of", "cost", "changed"]
)


@njit_cached
def _workspace_nb(L, M, width):
    return Workspace(
        np.empty(L, dtype=np.int64),
        np.empty(width + 1, dtype=np.int64),
        np.empty(width, dtype=np.int64),
        np.empty(width, dtype=np.int64),
        np.empty(width, dtype=np.int64),
        np.zeros(L, dtype=np.bool_),
        np.full(L, -1, dtype=np.int64),
        np.empty((L, M)),
        np.empty(2, dtype=np.int64),
    )


@njit_cached
def _exchange_pass_nb(dist, routes, ms, lengths, budgets, rew_loc, visited, reoptimize, n_pool, ws):
    """One pass of Stage V over the unvisited nodes ``ws.pool[:n_pool]`` by decreasing reward; returns the
    number of moves."""
    M = routes.shape[0]
    order = np.argsort(-rew_loc[ws.pool[:n_pool]], kind="mergesort")
    moves = 0
    n_changed = -1  # every tour may have changed (Stage IV ran): the cache in full
    for k in range(n_pool):
        u = ws.pool[order[k]]
        if visited[u]:
            continue
        if n_changed != 0 and M > 1:
            _movable_nb(dist, routes, ms, lengths, budgets, ws.tour_of, ws.cost, ws.movable, ws.changed, n_changed)
            n_changed = 0
        rj, rp, re, bj, bp, be = _scan_nb(dist, routes, ms, lengths, budgets, rew_loc, ws.movable, u)
        if rj >= 0:  # 1. relocate v, u takes the room
            v = routes[rj, rp]
            bk = _relocate_nb(dist, routes, ms, lengths, budgets, rj, rp, re, u, reoptimize, ws)
            if bk >= 0:
                visited[u] = True
                moves += 1
                ws.changed[0] = rj
                ws.changed[1] = bk
                n_changed = 2
                continue
            ws.movable[v] = False
        if bj < 0:  # 3. no single swap fits: 1-for-k
            bj, n, k_out = _one_for_k_nb(dist, routes, ms, lengths, budgets, rew_loc, u, ws)
            if bj < 0:
                continue
        else:  # 2. swap
            n, k_out = _swap_nb(routes, ms, bj, bp, be, u, ws)
        new = _settle_nb(dist, routes[bj], ms[bj], n, ws.backup, budgets[bj], reoptimize)
        if new < 0.0:
            continue
        ms[bj] = n
        lengths[bj] = new
        visited[u] = True
        for t in range(k_out):
            visited[ws.out[t]] = False
        moves += 1
        ws.changed[0] = bj
        n_changed = 1
    return moves


@njit_cached
def _exchange_nb(dist, routes, ms, lengths, budgets, rew_loc, phi_loc, visited, reoptimize):
    """Stage V (extension): make room for unvisited nodes, or swap them in for visited ones of less reward.

    Unvisited nodes ``u`` with ``phi > 0`` are taken by decreasing reward; for each, in this order:

    1. *relocate* (:func:`_relocate_nb`): a visited ``v`` moves to another agent's tour where it fits
       (cheapest place), and ``u`` takes its cheapest place in the tour ``v`` left, which must then fit
       (gain ``r_u``);
    2. *swap* (:func:`_swap_nb`): over every tour and every visited ``v`` with ``r_v < r_u``, the tour with
       ``v`` shortcut and ``u`` at its cheapest place must fit (the three cheapest edges of each tour are
       kept, so this is ``O(m)`` per tour, :func:`_scan_nb`); the largest gain ``r_u - r_v`` is taken (ties:
       the shorter tour);
    3. *1-for-k* (:func:`_one_for_k_nb`): where no single swap fits, ``u`` goes in at its cheapest place of
       each tour and the tour is pruned by the ratio rule until it fits; the tour that loses the least reward
       is taken if it loses less than ``r_u``.

    Every move ends in the one settle step (:func:`_settle_nb`: re-improved with ``reoptimize``, measured
    exactly, undone if rounding put a tour over its budget). After each pass Stage IV runs on the nodes still
    unvisited (a swapped-out node may fit elsewhere); at most :data:`EXCHANGE_PASSES` passes, while a pass
    changes something. ``visited (L,)`` is updated in place. Returns the number of moves."""
    M = routes.shape[0]
    ws = _workspace_nb(dist.shape[0], M, routes.shape[1])
    swaps = 0
    for _ in range(EXCHANGE_PASSES):
        n_pool = _unvisited_nb(visited, phi_loc, ws.pool)
        if n_pool == 0:
            return swaps
        moved = _exchange_pass_nb(dist, routes, ms, lengths, budgets, rew_loc, visited, reoptimize, n_pool, ws)
        if moved == 0:
            return swaps
        swaps += moved
        n_pool = _unvisited_nb(visited, phi_loc, ws.pool)
        if n_pool > 0 and _reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, ws.pool, n_pool, reoptimize) > 0:
            for j in range(M):
                for t in range(1, ms[j] - 1):
                    visited[routes[j, t]] = True
    return swaps


#: The instance as the kernels take it (:meth:`InstanceArrays.kernel`).
