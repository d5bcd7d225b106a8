"""Exact enumeration for tiny instances (N <= 9): the test oracle of every other backend.

Two dynamic programmes, both exhaustive:

1. **Tours** (Held–Karp): for every start depot ``s``, ``f[S][i]`` is the shortest path that leaves
   ``s``, visits exactly the node set ``S`` and stops at node ``i in S``. For agent ``j`` the shortest tour
   through ``S`` is ``min_i f[S][i] + d(i, e_j)`` (0 for ``S = {}``: an idle agent travels 0 even when
   ``s_j != e_j``). Agents that share a start depot share ``f`` (memoised per start).
2. **Assignment** (subset partition): ``best_j[U]`` is the largest reward agents ``0..j`` can collect with
   disjoint feasible subsets of ``U``; ``best_j[U] = max over S subset of U, S feasible for j, of
   reward(S) + best_{j-1}[U \\ S]``, enumerating every submask (``3^N`` per agent).

Feasibility is judged exactly as :func:`mssbcr.evaluate` does (``length <= budget + FEASIBILITY_TOL *
max(1, budget)``), and the returned solution is re-measured by the checker. No assumption such as the
triangle inequality is made, so explicit non-metric distance matrices are handled exactly.

The result is OPTIMAL with ``bound == value``. Cost: ``O(2^N N^2)`` per distinct start depot plus
``O(M 3^N)``; under a second for N = 9. Larger N raises :class:`mssbcr.InvalidParameterError`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from mssbcr import Deadline, Instance, InvalidParameterError, Outcome, Solution, SolverError, Status, evaluate
from mssbcr.params import make_params
from mssbcr.solution import budget_limit

#: Largest N the enumeration accepts.
MAX_NODES = 9


@dataclass(frozen=True)
class BruteforceParams:
    """Bruteforce takes no options; the class exists so unknown keywords are refused uniformly."""


def _params(params: dict) -> BruteforceParams:
    return make_params(BruteforceParams, "bruteforce", params)


def _held_karp(dist: np.ndarray, start: int, D: int, N: int) -> tuple[list[list[float]], list[list[int]]]:
    """``f[S][i]`` and predecessors for paths ``start -> (all of S) -> node i``; inf if ``i not in S``."""
    inf = math.inf
    full = 1 << N
    f = [[inf] * N for _ in range(full)]
    pred = [[-1] * N for _ in range(full)]
    d = dist.tolist()
    for i in range(N):
        f[1 << i][i] = d[start][D + i]
    for S in range(1, full):
        row = f[S]
        for i in range(N):
            fi = row[i]
            if fi == inf:
                continue
            di = d[D + i]
            for k in range(N):
                if S & (1 << k):
                    continue
                T = S | (1 << k)
                v = fi + di[D + k]
                if v < f[T][k]:
                    f[T][k] = v
                    pred[T][k] = i
    return f, pred


def _order(pred: list[list[int]], S: int, last: int) -> list[int]:
    out = []
    while last >= 0:
        out.append(last)
        S, last = S & ~(1 << last), pred[S][last]
    return out[::-1]


def run(instance: Instance, *, time_limit: float | Deadline | None = None, seed: int = 0, **params) -> Outcome:
    """Enumerate every partition of the nodes into agent subsets with each subset's shortest tour.

    ``time_limit`` is checked between stages: if it passes first, the all-idle solution is returned as
    FEASIBLE with the bound "sum of all rewards" (never happens for N <= 9 in
    practice). ``seed`` is unused (the method is deterministic).
    """
    _params(params)
    deadline = Deadline.after(time_limit)
    N, M = instance.num_nodes, instance.num_agents
    if N > MAX_NODES:
        raise InvalidParameterError(
            f"bruteforce enumerates subsets and accepts at most {MAX_NODES} nodes, got num_nodes={N}"
        )
    full = 1 << N
    subset_reward = [0.0] * full
    rewards = instance.rewards.tolist()
    for S in range(1, full):
        low = (S & -S).bit_length() - 1
        subset_reward[S] = subset_reward[S & (S - 1)] + rewards[low]
    stage1 = _shortest_tours(instance, deadline)
    if stage1 is None:
        return _timed_out(instance, deadline)
    hk, feasible, tour_last = stage1
    assigned = _assign(feasible, subset_reward, M, deadline)
    if assigned is None:
        return _timed_out(instance, deadline)
    choice, value = assigned
    # Reconstruct: the last agent's choice on the full set, then backwards.
    tours: list[list[int]] = [[] for _ in range(M)]
    U = full - 1
    for j in range(M - 1, -1, -1):
        S = choice[j][U]
        if S:
            _, pred = hk[instance.agents[j].start]
            tours[j] = _order(pred, S, tour_last[j][S])
        U ^= S
    solution = Solution(tours)
    ev = evaluate(instance, solution)
    if not ev.feasible or abs(ev.reward - value) > 1e-9 * max(1.0, ev.reward):
        raise SolverError(
            f"bruteforce reconstructed a tour the checker measures differently (reward {ev.reward} vs "
            f"{value}, feasible={ev.feasible}); the distances may be too close to a budget"
        )
    return Outcome(
        solution=solution,
        status=Status.OPTIMAL,
        objective=ev.reward,
        bound=ev.reward,
        incumbents=[(deadline.elapsed(), ev.reward)],
        stats={"num_start_depots": len(hk), "subsets": full},
    )


def _shortest_tours(instance: Instance, deadline: Deadline) -> tuple[dict, list[list[bool]], list[list[int]]] | None:
    """Stage 1: the shortest tour per (agent, subset), memoised per start depot: ``(Held-Karp tables per start,
    per agent whether each subset fits its budget, per agent each subset's last node)``; None at the deadline."""
    N, D = instance.num_nodes, instance.num_depots
    dist = instance.dist
    full = 1 << N
    hk: dict[int, tuple[list[list[float]], list[list[int]]]] = {}
    feasible: list[list[bool]] = []
    tour_last: list[list[int]] = []
    for agent in instance.agents:
        if agent.start not in hk:
            hk[agent.start] = _held_karp(dist, agent.start, D, N)
        f, _ = hk[agent.start]
        back = [float(dist[D + i, agent.end]) for i in range(N)]
        limit = budget_limit(agent.budget)
        feas = [True] + [False] * (full - 1)
        last = [-1] * full
        for S in range(1, full):
            row = f[S]
            best, arg = math.inf, -1
            for i in range(N):
                v = row[i] + back[i]
                if v < best:
                    best, arg = v, i
            if best <= limit:
                feas[S] = True
                last[S] = arg
        feasible.append(feas)
        tour_last.append(last)
        if deadline.expired():
            return None
    return hk, feasible, tour_last


def _assign(
    feasible: list[list[bool]], subset_reward: list[float], M: int, deadline: Deadline
) -> tuple[list[list[int]], float] | None:
    """Stage 2: the best disjoint assignment, agent by agent, over every submask: ``(each agent's pick per set
    of nodes still free, the best value)``; None at the deadline."""
    full = len(subset_reward)
    best_prev = [0.0] * full
    choice: list[list[int]] = []
    for j in range(M):
        feas = feasible[j]
        best_cur = [0.0] * full
        pick = [0] * full
        for U in range(full):
            b, arg = best_prev[U], 0
            S = U
            while S:
                if feas[S]:
                    v = subset_reward[S] + best_prev[U ^ S]
                    if v > b:
                        b, arg = v, S
                S = (S - 1) & U
            best_cur[U], pick[U] = b, arg
        choice.append(pick)
        best_prev = best_cur
        if deadline.expired() and j < M - 1:
            return None
    return choice, best_prev[full - 1]


def _timed_out(instance: Instance, deadline: Deadline) -> Outcome:
    # The sum of all rewards is a valid bound whatever the distances (no triangle inequality needed).
    return Outcome(
        solution=Solution.empty(instance.num_agents),
        status=Status.FEASIBLE,
        objective=0.0,
        bound=float(instance.rewards.sum()),
        incumbents=[(deadline.elapsed(), 0.0)],
        stats={"timed_out": True},
    )
