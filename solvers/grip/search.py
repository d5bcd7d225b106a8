"""GRIP's search mode, the start phase: ``mssbcr.solve(inst, "grip", search=True, time_limit=T)``.

Search mode is a pipeline (declared in ``solvers/compose/grip.py``): this start (or the ``insertion``
heuristic with ``start="insertion"``) within :data:`START_SHARE` of the limit, ``refine`` on the best few
within :data:`REFINE_SHARE` of it, then PyVRP warm-started from the best for the rest (skipped when less
than :data:`MIN_PYVRP_S` is left or without the ``references`` extra).

The start, on the deadline of its share (:func:`run_start`): GRIP's greedy decoding first (scored at once
with re-optimised tours, as one pass scores it by default: the first incumbent) and the empty start; then,
when the time the first forward pass took says the seven other symmetries fit in what is left, the
augmented decodings (``augment``); then ``samples`` sampled assignments (half of what is left to draw them),
scored in chunks (:data:`solvers.grip.candidates.CHUNK`) until the share is used; then the ``rescore`` best
once more with re-optimised tours. It returns the best candidate and the next ``refine_top - 1`` distinct
ones (``Outcome.pool``), which the ``refine`` stage starts from. Search mode's defaults of the sampling
options are :data:`~solvers.grip.options.SEARCH_DEFAULTS` (explicit keywords win).
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Status

from .candidates import Candidates, base_assignments
from .inference import policy_assignments
from .options import SEARCH_DEFAULTS, V2_POLISH, GripParams
from .rollout import InstanceArrays

#: The start phase (GRIP decoding, augmentation, sampling) gets this fraction of the limit.
START_SHARE = 0.15
#: The ``refine`` stage gets this fraction of the limit after the start's share.
REFINE_SHARE = 0.10
#: PyVRP runs only when at least this many seconds are left.
MIN_PYVRP_S = 0.02
#: Safety factor on the measured first forward pass when deciding whether the augmented one fits.
AUGMENT_MARGIN = 1.25


def _learned_start(
    instance: Instance, p: GripParams, seed: int, deadline: Deadline, cfg0: Any, on_best: Any, stats: dict[str, Any]
) -> Candidates:
    """The greedy decoding and the empty start scored at once; then the augmented and the sampled
    decodings, not scored yet."""
    N = instance.num_nodes
    greedy, beta, net_s = policy_assignments(instance, p, seed)
    c = Candidates(InstanceArrays.of(instance, beta), greedy)
    on_best(c.score_one(cfg0))
    if p.empty_start_for(N):  # the second candidate, as one pass has it
        c.assign = np.concatenate([c.assign, np.full((1, N), -1, dtype=c.assign.dtype)], axis=0)
        on_best(max(c.score_one(cfg0), c.best_score))
    stats["network_s"] = round(net_s, 6)
    stats["augmented"] = bool(p.augment and 7 * net_s * AUGMENT_MARGIN < deadline.remaining())
    if stats["augmented"]:
        c.assign = np.concatenate([c.assign, policy_assignments(instance, p, seed, symmetries=range(1, 8))[0]])
    if p.samples and not deadline.expired():  # half of what is left for the samples, the rest to score them
        sampled = policy_assignments(instance, p, seed, symmetries=(), samples=p.samples, deadline=deadline.share(0.5))[
            0
        ]
        c.assign = np.concatenate([c.assign, sampled])
    return c


def run_start(instance: Instance, deadline: Deadline, seed: int, p: GripParams) -> Outcome:
    """Search mode's start within ``deadline`` (see the module docstring); incumbents on ``deadline``'s clock."""
    points: list[tuple[float, float]] = []

    def on_best(v: float) -> None:
        if not points or v > points[-1][1]:
            points.append((round(deadline.elapsed(), 6), float(v)))

    stats: dict[str, Any] = {
        "search": True,
        "start": p.start,
        "stages": p.stages,
        "network_s": None,
        "augmented": False,
    }
    cfg = p.rollout
    # the first candidate as one pass scores it (by default); the re-scored ones the same way
    cfg0 = dataclasses.replace(cfg, reoptimize=True, polish=max(cfg.polish, V2_POLISH), exchange=cfg.reinsert)
    if p.learned:
        c = _learned_start(instance, p, seed, deadline, cfg0, on_best, stats)
    else:
        c = Candidates(InstanceArrays.of(instance, 1.0), base_assignments(instance, p, seed))
        on_best(c.score_one(cfg0))
    c.score(cfg, deadline, on_best)
    if p.rescore and not p.reoptimize and not deadline.expired():
        c.rescore(p.rescore, cfg0, deadline, on_best)
    picks, sols, reward = c.best_and_pool(max(1, p.refine_top))
    stats.update(
        candidates=int(c.assign.shape[0]),
        evaluated=len(c.scores),
        chosen=picks[0],
        pool_candidates=picks,
        start_s=round(deadline.elapsed(), 6),
    )
    return Outcome(sols[0], Status.FEASIBLE, objective=reward, incumbents=points, stats=stats, pool=sols[1:])


__all__ = ["AUGMENT_MARGIN", "MIN_PYVRP_S", "REFINE_SHARE", "SEARCH_DEFAULTS", "START_SHARE", "run_start"]
