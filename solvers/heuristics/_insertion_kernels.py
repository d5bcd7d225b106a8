"""The cost-benefit choice of the next insertion, shared by the ``insertion`` greedy and ``refine``'s
eject-and-refill (:mod:`solvers.heuristics._local_search`, whose state these kernels read: ``cost`` the best
insertion deltas, ``lens``/``caps`` the tour lengths and caps, ``visited`` the served nodes)."""

from __future__ import annotations

import numpy as np

from solvers.routing.kernel import njit_cached

RATIO_REWARD_PER_LENGTH = 0
RATIO_REWARD = 1


@njit_cached
def _key(mode, r, c):
    """The insertion key of a node of reward ``r`` at added length ``c``: ``r / c`` (infinite for a free
    insertion) under RATIO_REWARD_PER_LENGTH, else ``r``."""
    if mode == RATIO_REWARD_PER_LENGTH:
        return np.inf if c <= 0.0 else r / c
    return r


@njit_cached
def _offer(best, mode, r, c, first):
    """Offer the insertion of a node of reward ``r`` at added length ``c`` to the best one so far, ``best`` =
    ``[key, reward, delta]``: it wins when it is the ``first`` or has the higher key (:func:`_key`), ties to
    the higher reward, then the smaller delta. A winner is written to ``best``; returns whether it won."""
    key = _key(mode, r, c)
    if not first:
        if key != best[0]:
            wins = key > best[0]
        elif r != best[1]:
            wins = r > best[1]
        else:
            wins = c < best[2]
        if not wins:
            return False
    best[0] = key
    best[1] = r
    best[2] = c
    return True


@njit_cached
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
    best = np.empty(3, dtype=np.float64)
    for i in range(N):
        r = rewards[i]
        if visited[i] or r <= 0.0:
            continue
        for j in range(M):
            c = cost[j, i]
            if lens[j] + c > caps[j]:
                continue
            if _offer(best, mode, r, c, bj < 0):
                bj = j
                bi = i
    return bj, bi


@njit_cached
def _best_fitting_nb(rewards, visited, cost, length, cap, mode):
    """The unvisited node of positive reward whose insertion ``cost`` keeps a tour of ``length`` within
    ``cap`` and has the best cost-benefit key (:func:`_offer`; a tie to the lower node); -1 if none fits."""
    bu = -1
    best = np.empty(3, dtype=np.float64)
    for u in range(visited.shape[0]):
        r = rewards[u]
        if visited[u] or r <= 0.0:
            continue
        c = cost[u]
        if length + c > cap:
            continue
        if _offer(best, mode, r, c, bu < 0):
            bu = u
    return bu


__all__ = ["RATIO_REWARD", "RATIO_REWARD_PER_LENGTH", "select_insertion_nb"]
