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
from numba import njit

from mssbcr import FEASIBILITY_TOL, Instance, Solution
from solvers.routing.kernel import (
    IMPROVE_EPS,
    best_insertion_nb,
    improve_route_nb,
    route_length_nb,
    tour_length_nb,
)

RATIO_REWARD_PER_LENGTH = 0
RATIO_REWARD = 1

#: Share of the checker's relative tolerance (:data:`mssbcr.FEASIBILITY_TOL`) the searches may use: tours are
#: kept within ``budget + CAP_SHARE * FEASIBILITY_TOL * max(1, budget)``, far inside what the checker accepts
#: even after its own (differently ordered) floating-point sum.
CAP_SHARE = 0.1


def caps_for(instance: Instance) -> np.ndarray:
    """``(M,)`` length caps: each budget plus ``CAP_SHARE`` of the checker's tolerance."""
    b = np.asarray(instance.budgets, dtype=np.float64)
    return b + CAP_SHARE * FEASIBILITY_TOL * np.maximum(1.0, b)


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
@njit(cache=True)
def insert_at_nb(T, cnt, j, p, loc):
    """Insert location ``loc`` before position ``p`` of agent ``j``'s tour."""
    n = cnt[j]
    for t in range(n, p, -1):
        T[j, t] = T[j, t - 1]
    T[j, p] = loc
    cnt[j] = n + 1


@njit(cache=True)
def remove_at_nb(T, cnt, j, p):
    """Remove position ``p`` of agent ``j``'s tour; returns the location removed."""
    n = cnt[j]
    loc = T[j, p]
    for t in range(p, n - 1):
        T[j, t] = T[j, t + 1]
    cnt[j] = n - 1
    return loc


@njit(cache=True)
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


@njit(cache=True)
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


@njit(cache=True)
def _better(key, r, c, bkey, br, bc):
    if key != bkey:
        return key > bkey
    if r != br:
        return r > br
    return c < bc


@njit(cache=True)
def select_insertion_nb(cost, lens, caps, rewards, visited, mode):
    """The (agent, node) insertion that fits its agent's cap with the best key, or (-1, -1).

    Key: ``reward / delta`` (``mode`` 0; a delta <= 0 counts as an infinite ratio) or ``reward`` (``mode`` 1);
    ties go to the higher reward, then the smaller delta, then the lower node, then the lower agent. Nodes of
    reward 0 are never inserted (they add length and no reward).
    """
    M = cost.shape[0]
    N = visited.shape[0]
    bj = -1
    bi = -1
    bkey = -np.inf
    br = -np.inf
    bc = np.inf
    for i in range(N):
        r = rewards[i]
        if visited[i] or r <= 0.0:
            continue
        for j in range(M):
            c = cost[j, i]
            if lens[j] + c > caps[j]:
                continue
            if mode == RATIO_REWARD_PER_LENGTH:
                key = np.inf if c <= 0.0 else r / c
            else:
                key = r
            if bj < 0 or _better(key, r, c, bkey, br, bc):
                bj = j
                bi = i
                bkey = key
                br = r
                bc = c
    return bj, bi


@njit(cache=True)
def greedy_insert_nb(dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, pos, cost, mode, improve,
                     max_steps, rbuf):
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
@njit(cache=True)
def _len_without(dist, s, e, tour, n, p, full):
    """Length of ``tour[:n]`` (of length ``full``) without position ``p`` (0 when it was the only node)."""
    if n == 1:
        return 0.0
    u = s if p == 0 else tour[p - 1]
    w = e if p == n - 1 else tour[p + 1]
    x = tour[p]
    return full - (dist[u, x] + dist[x, w] - dist[u, w])


@njit(cache=True)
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


@njit(cache=True)
def relocate_nb(dist, starts, ends, caps, T, cnt, lens, changed):
    """Move one visited node to another agent where that shortens the total length and fits the cap.

    First improvement over (agent a, position p, agent b); returns the number of moves applied and marks the
    agents touched in ``changed``.
    """
    M = cnt.shape[0]
    moves = 0
    for a in range(M):
        p = 0
        while p < cnt[a]:
            x = T[a, p]
            new_a = _len_without(dist, starts[a], ends[a], T[a], cnt[a], p, lens[a])
            gain = lens[a] - new_a
            done = False
            for b in range(M):
                if b == a:
                    continue
                q, c = best_insertion_nb(dist, starts[b], ends[b], T[b], cnt[b], x)
                if lens[b] + c > caps[b]:
                    continue
                if c < gain - IMPROVE_EPS * (1.0 + lens[a] + lens[b]):
                    remove_at_nb(T, cnt, a, p)
                    insert_at_nb(T, cnt, b, q, x)
                    lens[a] = tour_length_nb(dist, starts[a], ends[a], T[a, : cnt[a]])
                    lens[b] = tour_length_nb(dist, starts[b], ends[b], T[b, : cnt[b]])
                    changed[a] = True
                    changed[b] = True
                    moves += 1
                    done = True
                    break
            if not done:
                p += 1
    return moves


@njit(cache=True)
def swap_nb(dist, starts, ends, caps, T, cnt, lens, changed):
    """Exchange two nodes of different agents (each re-inserted at its best position) where that shortens the
    total length and both tours fit their caps. First improvement; returns the number of moves applied."""
    M = cnt.shape[0]
    moves = 0
    for a in range(M):
        for b in range(a + 1, M):
            p = 0
            while p < cnt[a]:
                x = T[a, p]
                wo_a = _len_without(dist, starts[a], ends[a], T[a], cnt[a], p, lens[a])
                applied = False
                for q in range(cnt[b]):
                    y = T[b, q]
                    pa, ca = _best_insertion_skip(dist, starts[a], ends[a], T[a], cnt[a], p, y)
                    new_a = wo_a + ca
                    if new_a > caps[a]:
                        continue
                    wo_b = _len_without(dist, starts[b], ends[b], T[b], cnt[b], q, lens[b])
                    pb, cb = _best_insertion_skip(dist, starts[b], ends[b], T[b], cnt[b], q, x)
                    new_b = wo_b + cb
                    if new_b > caps[b]:
                        continue
                    if new_a + new_b < lens[a] + lens[b] - IMPROVE_EPS * (1.0 + lens[a] + lens[b]):
                        remove_at_nb(T, cnt, a, p)
                        insert_at_nb(T, cnt, a, pa, y)
                        remove_at_nb(T, cnt, b, q)
                        insert_at_nb(T, cnt, b, pb, x)
                        lens[a] = tour_length_nb(dist, starts[a], ends[a], T[a, : cnt[a]])
                        lens[b] = tour_length_nb(dist, starts[b], ends[b], T[b, : cnt[b]])
                        changed[a] = True
                        changed[b] = True
                        moves += 1
                        applied = True
                        break
                if not applied:
                    p += 1
    return moves


@njit(cache=True)
def exchange_nb(dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed):
    """Replace a visited node by an unvisited one of higher reward (at its best position) within the cap.

    For each visited node, the unvisited replacement of largest reward gain (ties: shorter tour, lower node)
    is applied. Returns the number of moves applied.
    """
    M = cnt.shape[0]
    N = visited.shape[0]
    moves = 0
    for a in range(M):
        p = 0
        while p < cnt[a]:
            x = T[a, p]
            rx = rewards[x - D]
            wo = _len_without(dist, starts[a], ends[a], T[a], cnt[a], p, lens[a])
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
                q, c = _best_insertion_skip(dist, starts[a], ends[a], T[a], cnt[a], p, D + u)
                nl = wo + c
                if nl > caps[a]:
                    continue
                if g > best_gain or nl < best_len:
                    best_gain = g
                    best_len = nl
                    bu = u
                    bq = q
            if bu >= 0:
                remove_at_nb(T, cnt, a, p)
                insert_at_nb(T, cnt, a, bq, D + bu)
                visited[x - D] = False
                visited[bu] = True
                lens[a] = tour_length_nb(dist, starts[a], ends[a], T[a, : cnt[a]])
                changed[a] = True
                moves += 1
            p += 1
    return moves


@njit(cache=True)
def eject_refill_nb(dist, starts, ends, caps, rewards, D, T, cnt, lens, visited, changed, mode, saved, added):
    """Remove one visited node and refill its agent's tour greedily (cost-benefit insertion) with unvisited
    nodes, never the one just removed; keep the change if the reward rises, else restore the tour.

    This reaches "one out, several in" trades that the single exchange cannot. ``saved`` and ``added`` are
    ``(N,)`` int64 scratch buffers. Returns the number of moves kept.
    """
    N = visited.shape[0]
    M = cnt.shape[0]
    moves = 0
    for a in range(M):
        p = 0
        while p < cnt[a]:
            n0 = cnt[a]
            len0 = lens[a]
            for t in range(n0):
                saved[t] = T[a, t]
            x = remove_at_nb(T, cnt, a, p)
            lens[a] = tour_length_nb(dist, starts[a], ends[a], T[a, : cnt[a]])
            gained = -rewards[x - D]
            k = 0
            while True:
                bu = -1
                bq = 0
                bkey = -np.inf
                br = -np.inf
                bc = np.inf
                for u in range(N):
                    r = rewards[u]
                    if visited[u] or r <= 0.0 or D + u == x:
                        continue
                    q, c = best_insertion_nb(dist, starts[a], ends[a], T[a], cnt[a], D + u)
                    if lens[a] + c > caps[a]:
                        continue
                    if mode == RATIO_REWARD_PER_LENGTH:
                        key = np.inf if c <= 0.0 else r / c
                    else:
                        key = r
                    if bu < 0 or _better(key, r, c, bkey, br, bc):
                        bu = u
                        bq = q
                        bkey = key
                        br = r
                        bc = c
                if bu < 0:
                    break
                insert_at_nb(T, cnt, a, bq, D + bu)
                visited[bu] = True
                added[k] = bu
                k += 1
                lens[a] = tour_length_nb(dist, starts[a], ends[a], T[a, : cnt[a]])
                gained += rewards[bu]
            if gained > 1e-12:
                visited[x - D] = False
                changed[a] = True
                moves += 1
            else:
                for t in range(k):
                    visited[added[t]] = False
                for t in range(n0):
                    T[a, t] = saved[t]
                cnt[a] = n0
                lens[a] = len0
            p += 1
    return moves


@njit(cache=True)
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
