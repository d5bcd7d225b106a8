"""Ruin and recreate in one compiled loop (the search of ``city``; see :mod:`solvers.routing.granular`)."""

from __future__ import annotations

import numpy as np

from ..kernel import _xorshift, njit_cached
from .fill import fill_nb, push_nodes_nb
from .ls import local_search_nb
from .space import REFILL_K, depots_of, tour_len_nb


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
def _pick_region(nbr, where, reg, region, state):
    """A random served node and the served nodes nearest to it, ``region // 3 .. region`` of them in all,
    into ``reg``: ``(count, state)``; count 0 when a few draws found no served node."""
    N = where.shape[0]
    x = -1
    for _t in range(64):
        state = _xorshift(state)
        u = np.int64(state % np.uint64(N))
        if where[u] >= 0:
            x = u
            break
    if x < 0:
        return 0, state
    state = _xorshift(state)
    lo = max(1, region // 3)
    size = lo + np.int64(state % np.uint64(region - lo + 1))
    nr = 1
    reg[0] = x
    for t in range(nbr.shape[1]):
        if nr >= size:
            break
        v = nbr[x, t]
        if v >= 0 and where[v] >= 0:
            reg[nr] = v
            nr += 1
    return nr, state


@njit_cached
def _ruin(geo, nbr, st, nodes, sides, queue, inq):
    """Remove ``nodes`` from their tours and repair each changed tour with granular 2-opt + or-opt around
    its gaps; returns the changed agents."""
    T, cnt, lens, caps, starts, ends, where, posn, _rewards = st
    agents, ns = remove_nodes_nb(geo, T, cnt, lens, starts, ends, where, posn, nodes, sides)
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
    return agents


@njit_cached
def _refill_candidates(nbr, where, nodes, cand, mark):
    """The removed ``nodes`` and the free nodes among their first ``REFILL_K`` candidates, each once, into
    ``cand``; returns how many."""
    nc = 0
    for t in range(nodes.shape[0]):
        u = nodes[t]
        if not mark[u]:
            mark[u] = True
            cand[nc] = u
            nc += 1
        for q in range(min(nbr.shape[1], REFILL_K)):
            v = nbr[u, q]
            if v >= 0 and where[v] < 0 and not mark[v]:
                mark[v] = True
                cand[nc] = v
                nc += 1
    for t in range(nc):
        mark[cand[t]] = False
    return nc


@njit_cached
def _settle(geo, st, kept, arew, agents, reward, length, seen, touched, out, thr, dirty, record):
    """Keep the state when it collects more reward, as much with less length, or (record-to-record travel)
    at most ``thr`` less than the best state's reward ``record``; then copy its changed tours into
    ``kept = (bT, bcnt, blens)`` and ``arew`` and
    mark them in ``dirty``; else restore the changed tours from ``kept``. Returns the kept ``(reward,
    length)``; ``out[0:3]`` count the improvements and the reward and length moved."""
    T, cnt, lens, _caps, _starts, _ends, _where, _posn, rewards = st
    bT, bcnt, blens = kept
    D = depots_of(geo)
    nt = 0  # the tours that differ from the kept copy: those the ruin changed, then any other
    for a in range(agents.shape[0]):
        if not seen[agents[a]]:
            seen[agents[a]] = True
            touched[nt] = agents[a]
            nt += 1
    for j in range(cnt.shape[0]):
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
    if (
        new_reward > reward + tol
        or (new_reward >= reward - tol and new_length < length - 1e-12)
        or (thr > 0.0 and record - thr <= new_reward < reward - tol)
    ):
        if new_reward > reward + tol:
            out[0] += 1
        out[1] += new_reward - reward
        out[2] += new_length - length
        for t in range(nt):
            j = touched[t]
            r = 0.0
            for q in range(cnt[j]):
                bT[j, q] = T[j, q]
                r += rewards[T[j, q] - D]
            bcnt[j] = cnt[j]
            blens[j] = lens[j]
            arew[j] = r
            dirty[j] = True
        return new_reward, new_length
    _restore_tours(D, st, kept, touched[:nt])
    return reward, length


@njit_cached
def _restore_tours(D, st, src, agents):
    """Put the tours of ``agents`` back from ``src = (bT, bcnt, blens)`` (with their ``where``, ``posn``)."""
    T, cnt, lens, _caps, _starts, _ends, where, posn, _rewards = st
    bT, bcnt, blens = src
    for t in range(agents.shape[0]):
        j = agents[t]
        for q in range(cnt[j]):
            where[T[j, q] - D] = -1
    for t in range(agents.shape[0]):
        j = agents[t]
        for q in range(bcnt[j]):
            T[j, q] = bT[j, q]
            where[T[j, q] - D] = j
            posn[T[j, q] - D] = q
        cnt[j] = bcnt[j]
        lens[j] = blens[j]


@njit_cached
def _keep_best(st, best, reward, length):
    """Copy the tours that differ from the best state into it when the state is better (more reward, or as
    much with less length)."""
    T, cnt, lens = st[0], st[1], st[2]
    gT, gcnt, glens, dirty, gval = best
    tol = 1e-9 * max(1.0, abs(gval[0]))
    if not (reward > gval[0] + tol or (reward >= gval[0] - tol and length < gval[1] - 1e-12)):
        return
    for j in range(cnt.shape[0]):
        if dirty[j]:
            for q in range(cnt[j]):
                gT[j, q] = T[j, q]
            gcnt[j] = cnt[j]
            glens[j] = lens[j]
            dirty[j] = False
    gval[0] = reward
    gval[1] = length


@njit_cached
def restore_best_nb(geo, st, best):
    """Put the best state back into ``st`` (its tours, ``where`` and ``posn``)."""
    gT, gcnt, glens, dirty, _gval = best
    _restore_tours(depots_of(geo), st, (gT, gcnt, glens), np.flatnonzero(dirty))
    dirty[:] = False


@njit_cached
def lns_nb(geo, nbr, rptr, ridx, st, hp, kept, arew, mode, region, iterations, state, out, thr, best):
    """``iterations`` ruin-and-recreate steps (see :mod:`solvers.heuristics.city`) on the state ``st``, whose copy
    ``kept = (bT, bcnt, blens)`` and per-agent rewards ``arew`` it keeps equal to the state between steps. A step
    that ends at most ``thr`` below the best reward met is accepted too (record-to-record travel); ``best = (gT,
    gcnt, glens, dirty, gval)`` keeps the best state met (``gval = [reward, length]``; ``dirty``: the tours that
    differ from it). Random draws from the xorshift ``state`` (returned). ``out`` accumulates ``[improvements,
    reward delta, length delta, heap overflows, iterations]``; a heap overflow ends the call early (the caller grows
    the heap)."""
    where = st[6]
    hsize = hp[7]
    N = where.shape[0]
    M = st[1].shape[0]
    sides = np.empty(2 * region + 2, dtype=np.int64)
    queue = np.empty(N + 1, dtype=np.int64)
    inq = np.zeros(N, dtype=np.bool_)
    reg = np.empty(region, dtype=np.int64)
    cand = np.empty(region * (nbr.shape[1] + 1), dtype=np.int64)
    mark = np.zeros(N, dtype=np.bool_)
    seen = np.zeros(M, dtype=np.bool_)
    touched = np.empty(M, dtype=np.int64)
    reward = 0.0
    length = 0.0
    for j in range(M):
        reward += arew[j]
        length += kept[2][j]
    for _ in range(iterations):
        nr, state = _pick_region(nbr, where, reg, region, state)
        if nr == 0:
            break
        out[4] += 1
        agents = _ruin(geo, nbr, st, reg[:nr], sides, queue, inq)
        nc = _refill_candidates(nbr, where, reg[:nr], cand, mark)
        hsize[0] = 0
        push_nodes_nb(geo, nbr, st, hp, mode, cand[:nc], agents)
        fill_nb(geo, nbr, rptr, ridx, st, hp, mode, 0, 0, 1 << 62)
        reward, length = _settle(
            geo, st, kept, arew, agents, reward, length, seen, touched, out, thr, best[3], best[4][0]
        )
        _keep_best(st, best, reward, length)
        if hsize[1] != 0:
            out[3] += 1
            break
    return state
