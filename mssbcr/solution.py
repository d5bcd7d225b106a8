"""Solutions and the checker: the single source of truth for every number the toolkit reports."""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import overload

import numpy as np

from .exceptions import InvalidInstanceError, InvalidSolutionError, shown
from .instance import Instance
from .metrics import rpcb as _rpcb

#: Relative feasibility tolerance: agent ``j`` is within budget iff
#: ``length_j <= budget_j + FEASIBILITY_TOL * max(1, budget_j)``.
FEASIBILITY_TOL = 1e-9


@overload
def budget_limit(budget: np.ndarray, share: float = 1.0) -> np.ndarray: ...
@overload
def budget_limit(budget: float, share: float = 1.0) -> float: ...
def budget_limit(budget: float | np.ndarray, share: float = 1.0) -> float | np.ndarray:
    """The longest length the checker accepts for ``budget``: ``budget + share * FEASIBILITY_TOL *
    max(1, budget)`` (elementwise for arrays). ``share < 1`` keeps a margin inside the checker's tolerance
    (for heuristics whose sums may be taken in another order than the checker's)."""
    if isinstance(budget, np.ndarray):
        return budget + share * FEASIBILITY_TOL * np.maximum(1.0, budget)
    budget = float(budget)
    return budget + share * FEASIBILITY_TOL * max(1.0, budget)


def within_budget(length: float, budget: float) -> bool:
    """The checker's budget rule (:func:`evaluate`): ``length <= budget_limit(budget)``."""
    return bool(float(length) <= budget_limit(float(budget)))


@dataclass(frozen=True, eq=True)
class Solution:
    """One ordered tour of node indices (``0..N-1``) per agent, depots implied.

    Agent ``j`` travels ``starts[j] -> tours[j][0] -> ... -> tours[j][-1] -> ends[j]``; an empty tour means the
    agent stays idle (length 0). Only the entries' type is checked here: structural checks against an
    instance (count of tours, ranges, duplicates) happen in :func:`evaluate`.
    """

    tours: tuple[tuple[int, ...], ...]

    def __init__(self, tours: Iterable[Iterable[int]]) -> None:
        out = []
        if isinstance(tours, str | bytes) or not hasattr(tours, "__iter__"):  # a string would iterate
            raise InvalidSolutionError(f"tours must be a list of tours (lists of node indices), got {shown(tours)}")
        for j, tour in enumerate(tours):
            if isinstance(tour, str | bytes) or not hasattr(tour, "__iter__"):
                raise InvalidSolutionError(f"tours[{j}] must be a list of node indices, got {shown(tour)}")
            t = []
            for k, v in enumerate(tour):
                if isinstance(v, bool | np.bool_) or not isinstance(v, int | np.integer):
                    if isinstance(v, float | np.floating) and float(v).is_integer():
                        v = int(v)
                    else:
                        raise InvalidSolutionError(f"tours[{j}][{k}] must be an integer node index, got {shown(v)}")
                t.append(int(v))
            out.append(tuple(t))
        object.__setattr__(self, "tours", tuple(out))

    @property
    def num_agents(self) -> int:
        return len(self.tours)

    @property
    def visited(self) -> list[int]:
        """All visited node indices, agent by agent."""
        return [i for t in self.tours for i in t]

    @classmethod
    def empty(cls, num_agents: int) -> Solution:
        """The all-idle solution (always feasible)."""
        return cls([[] for _ in range(num_agents)])


@dataclass(frozen=True)
class Evaluation:
    """What :func:`evaluate` measures. Per-agent tuples are in agent order.

    - ``reward``: R, the total reward of the visited nodes.
    - ``length``: total length of all tours; ``lengths`` per agent.
    - ``excess``: per agent, ``length - budget`` when that exceeds the tolerance, else exactly 0.
    - ``feasible``: every excess is 0.
    - ``rpcb``: R / total length (0 when nothing is travelled).
    - ``vlp``: visited nodes / N (0 when N = 0).
    """

    reward: float
    length: float
    lengths: tuple[float, ...]
    rewards: tuple[float, ...]
    excess: tuple[float, ...]
    feasible: bool
    num_visited: int
    rpcb: float
    vlp: float

    def summary(self) -> str:
        status = "feasible" if self.feasible else "INFEASIBLE"
        lines = [
            f"reward {self.reward:.6g}  length {self.length:.6g}  rpcb {self.rpcb:.6g}  "
            f"vlp {self.vlp:.4f}  ({status}, {self.num_visited} nodes visited)"
        ]
        for j, (L, r, e) in enumerate(zip(self.lengths, self.rewards, self.excess, strict=True)):
            extra = f"  OVER BUDGET by {e:.6g}" if e > 0 else ""
            lines.append(f"  agent {j}: length {L:.6g}  reward {r:.6g}{extra}")
        return "\n".join(lines)


def tour_length(dist: np.ndarray, start: int, end: int, locs: Sequence[int] | np.ndarray) -> float:
    """The length of the tour ``start -> locs... -> end`` (location indices: depots first, node ``i`` is
    ``D + i``) summed as the checker sums it (:func:`evaluate`); 0 for no locations. Backends that must agree
    with the checker to the last bit (a float-feasibility repair) measure with this."""
    locs = np.asarray(locs, dtype=np.int64)
    if locs.size == 0:
        return 0.0
    return float(dist[start, locs[0]] + dist[locs[:-1], locs[1:]].sum() + dist[locs[-1], end])


def instance_tour_length(instance: Instance, agent: int, locs: Sequence[int] | np.ndarray) -> float:
    """Agent ``agent``'s tour through ``locs`` (location indices) measured from :meth:`Instance.legs`, summed
    in the order of :func:`tour_length` (first leg, the inner legs, the last leg); 0 for no locations. The
    checker's sum for instances without a dense matrix."""
    locs = np.asarray(locs, dtype=np.int64)
    if locs.size == 0:
        return 0.0
    a = np.concatenate([[int(instance.starts[agent])], locs])
    b = np.concatenate([locs, [int(instance.ends[agent])]])
    legs = instance.legs(a, b)
    return float(legs[0] + legs[1:-1].sum() + legs[-1])


def evaluate(instance: Instance, solution: Solution | Sequence[Sequence[int]]) -> Evaluation:
    """Check ``solution`` against ``instance`` and measure it.

    Raises :class:`~mssbcr.exceptions.InvalidSolutionError` for structural errors: a number of tours other
    than M, a node index out of range, a node visited twice (within or across tours). Budget violations are
    measured, not raised: see :class:`Evaluation`.
    """
    if not isinstance(instance, Instance):
        raise InvalidInstanceError(f"instance must be an Instance, got {shown(instance)}")
    if not isinstance(solution, Solution):
        solution = Solution(solution)
    M, N = instance.num_agents, instance.num_nodes
    if solution.num_agents != M:
        raise InvalidSolutionError(f"solution must have one tour per agent ({M}), got {solution.num_agents}")
    seen: dict[int, tuple[int, int]] = {}
    for j, tour in enumerate(solution.tours):
        for k, i in enumerate(tour):
            if not 0 <= i < N:
                raise InvalidSolutionError(f"tours[{j}][{k}] = {shown(i)} is not a node index in [0, {N - 1}]")
            if i in seen:
                raise InvalidSolutionError(
                    f"node {i} is visited twice (tours[{seen[i][0]}][{seen[i][1]}] and tours[{j}][{k}])"
                )
            seen[i] = (j, k)
    dense = instance.dense  # above DENSE_LIMIT: legs from the coordinates or the street network, no matrix
    dist = instance.dist if dense else np.empty((0, 0))
    D = instance.num_depots
    lengths, rewards, excess = [], [], []
    for j, tour in enumerate(solution.tours):
        locs = np.asarray(tour, dtype=np.int64) + D
        if dense:
            L = tour_length(dist, int(instance.starts[j]), int(instance.ends[j]), locs)
        else:
            L = instance_tour_length(instance, j, locs)
        b = float(instance.budgets[j])
        over = L - b
        lengths.append(L)
        rewards.append(float(instance.rewards[list(tour)].sum()) if tour else 0.0)
        excess.append(0.0 if within_budget(L, b) else over)
    reward = float(sum(rewards))
    total = float(sum(lengths))
    return Evaluation(
        reward=reward,
        length=total,
        lengths=tuple(lengths),
        rewards=tuple(rewards),
        excess=tuple(excess),
        feasible=all(e == 0.0 for e in excess),
        num_visited=len(seen),
        rpcb=_rpcb(reward, total),
        vlp=len(seen) / N if N else 0.0,
    )
