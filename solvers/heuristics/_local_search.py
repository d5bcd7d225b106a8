"""Shared numba state and moves of the ``insertion`` greedy and the ``refine`` local search.

The search state of an instance with M agents and N nodes (D depots, node ``i`` at location ``D + i``):

- ``T``: ``(M, N)`` int64, row ``j`` holds agent ``j``'s tour as *location* indices in its first ``cnt[j]``
  entries.
- ``cnt``: ``(M,)`` int64 tour sizes; ``lens``: ``(M,)`` float64 tour lengths (0 for an empty tour).
- ``visited``: ``(N,)`` bool, node served by some agent.
- ``caps``: ``(M,)`` float64 length caps (the budget plus a sliver of the checker's tolerance, see
  :func:`caps_for`); every state the searches reach keeps ``lens <= caps``.
- ``cost`` / ``pos``: ``(M, N)`` best insertion delta / position of each unvisited node in each tour (rows are
  recomputed only for the agent whose tour changed).

Tours are edited in place; the routing itself (2-opt, or-opt, insertion deltas) is the kernel's,
:mod:`solvers.routing.kernel`.
"""

from __future__ import annotations

import numpy as np

from mssbcr import Instance, Solution
from mssbcr.solution import budget_limit
from solvers.routing.kernel import (
    IMPROVE_EPS,
    best_insertion_nb,
    improve_route_nb,
    insertion_after_insert_nb,
    njit_cached,
    route_length_nb,
    tour_length_nb,
)

from ._insertion_kernels import (
    RATIO_REWARD,
    RATIO_REWARD_PER_LENGTH,
    _best_fitting_nb,
    select_insertion_nb,
)

#: Share of the checker's relative tolerance (:data:`mssbcr.FEASIBILITY_TOL`) the searches may use: tours are
#: kept within ``budget + CAP_SHARE * FEASIBILITY_TOL * max(1, budget)``, far inside what the checker accepts
#: even after its own (differently ordered) floating-point sum.
CAP_SHARE = 0.1


def caps_for(instance: Instance) -> np.ndarray:
    """``(M,)`` length caps: each budget plus ``CAP_SHARE`` of the checker's tolerance."""
    b = np.asarray(instance.budgets, dtype=np.float64)
    return budget_limit(b, share=CAP_SHARE)


def empty_state(instance: Instance) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(T, cnt, lens, visited)`` of the all-idle solution."""
    M, N = instance.num_agents, instance.num_nodes
    return (
        np.zeros((M, max(N, 1)), dtype=np.int64),
        np.zeros(M, dtype=np.int64),
        np.zeros(M, dtype=np.float64),
        np.zeros(N, dtype=np.bool_),
    )


def state_from_solution(
    instance: Instance, solution: Solution
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``(T, cnt, lens, visited)`` holding ``solution`` (structurally valid: the caller checks it)."""
    T, cnt, lens, visited = empty_state(instance)
    D = instance.num_depots
    dist = instance.dist
    for j, tour in enumerate(solution.tours):
        n = len(tour)
        T[j, :n] = np.asarray(tour, dtype=np.int64) + D
        cnt[j] = n
        lens[j] = tour_length_nb(dist, int(instance.starts[j]), int(instance.ends[j]), T[j, :n])
        visited[list(tour)] = True
    return T, cnt, lens, visited


def state_to_solution(T: np.ndarray, cnt: np.ndarray, D: int) -> Solution:
    """The :class:`mssbcr.Solution` (node indices) of a state."""
    return Solution([(T[j, : cnt[j]] - D).tolist() for j in range(cnt.shape[0])])


# ---------------------------------------------------------------------------------------------- primitives
@njit_cached
def insert_at_nb(T, cnt, j, p, loc):
    """Insert location ``loc`` before position ``p`` of agent ``j``'s tour."""
    n = cnt[j]
    for t in range(n, p, -1):
        T[j, t] = T[j, t - 1]
    T[j, p] = loc
    cnt[j] = n + 1


@njit_cached
def remove_at_nb(T, cnt, j, p):
    """Remove position ``p`` of agent ``j``'s tour; returns the location removed."""
    n = cnt[j]
    loc = T[j, p]
    for t in range(p, n - 1):
        T[j, t] = T[j, t + 1]
    cnt[j] = n - 1
    return loc


@njit_cached
def improve_agent_nb(dist, starts, ends, T, cnt, lens, j, rbuf):
    """2-opt + or-opt agent ``j``'s tour in place and refresh ``lens[j]`` (exact recomputed length)."""
    n = cnt[j]
    if n >= 2:
        rbuf[0] = starts[j]
        for t in range(n):
            rbuf[t + 1] = T[j, t]
        rbuf[n + 1] = ends[j]
        improve_route_nb(dist, rbuf, n + 2, -1)
        for t in range(n):
            T[j, t] = rbuf[t + 1]
    lens[j] = tour_length_nb(dist, starts[j], ends[j], T[j, :n])


@njit_cached
def recompute_row_nb(dist, starts, ends, T, cnt, j, D, visited, pos, cost):
    """Best insertion of every unvisited node into agent ``j``'s tour (row ``j`` of ``pos``, ``cost``)."""
    N = visited.shape[0]
    tour = T[j]
    n = cnt[j]
    for i in range(N):
        if visited[i]:
            continue
        p, c = best_insertion_nb(dist, starts[j], ends[j], tour, n, D + i)
        pos[j, i] = p
        cost[j, i] = c


@njit_cached
def greedy_insert_nb(
    dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, pos, cost, mode, improve, max_steps, rbuf
):
    """Up to ``max_steps`` cost-benefit insertions (``cost``/``pos`` must be current for every agent).

    Each step inserts the best fitting (node, agent, position) (see :func:`select_insertion_nb`),
    re-optimises that tour with 2-opt + or-opt if ``improve`` (the shorter tour may then fit more), and
    recomputes only that agent's row of insertion costs. Returns the number of insertions; fewer than
    ``max_steps`` means nothing fits any more.
    """
    steps = 0
    while steps < max_steps:
        j, i = select_insertion_nb(cost, lens, caps, rewards, visited, mode)
        if j < 0:
            break
        insert_at_nb(T, cnt, j, pos[j, i], D + i)
        visited[i] = True
        if improve:
            improve_agent_nb(dist, starts, ends, T, cnt, lens, j, rbuf)
        else:
            lens[j] = tour_length_nb(dist, starts[j], ends[j], T[j, : cnt[j]])
        recompute_row_nb(dist, starts, ends, T, cnt, j, D, visited, pos, cost)
        steps += 1
    return steps


# ---------------------------------------------------------------------------------------------- refine moves
@njit_cached
def _len_without(dist, s, e, tour, n, p, full):
    """Length of ``tour[:n]`` (of length ``full``) without position ``p`` (0 when it was the only node)."""
    if n == 1:
        return 0.0
    u = s if p == 0 else tour[p - 1]
    w = e if p == n - 1 else tour[p + 1]
    x = tour[p]
    return full - (dist[u, x] + dist[x, w] - dist[u, w])


@njit_cached
def _best_insertion_skip(dist, s, e, tour, n, skip, loc):
    """Best insertion of ``loc`` into ``tour[:n]`` with position ``skip`` removed: ``(p, delta)``, ``p``
    indexing the shortened tour."""
    if n == 1:
        return 0, dist[s, loc] + dist[loc, e]
    best = np.inf
    bp = 0
    prev = s
    q = 0
    for t in range(n + 1):
        if t == skip:
            continue
        nxt = e if t == n else tour[t]
        c = dist[prev, loc] + dist[loc, nxt] - dist[prev, nxt]
        if c < best:
            best = c
            bp = q
        prev = nxt
        q += 1
        if t == n:
            break
    return bp, best


@njit_cached
def _pair_moved(dist, starts, ends, T, cnt, lens, changed, active, a, b):
    """After a move between the tours of agents ``a`` and ``b``: their exact lengths, and both changed and
    active."""
    lens[a] = tour_length_nb(dist, starts[a], ends[a], T[a, : cnt[a]])
    lens[b] = tour_length_nb(dist, starts[b], ends[b], T[b, : cnt[b]])
    changed[a] = True
    changed[b] = True
    active[a] = True
    active[b] = True


@njit_cached
def _relocate_at(dist, starts, ends, caps, T, cnt, lens, changed, active, a, p):
    """The first improving relocation of position ``p`` of agent ``a``'s tour to another agent (see
    :func:`relocate_nb`); returns whether one was applied."""
    x = T[a, p]
    new_a = _len_without(dist, starts[a], ends[a], T[a], cnt[a], p, lens[a])
    gain = lens[a] - new_a
    for b in range(cnt.shape[0]):
        if not (active[a] or active[b]):
            continue
        if b == a:
            continue
        q, c = best_insertion_nb(dist, starts[b], ends[b], T[b], cnt[b], x)
        if lens[b] + c > caps[b]:
            continue
        if c < gain - IMPROVE_EPS * (1.0 + lens[a] + lens[b]):
            remove_at_nb(T, cnt, a, p)
            insert_at_nb(T, cnt, b, q, x)
            _pair_moved(dist, starts, ends, T, cnt, lens, changed, active, a, b)
            return True
    return False


@njit_cached
def relocate_nb(dist, starts, ends, caps, T, cnt, lens, changed, active):
    """Move one visited node to another agent where that shortens the total length and fits the cap.

    First improvement over (agent a, position p, agent b); returns the number of moves applied and marks the
    agents touched in ``changed``. Only pairs with an ``active`` agent are tried (a pair of tours that had no
    improving move before has none while both stay unchanged); agents it modifies become active.
    """
    moves = 0
    for a in range(cnt.shape[0]):
        p = 0
        while p < cnt[a]:
            if _relocate_at(dist, starts, ends, caps, T, cnt, lens, changed, active, a, p):
                moves += 1
            else:
                p += 1
    return moves


@njit_cached
def _cross_row(dist, s, e, tour, n, other, m, rc, rp):
    """Best insertion of each ``other[q]`` (``q < m``) into ``tour[:n]``: ``rc[q]``, ``rp[q]``."""
    for q in range(m):
        pq, cq = best_insertion_nb(dist, s, e, tour, n, other[q])
        rp[q] = pq
        rc[q] = cq


@njit_cached
def swap_nb(dist, starts, ends, caps, T, cnt, lens, changed, active):
    """Exchange two nodes of different agents (each re-inserted at its best position) where that shortens the
    total length and both tours fit their caps. First improvement; returns the number of moves applied.
    Pairs and ``active`` as for :func:`relocate_nb`. Each node's best insertion into the other tour is kept
    per pair, so the cost into the tour without the partner comes in O(1) (:func:`_skip_cost`)."""
    M = cnt.shape[0]
    N = T.shape[1]
    ra_c = np.empty(N, dtype=np.float64)  # T[b, q] into tour a
    ra_p = np.empty(N, dtype=np.int64)
    rb_c = np.empty(N, dtype=np.float64)  # T[a, p] into tour b
    rb_p = np.empty(N, dtype=np.int64)
    moves = 0
    for a in range(M):
        sa = starts[a]
        ea = ends[a]
        for b in range(a + 1, M):
            if not (active[a] or active[b]):
                continue
            if cnt[a] == 0 or cnt[b] == 0:
                continue
            sb = starts[b]
            eb = ends[b]
            _cross_row(dist, sa, ea, T[a], cnt[a], T[b], cnt[b], ra_c, ra_p)
            _cross_row(dist, sb, eb, T[b], cnt[b], T[a], cnt[a], rb_c, rb_p)
            p = 0
            while p < cnt[a]:
                x = T[a, p]
                wo_a = _len_without(dist, sa, ea, T[a], cnt[a], p, lens[a])
                applied = False
                for q in range(cnt[b]):
                    y = T[b, q]
                    pa, ca = _skip_cost(dist, sa, ea, T[a], cnt[a], p, y, ra_c[q], ra_p[q])
                    new_a = wo_a + ca
                    if new_a > caps[a]:
                        continue
                    wo_b = _len_without(dist, sb, eb, T[b], cnt[b], q, lens[b])
                    pb, cb = _skip_cost(dist, sb, eb, T[b], cnt[b], q, x, rb_c[p], rb_p[p])
                    new_b = wo_b + cb
                    if new_b > caps[b]:
                        continue
                    if new_a + new_b < lens[a] + lens[b] - IMPROVE_EPS * (1.0 + lens[a] + lens[b]):
                        remove_at_nb(T, cnt, a, p)
                        insert_at_nb(T, cnt, a, pa, y)
                        remove_at_nb(T, cnt, b, q)
                        insert_at_nb(T, cnt, b, pb, x)
                        _pair_moved(dist, starts, ends, T, cnt, lens, changed, active, a, b)
                        moves += 1
                        applied = True
                        _cross_row(dist, sa, ea, T[a], cnt[a], T[b], cnt[b], ra_c, ra_p)
                        _cross_row(dist, sb, eb, T[b], cnt[b], T[a], cnt[a], rb_c, rb_p)
                        break
                if not applied:
                    p += 1
    return moves


@njit_cached
def _agent_row_nb(dist, s, e, tour, n, D, visited, rc, rp):
    """Best insertion (cost ``rc[u]``, position ``rp[u]``) of every unvisited node ``u`` into ``tour[:n]``."""
    for u in range(visited.shape[0]):
        if not visited[u]:
            q, c = best_insertion_nb(dist, s, e, tour, n, D + u)
            rp[u] = q
            rc[u] = c


@njit_cached
def _skip_cost(dist, s, e, tour, n, p, loc, rc_u, rp_u):
    """:func:`_best_insertion_skip` in O(1) from ``loc``'s best insertion ``(rc_u, rp_u)`` into the full tour.

    Removing ``tour[p]`` deletes the edges at positions ``p`` and ``p + 1`` and creates one at ``p``;
    positions after it shift down by one. Only when ``loc``'s best edge was a deleted one is the tour
    rescanned. The result is identical to the rescan (same formula, ties to the lowest position).
    """
    if n == 1:
        return 0, dist[s, loc] + dist[loc, e]
    if rp_u == p or rp_u == p + 1:
        return _best_insertion_skip(dist, s, e, tour, n, p, loc)
    prv = s if p == 0 else tour[p - 1]
    nxt = e if p == n - 1 else tour[p + 1]
    cn = dist[prv, loc] + dist[loc, nxt] - dist[prv, nxt]
    if rp_u < p:
        if rc_u <= cn:
            return rp_u, rc_u
        return p, cn
    if cn <= rc_u:
        return p, cn
    return rp_u - 1, rc_u


@njit_cached
def _row_after_insert(dist, s, e, tour, n, q, D, visited, skip, rc, rp):
    """Update best insertions ``rc``/``rp`` of the unvisited nodes (except location ``skip``) after
    ``tour[q]`` was inserted (the tour now has ``n`` nodes). Identical to recomputing them: only nodes whose
    best edge was the one replaced are rescanned; the others compare with the two new edges."""
    ins = tour[q]
    A = s if q == 0 else tour[q - 1]
    B = e if q == n - 1 else tour[q + 1]
    for u in range(visited.shape[0]):
        loc = D + u
        if visited[u] or loc == skip:
            continue
        if n == 1 or rp[u] == q:
            qq, cc = best_insertion_nb(dist, s, e, tour, n, loc)
            rp[u] = qq
            rc[u] = cc
            continue
        rp[u], rc[u] = insertion_after_insert_nb(dist, A, ins, B, q, loc, rp[u], rc[u], True)


@njit_cached
def _exchange_at(dist, s, e, cap, rewards, D, T, cnt, lens, visited, a, p, rc, rp):
    """The exchange of position ``p`` of agent ``a``'s tour (see :func:`exchange_nb`; ``rc``/``rp``: the
    agent's row); returns whether it was applied."""
    N = visited.shape[0]
    x = T[a, p]
    rx = rewards[x - D]
    wo = _len_without(dist, s, e, T[a], cnt[a], p, lens[a])
    best_gain = 0.0
    best_len = np.inf
    bu = -1
    bq = 0
    for u in range(N):
        if visited[u]:
            continue
        g = rewards[u] - rx
        if g <= 0.0 or g < best_gain:
            continue
        q, c = _skip_cost(dist, s, e, T[a], cnt[a], p, D + u, rc[u], rp[u])
        nl = wo + c
        if nl > cap:
            continue
        if g > best_gain or nl < best_len:
            best_gain = g
            best_len = nl
            bu = u
            bq = q
    if bu < 0:
        return False
    remove_at_nb(T, cnt, a, p)
    insert_at_nb(T, cnt, a, bq, D + bu)
    visited[x - D] = False
    visited[bu] = True
    lens[a] = tour_length_nb(dist, s, e, T[a, : cnt[a]])
    return True


@njit_cached
def _eject_refill_at(dist, s, e, cap, rewards, D, T, cnt, lens, visited, a, p, rc, rp, rc2, rp2, mode, saved, added):
    """The eject-and-refill of position ``p`` of agent ``a``'s tour (see :func:`eject_refill_nb`; ``rc``/``rp``:
    the agent's row, ``rc2``/``rp2``: scratch rows); returns whether it was kept (else the tour is restored)."""
    N = visited.shape[0]
    n0 = cnt[a]
    len0 = lens[a]
    for t in range(n0):
        saved[t] = T[a, t]
    x = T[a, p]
    for u in range(N):
        if not visited[u]:
            q, c = _skip_cost(dist, s, e, T[a], n0, p, D + u, rc[u], rp[u])
            rp2[u] = q
            rc2[u] = c
    remove_at_nb(T, cnt, a, p)
    lens[a] = tour_length_nb(dist, s, e, T[a, : cnt[a]])
    gained = -rewards[x - D]
    k = 0
    while True:
        bu = _best_fitting_nb(rewards, visited, rc2, lens[a], cap, mode)
        if bu < 0:
            break
        q = rp2[bu]
        insert_at_nb(T, cnt, a, q, D + bu)
        visited[bu] = True
        added[k] = bu
        k += 1
        lens[a] = tour_length_nb(dist, s, e, T[a, : cnt[a]])
        gained += rewards[bu]
        _row_after_insert(dist, s, e, T[a], cnt[a], q, D, visited, x, rc2, rp2)
    if gained > 1e-12:
        visited[x - D] = False
        return True
    for t in range(k):
        visited[added[t]] = False
    for t in range(n0):
        T[a, t] = saved[t]
    cnt[a] = n0
    lens[a] = len0
    return False


@njit_cached
def _single_tour_sweep(
    dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed, active, eject, mode, saved, added
):
    """Try every position of every ``active`` agent's tour in turn with :func:`_eject_refill_at` (``eject``) or
    :func:`_exchange_at`; a move applied marks its agent changed and every agent active (the unvisited set
    changed) and refreshes the agent's row of insertion costs. Returns the number of moves applied."""
    N = visited.shape[0]
    M = cnt.shape[0]
    rc = np.empty(N, dtype=np.float64)
    rp = np.empty(N, dtype=np.int64)
    rc2 = np.empty(N, dtype=np.float64)
    rp2 = np.empty(N, dtype=np.int64)
    moves = 0
    for a in range(M):
        if not active[a]:
            continue
        s = starts[a]
        e = ends[a]
        _agent_row_nb(dist, s, e, T[a], cnt[a], D, visited, rc, rp)
        p = 0
        while p < cnt[a]:
            if eject:
                moved = _eject_refill_at(
                    dist, s, e, caps[a], rewards, D, T, cnt, lens, visited, a, p, rc, rp, rc2, rp2, mode, saved, added
                )
            else:
                moved = _exchange_at(dist, s, e, caps[a], rewards, D, T, cnt, lens, visited, a, p, rc, rp)
            if moved:
                changed[a] = True
                active[:] = True
                moves += 1
                _agent_row_nb(dist, s, e, T[a], cnt[a], D, visited, rc, rp)
            p += 1
    return moves


@njit_cached
def exchange_nb(dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed, active):
    """Replace a visited node by an unvisited one of higher reward (at its best position) within the cap.

    For each visited node, the unvisited replacement of largest reward gain (ties: shorter tour, lower node)
    is applied. Returns the number of moves applied. Only ``active`` agents are tried (an unchanged tour has
    no new exchange unless a node became unvisited); a move makes every agent active. The insertion costs
    into the tour without the node come in O(1) from the agent's row (:func:`_skip_cost`).
    """
    none = np.empty(0, dtype=np.int64)
    return _single_tour_sweep(
        dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed, active, False, 0, none, none
    )


@njit_cached
def eject_refill_nb(dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed, active, mode, saved, added):
    """Remove one visited node and refill its agent's tour greedily (cost-benefit insertion) with unvisited
    nodes, never the one just removed; keep the change if the reward rises, else restore the tour.

    This reaches "one out, several in" trades that the single exchange cannot. ``saved`` and ``added`` are
    ``(N,)`` int64 scratch buffers. Only ``active`` agents are tried; a kept move makes every agent active.
    Insertion costs are kept per agent and updated incrementally (:func:`_skip_cost`,
    :func:`_row_after_insert`). Returns the number of moves kept.
    """
    return _single_tour_sweep(
        dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed, active, True, mode, saved, added
    )


@njit_cached
def total_length_nb(lens):
    s = 0.0
    for j in range(lens.shape[0]):
        s += lens[j]
    return s


__all__ = [
    "CAP_SHARE",
    "RATIO_REWARD",
    "RATIO_REWARD_PER_LENGTH",
    "caps_for",
    "eject_refill_nb",
    "empty_state",
    "exchange_nb",
    "greedy_insert_nb",
    "improve_agent_nb",
    "insert_at_nb",
    "recompute_row_nb",
    "relocate_nb",
    "remove_at_nb",
    "route_length_nb",
    "select_insertion_nb",
    "state_from_solution",
    "state_to_solution",
    "swap_nb",
    "total_length_nb",
]
