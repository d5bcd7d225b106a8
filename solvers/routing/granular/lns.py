"""Ruin and recreate in one compiled loop (the search of ``city``; see :mod:`solvers.routing.granular`)."""

from __future__ import annotations

import numpy as np

from ..kernel import _xorshift, njit_cached
from .fill import fill_nb, seed_for_nb
from .ls import local_search_nb
from .space import REFILL_K, best_for_nb, depots_of, heap_push_nb, tour_len_nb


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
