"""GRIP's candidates: assignments scored through Stages III-V, the best chosen, the next best as a pool.

Both ways GRIP runs use these steps, on one :class:`mssbcr.Deadline`: one pass
(:func:`solvers.grip.inference.run`) scores every candidate, search mode's start
(:func:`solvers.grip.search.run_start`) scores the first ones at once and the rest while its share lasts.
Candidates are scored in chunks of :data:`CHUNK` (one compiled call each) with a check of the deadline before
every chunk but the first; ``rescore`` re-runs the best ones, one at a time, with re-optimised tours.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from mssbcr import Deadline, Instance, Solution
from mssbcr.metrics import meets

from .options import GripParams
from .rollout import InstanceArrays, RolloutConfig, rollout_rewards, rollout_tours

#: Candidate assignments scored per compiled call between two checks of the time limit.
CHUNK = 8
#: Relative tolerance under which two scores are a tie (the rollouts may sum the same rewards in another order).
TIE_TOL = 1e-9


@dataclass
class Candidates:
    """Assignments ``(C, N)`` of one instance; ``scores[i]`` and ``configs[i]`` of the first ``len(scores)``
    (the ones scored so far), each the best score known and the rollout configuration that gives it."""

    arr: InstanceArrays
    assign: np.ndarray
    scores: list[float] = field(default_factory=list)
    configs: list[RolloutConfig] = field(default_factory=list)

    @property
    def best_score(self) -> float:
        return max(self.scores) if self.scores else -np.inf

    def score(self, cfg: RolloutConfig, deadline: Deadline, on_best: Callable[[float], None] | None = None) -> None:
        """Score the candidates not scored yet with ``cfg`` in chunks, while ``deadline`` lasts (at least one
        chunk when none is scored yet)."""
        for k in range(len(self.scores), self.assign.shape[0], CHUNK):
            if self.scores and deadline.expired():
                break
            self.scores.extend(float(v) for v in rollout_rewards(self.arr, self.assign[k : k + CHUNK], cfg))
            self.configs.extend([cfg] * (len(self.scores) - len(self.configs)))
            if on_best is not None:
                on_best(self.best_score)

    def score_one(self, cfg: RolloutConfig) -> float:
        """Score the next candidate alone with ``cfg`` (its tours built as :meth:`tours` builds them)."""
        i = len(self.scores)
        self.scores.append(float(rollout_tours(self.arr, self.assign[i], cfg)[2]))
        self.configs.append(cfg)
        return self.scores[-1]

    def rescore(
        self, k: int, cfg: RolloutConfig, deadline: Deadline, on_best: Callable[[float], None] | None = None
    ) -> None:
        """Re-run the ``k`` best scored candidates, one at a time while ``deadline`` lasts, with ``cfg``;
        keep the better score of each."""
        top = np.argsort(-np.asarray(self.scores), kind="stable")[:k]
        for i in top:  # one at a time: a re-optimised rollout at N = 1000 takes a noticeable time
            if deadline.expired():
                break
            again = float(rollout_rewards(self.arr, self.assign[i : i + 1], cfg)[0])
            if again > self.scores[i]:
                self.scores[i], self.configs[i] = again, cfg
                if on_best is not None:
                    on_best(self.best_score)

    def order(self) -> list[int]:
        """The scored candidates, best first; ties (up to :data:`TIE_TOL`): the earlier one."""
        top = self.best_score
        best = min(i for i, v in enumerate(self.scores) if meets(v, top, TIE_TOL))
        return [best, *(i for i in sorted(range(len(self.scores)), key=lambda i: (-self.scores[i], i)) if i != best)]

    def tours(self, i: int) -> tuple[list[list[int]], float]:
        """The tours of candidate ``i`` (under its configuration) and their reward."""
        tours, _, reward = rollout_tours(self.arr, self.assign[i], self.configs[i])
        return tours, float(reward)

    def best_and_pool(self, k: int) -> tuple[list[int], list[Solution], float]:
        """The indices and solutions of the best candidate and up to ``k - 1`` more with distinct assignments
        and distinct tours, best first; and the best one's reward."""
        picks: list[int] = []
        sols: list[Solution] = []
        reward = -np.inf
        for i in self.order():
            if len(picks) == max(1, k):
                break
            if any(np.array_equal(self.assign[i], self.assign[j]) for j in picks):
                continue
            tours, r = self.tours(i)
            if not picks:
                reward = r
            elif any(s.tours == Solution(tours).tours for s in sols):
                continue
            picks.append(i)
            sols.append(Solution(tours))
        return picks, sols, reward


def base_assignments(instance: Instance, p: GripParams, seed: int) -> np.ndarray:
    """Unlearned assignments ``(1 + samples, N)``: random (seeded) or nearest start depot; or ``(1, N)``
    all unassigned (``"none"``)."""
    M, N = instance.num_agents, instance.num_nodes
    rng = np.random.default_rng(seed)
    if p.base_assignment == "none":
        return np.full((1, N), -1, dtype=np.int64)
    if p.base_assignment == "nearest":
        d = instance.dist[np.asarray(instance.starts)][:, instance.num_depots :]  # (M, N)
        first = d.argmin(axis=0)[None, :]
    else:
        first = rng.integers(0, M, size=(1, N))
    if p.samples:
        return np.concatenate([first, rng.integers(0, M, size=(p.samples, N))], axis=0)
    return first
