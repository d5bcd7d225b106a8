"""The paper's ``Greedy`` baseline: generalized cost-benefit greedy (GCB) of Zhang & Vorobeychik (AAAI 2016,
"Submodular optimization with routing constraints"), extended to M agents as the GRIP paper describes
("iteratively assigns nodes to agents based on marginal reward, stopping when all nodes are selected or
budgets are exceeded").

GCB for one agent keeps a candidate set ``V'`` (initially all nodes) and repeats: pick
``v* = argmax_{v in V'} (f(S + v) - f(S)) / (c(S + v) - c(S))``; if ``c(S + v*) <= B`` add it to ``S``;
in either case remove ``v*`` from ``V'``. It finally returns the better of ``S`` and the best feasible
single element. Here ``f`` is the (modular) reward, so the marginal reward of ``v`` is ``r_v``, and ``c``
is the length of the agent's tour from the routing kernel.

Multi-agent extension: one candidate set per agent; each step takes the best ratio over all
``(agent, node)`` pairs. An accepted node joins that agent's tour and leaves every agent's candidate set
(subsets are disjoint); a node whose addition breaks the agent's budget leaves only that agent's set. The
loop ends when every candidate set is empty, i.e. every node is selected or fits no agent's remaining
budget. The final GCB comparison is with the best single feasible ``(agent, node)`` pair.

Marginal route cost (``marginal_cost``):

- ``"insertion"`` (default): ``c(S + v) - c(S)`` is the cheapest-insertion delta of ``v`` into the agent's
  current tour, and after each accepted node the tour is improved with 2-opt + or-opt
  (:func:`solvers.routing.improve_tour`). The budget test uses the tour the agent would actually drive: the
  inserted tour, and if that is over budget, its 2-opt/or-opt improvement. Why this is the default: (1) the
  delta is exactly the added length of the tour that is kept, so the ratio is the true marginal
  reward-per-length of the decision; (2) the difference of two independently re-built heuristic tours is
  noisy - a heuristic TSP length is not monotone in the set, so ``c(S + v) - c(S)`` can be negative or
  overstate the cost by the heuristic's own variance, which randomises the ratio; (3) it costs ``O(|S|)`` per
  candidate instead of a full TSP heuristic, so one row of ``N`` deltas is recomputed per accepted node and
  ⟨20, 1000⟩ runs in about a second.
- ``"rebuild"``: the literal GCB cost, ``c(S) = `` length of :func:`solvers.routing.build_tour` (cheapest
  insertion + 2-opt/or-opt) over the set, and the marginal cost ``c(S + v) - c(S)`` with both tours
  re-built. Only the accepting agent's row is recomputed (other agents' sets are unchanged), but each entry
  is a full tour construction: fine up to a few hundred nodes, slow at ⟨20, 1000⟩.

A zero or negative marginal cost (possible on non-metric explicit matrices) counts as an infinite ratio
(among those, the higher reward first); equal ratios go to the lowest agent, then the lowest node index.
Greedy is deterministic (``seed`` is accepted for the common interface). ``time_limit`` stops the loop
early with the (feasible) assignment built so far.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Solution, Status, evaluate
from mssbcr.params import check_bool, check_choice, make_params
from mssbcr.solution import budget_limit
from solvers.routing import build_tour, improve_tour, insertion_costs

_COSTS = ("insertion", "rebuild")


@dataclass(frozen=True)
class GreedyParams:
    """Parameters of ``greedy``.

    - ``marginal_cost``: ``"insertion"`` (insertion delta, tour improved after each addition) or
      ``"rebuild"`` (difference of re-built tour lengths); see the module docstring.
    - ``improve``: with ``"insertion"``, run 2-opt + or-opt on the changed tour after each addition and when
      a candidate's inserted tour is over budget (the GCB cost is a TSP heuristic's length, so this is on by
      default; off gives plain cheapest insertion).
    - ``singleton``: do GCB's final comparison with the best feasible single element.
    """

    marginal_cost: str = "insertion"
    improve: bool = True
    singleton: bool = True

    def __post_init__(self) -> None:
        check_choice("marginal_cost", self.marginal_cost, _COSTS)
        for name in ("improve", "singleton"):
            check_bool(name, getattr(self, name))


def _params(params: dict[str, Any]) -> GreedyParams:
    return make_params(GreedyParams, "greedy", params)


def _fits(length: float, budget: float) -> bool:
    """Inside the checker's budget test, with half of its tolerance to spare for summation order."""
    return length <= budget_limit(budget, share=0.5)


#: key for a zero/negative marginal cost: above every finite ratio, ordered by reward.
_INF_RATIO = 1e300


def _keys(rewards: np.ndarray, cost: np.ndarray) -> np.ndarray:
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = rewards / cost
    return np.where(cost > 1e-12, ratio, _INF_RATIO * (1.0 + rewards * 1e-3))


def _best_singleton(instance: Instance, result: list[list[int]]) -> list[list[int]] | None:
    """The single-node solution worth more than ``result``: the best reward some agent reaches out and back
    within half its budget (the paper's singleton check), or None."""
    M, N, D = instance.num_agents, instance.num_nodes, instance.num_depots
    dist = np.ascontiguousarray(instance.dist)
    rewards = np.asarray(instance.rewards, dtype=np.float64)
    locs = D + np.arange(N, dtype=np.int64)
    total = float(sum(rewards[t].sum() for t in result if t))
    starts = [int(s) for s in instance.starts]
    ends = [int(e) for e in instance.ends]
    trip = dist[np.asarray(starts)][:, locs] + dist[locs][:, np.asarray(ends)].T  # (M, N)
    b = np.asarray([float(b) for b in instance.budgets])
    ok = trip <= budget_limit(b.astype(np.float64), share=0.5)[:, None]
    if ok.any():
        masked = np.where(ok, rewards[None, :], -np.inf)
        j, i = divmod(int(np.argmax(masked)), N)
        if rewards[i] > total:
            out: list[list[int]] = [[] for _ in range(M)]
            out[j] = [int(i)]
            return out
    return None


def _inserted(
    p: Any, dist: np.ndarray, start: int, end: int, t: np.ndarray, length: float, budget: float
) -> tuple[np.ndarray | None, float]:
    """The tour ``t`` (a node inserted at its cheapest position, ``length`` long), improved by the intra-tour
    search when ``p.improve``, if it fits ``budget``; ``(None, length)`` if it does not."""
    if _fits(length, budget):
        return improve_tour(dist, start, end, t) if p.improve else (t, length)
    if p.improve:
        t2, l2 = improve_tour(dist, start, end, t)
        if _fits(l2, budget):
            return t2, l2
    return None, length


def run(instance: Instance, *, time_limit: float | None, seed: int, **params: Any) -> Outcome:
    """Multi-agent GCB greedy (see the module docstring)."""
    clock = Deadline.after(time_limit)
    p = _params(params)
    M, N, D = instance.num_agents, instance.num_nodes, instance.num_depots
    dist = np.ascontiguousarray(instance.dist)
    rewards = np.asarray(instance.rewards, dtype=np.float64)
    starts = [int(s) for s in instance.starts]
    ends = [int(e) for e in instance.ends]
    budgets = [float(b) for b in instance.budgets]
    locs = D + np.arange(N, dtype=np.int64)
    deadline = clock.working().end if clock.limited else None

    tours = [np.empty(0, dtype=np.int64) for _ in range(M)]
    lengths = np.zeros(M)
    active = np.ones((M, N), dtype=bool)  # the candidate sets V'_j
    cost = np.empty((M, N))
    pos = np.zeros((M, N), dtype=np.int64)
    key = np.empty((M, N))

    def refresh(j: int) -> None:
        """Recompute agent j's row of marginal costs (its tour changed)."""
        if p.marginal_cost == "insertion":
            pos[j], cost[j] = insertion_costs(dist, starts[j], ends[j], tours[j], locs)
        else:
            cand = np.flatnonzero(active[j])
            row = np.full(N, np.inf)
            for i in cand:
                _, row[i] = build_tour(dist, starts[j], ends[j], np.append(tours[j], locs[i]))
            cost[j] = row - lengths[j]
        key[j] = np.where(active[j], _keys(rewards, cost[j]), -np.inf)

    for j in range(M):
        refresh(j)

    steps = accepted = discarded = 0
    stopped = "exhausted"
    while True:
        if deadline is not None and time.perf_counter() > deadline:
            stopped = "time_limit"
            break
        if key.size == 0:  # no nodes at all
            break
        flat = int(np.argmax(key))
        if key.flat[flat] == -np.inf:
            break
        j, i = divmod(flat, N)
        steps += 1
        if p.marginal_cost == "insertion":
            cand, length = np.insert(tours[j], pos[j, i], locs[i]), lengths[j] + cost[j, i]
            new_tour, length = _inserted(p, dist, starts[j], ends[j], cand, length, budgets[j])
        else:
            t, length = build_tour(dist, starts[j], ends[j], np.append(tours[j], locs[i]))
            new_tour = t if _fits(length, budgets[j]) else None
        if new_tour is None:
            active[j, i] = False
            key[j, i] = -np.inf
            discarded += 1
            continue
        accepted += 1
        tours[j] = new_tour
        lengths[j] = length
        active[:, i] = False
        key[:, i] = -np.inf
        refresh(j)

    result = [[int(x) - D for x in t] for t in tours]
    singleton = _best_singleton(instance, result) if p.singleton and N else None
    solution = Solution(result if singleton is None else singleton)
    stats = dict(
        iterations=steps,
        accepted=accepted,
        discarded=discarded,
        stopped=stopped,
        singleton_won=singleton is not None,
        marginal_cost=p.marginal_cost,
    )
    return Outcome(
        solution=solution, status=Status.FEASIBLE, objective=evaluate(instance, solution).reward, stats=stats
    )
