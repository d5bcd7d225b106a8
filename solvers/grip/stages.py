"""Stages III-IV of a GRIP rollout as numba kernels: Algorithm 1 (pruning), Algorithm 2 (reinsertion) and the
polish-and-reinsert rounds (see :mod:`solvers.grip.rollout` for the rules)."""

from __future__ import annotations

import numpy as np

from solvers.routing import kernel as rk
from solvers.routing.kernel import njit_cached

#: Most Stage IV re-runs after polishing (each only while polishing freed length and Stage IV inserted).
POLISH_ROUNDS = 3


@njit_cached
def _prune_nb(dist, route, m, rew_loc, budget, alpha, mode, reoptimize, removed, n_removed):
    """Algorithm 1 on ``route[:m]`` in place; removed locations are appended to ``removed``.

    Returns ``(m, L, n_removed)``."""
    L = rk.route_length_nb(dist, route, m)
    while L > budget and m > 2:
        R = 0.0
        for p in range(1, m - 1):
            R += rew_loc[route[p]]
        best = -np.inf
        best_p = 1
        for p in range(1, m - 1):
            if m == 3:
                dL = L
            else:
                a = route[p - 1]
                x = route[p]
                b = route[p + 1]
                dL = dist[a, x] + dist[x, b] - dist[a, b]
            fl = dL / L if L > 0 else 0.0
            fr = rew_loc[route[p]] / R if R > 0 else 0.0
            if mode == 0:
                score = alpha * fl + (1.0 - alpha) * (1.0 - fr)
            elif mode == 1:
                score = alpha * (1.0 - fl) + (1.0 - alpha) * fr
            else:
                score = dL / max(rew_loc[route[p]], 1e-300)
            if score > best:
                best = score
                best_p = p
        removed[n_removed] = route[best_p]
        n_removed += 1
        for t in range(best_p, m - 1):
            route[t] = route[t + 1]
        m -= 1
        if reoptimize and m > 3:
            rk.improve_route_nb(dist, route, m, -1)
        L = rk.route_length_nb(dist, route, m)
    return m, L, n_removed


@njit_cached
def _reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, pool, n_pool, reoptimize):
    """Algorithm 2 over ``pool[:n_pool]`` (locations); routes updated in place. Returns the count inserted."""
    M = routes.shape[0]
    cost = np.empty((M, n_pool))
    pos = np.empty((M, n_pool), dtype=np.int64)
    alive = np.ones(n_pool, dtype=np.bool_)
    for j in range(M):
        m = ms[j]
        for u in range(n_pool):
            p, c = rk.best_insertion_nb(dist, routes[j, 0], routes[j, m - 1], routes[j, 1:], m - 2, pool[u])
            pos[j, u] = p
            cost[j, u] = c
    inserted = 0
    while True:
        best = 0.0
        bj = -1
        bu = -1
        for j in range(M):
            slack = budgets[j] - lengths[j]
            for u in range(n_pool):
                if not alive[u]:
                    continue
                c = cost[j, u]
                if c > slack:
                    continue
                phi = phi_loc[pool[u]]
                if phi <= 0.0:
                    continue
                g = np.inf if c <= 0.0 else phi / c
                if g > best:
                    best = g
                    bj = j
                    bu = u
        if bj < 0:
            break
        m = ms[bj]
        q = pos[bj, bu]  # tour position: between route[q] and route[q + 1]
        x = pool[bu]
        for t in range(m, q + 1, -1):
            routes[bj, t] = routes[bj, t - 1]
        routes[bj, q + 1] = x
        m += 1
        ms[bj] = m
        alive[bu] = False
        inserted += 1
        changed = False
        if reoptimize and m > 3:
            changed = rk.improve_route_nb(dist, routes[bj], m, -1) > 0
        lengths[bj] = rk.route_length_nb(dist, routes[bj], m)
        a = routes[bj, q]
        b = routes[bj, q + 2]
        for u in range(n_pool):
            if not alive[u]:
                continue
            y = pool[u]
            if changed or pos[bj, u] == q:
                # the best edge of u was broken (or the tour was re-optimised): rescan the tour
                pp, c = rk.best_insertion_nb(dist, routes[bj, 0], routes[bj, m - 1], routes[bj, 1:], m - 2, y)
                pos[bj, u] = pp
                cost[bj, u] = c
            else:  # only the two new edges (a, x) and (x, b) can beat the old best
                pos[bj, u], cost[bj, u] = rk.insertion_after_insert_nb(
                    dist, a, x, b, q, y, pos[bj, u], cost[bj, u], False
                )
    return inserted


@njit_cached
def _polish_reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, pool, n_pool, reoptimize, polish, before):
    """Polish every tour that Stage IV grew (``ms > before``), then run Stage IV again on the nodes of
    ``pool[:n_pool]`` still unvisited; repeat while a tour got shorter and Stage IV inserted (at most
    :data:`POLISH_ROUNDS` times). ``before`` is updated in place."""
    M = routes.shape[0]
    L = dist.shape[0]
    rest = np.empty(n_pool, dtype=np.int64)
    for _ in range(POLISH_ROUNDS):
        shorter = False
        for j in range(M):
            if ms[j] > before[j]:
                rk.perturb_route_nb(dist, routes[j], ms[j], polish, j)
                new = rk.route_length_nb(dist, routes[j], ms[j])
                if new < lengths[j]:
                    shorter = True
                lengths[j] = new
            before[j] = ms[j]
        if not shorter:
            return
        on = np.zeros(L, dtype=np.bool_)
        for j in range(M):
            for t in range(1, ms[j] - 1):
                on[routes[j, t]] = True
        n_rest = 0
        for u in range(n_pool):
            if not on[pool[u]]:
                rest[n_rest] = pool[u]
                n_rest += 1
        if n_rest == 0 or _reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, rest, n_rest, reoptimize) == 0:
            return
