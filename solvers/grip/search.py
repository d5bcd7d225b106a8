"""GRIP's search mode: ``mssbcr.solve(inst, "grip", search=True, time_limit=T)`` spends the whole limit.

Phases, on one clock that starts when the call does (model building and the network included):

1. **Start** (until :data:`START_SHARE` of the limit): GRIP's greedy decoding first (scored at once with
   re-optimised tours, as one pass scores it by default: the first incumbent); then, when the time the first
   forward pass took says the seven other symmetries fit in what is left of the share, the augmented
   decodings (``augment``); then ``samples`` sampled assignments, scored in chunks of
   :data:`~solvers.grip.inference.CHUNK` until the share is used; then the ``rescore`` best once more with
   re-optimised tours. With ``start="insertion"`` this phase is the ``insertion`` heuristic alone (the
   ablation: the same search from an unlearned start).
2. **Refine** (until :data:`REFINE_SHARE` more of the limit, at least half of that from the end of phase 1):
   the ``refine`` local search on each of the ``refine_top`` best distinct candidates, the time split evenly;
   the best kept.
3. **PyVRP** (the rest): PyVRP's iterated local search warm-started from the best solution so far
   (``method="pyvrp"`` with ``initial=``; its answer is never below its start). Skipped without the
   ``references`` extra or when less than :data:`MIN_PYVRP_S` is left.

The answer is the best of all phases (never below GRIP's own greedy decoding when ``start="grip"``); the
incumbents ``(seconds, reward)`` of every phase are reported on the one clock, each a strict improvement.
Search mode's defaults of the sampling options are :data:`SEARCH_DEFAULTS` (explicit keywords win).
"""

from __future__ import annotations

import dataclasses
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from mssbcr import Instance, Outcome, Solution, Status, evaluate, registry

from .rollout import V2_POLISH, InstanceArrays, rollout_rewards, rollout_tours

if TYPE_CHECKING:
    from .inference import GripParams

#: What ``search=True`` sets unless the call names the keyword itself.
SEARCH_DEFAULTS: dict[str, Any] = {
    "augment": True,
    "samples": 64,
    "rescore": 4,
    "refine_top": 3,
    "threads": 1,
    "reoptimize": False,  # many candidates: plain rollouts, the best few re-scored with re-optimised tours
    "polish": 0,  # ... and polished ones (the first candidate is scored as one pass scores it)
    "exchange": False,
}

#: Phase 1 (GRIP decoding, augmentation, sampling) ends at this fraction of the limit.
START_SHARE = 0.15

#: Phase 2 (refine) gets this fraction of the limit after phase 1's share.
REFINE_SHARE = 0.10

#: PyVRP runs only when at least this many seconds are left.
MIN_PYVRP_S = 0.02

#: Safety factor on the measured first forward pass when deciding whether the augmented one fits.
AUGMENT_MARGIN = 1.25


class _Curve:
    """Incumbents ``(seconds since t0, reward)``, strictly increasing in reward."""

    def __init__(self, t0: float) -> None:
        self.t0 = t0
        self.points: list[tuple[float, float]] = []

    def add(self, reward: float, at: float | None = None) -> None:
        t = (time.perf_counter() if at is None else at) - self.t0
        # the rollouts and the checker may sum the same rewards in another order: not an improvement
        if not self.points or reward > self.points[-1][1] + 1e-9 * max(1.0, abs(self.points[-1][1])):
            t = max(t, self.points[-1][0] if self.points else 0.0)
            self.points.append((float(t), float(reward)))

    def add_relative(self, points: list[tuple[float, float]], start: float) -> None:
        for t, v in points:
            self.add(float(v), at=start + float(t))

    @property
    def best(self) -> float:
        return self.points[-1][1] if self.points else -np.inf


def _grip_phase(
    instance: Instance, p: GripParams, seed: int, deadline: float, curve: _Curve, stats: dict[str, Any]
) -> tuple[np.ndarray, list[float], list[Any], InstanceArrays]:
    """Phase 1 with the learned policy: candidates ``(C, N)``, their scores and rollout configs (the first
    ``len(scores)`` candidates were scored; the greedy decoding always is)."""
    import torch

    from .checkpoint import load_policy
    from .features import collate
    from .inference import CHUNK, _base_candidates, torch_threads
    from .policy import decode
    from .trainer import resolve_device

    N = instance.num_nodes
    cfg = p.rollout
    # the first candidate as one pass scores it (by default); the re-scored ones the same way
    cfg0 = dataclasses.replace(cfg, reoptimize=True, polish=max(cfg.polish, V2_POLISH), exchange=cfg.reinsert)
    if p.learned:
        device = resolve_device(p.device)
        model = load_policy(p.checkpoint, device)
        beta = float(model.config.beta)
        arr = InstanceArrays.of(instance, beta)
        with torch_threads(p.threads), torch.inference_mode():
            t_net = time.perf_counter()
            batch = collate([instance], beta, [0]).to(device)
            greedy = decode(model, batch, rounds=p.rounds, unassigned_bias=p.unassigned_bias)  # (1, 1, N)
            net_s = time.perf_counter() - t_net
            cands = [greedy[:, 0, :N].cpu().numpy()]
            scores = [float(rollout_tours(arr, cands[0][0], cfg0)[2])]
            curve.add(scores[0])
            if p.empty_start_for(N):  # the second candidate, as one pass has it
                cands.append(np.full((1, N), -1, dtype=cands[0].dtype))
                scores.append(float(rollout_tours(arr, cands[1][0], cfg0)[2]))
                curve.add(max(scores))
            stats["network_s"] = round(net_s, 6)
            left = deadline - time.perf_counter()
            stats["augmented"] = bool(p.augment and 7 * net_s * AUGMENT_MARGIN < left)
            if stats["augmented"]:
                batch8 = collate([instance] * 7, beta, list(range(1, 8))).to(device)
                more = decode(model, batch8, rounds=p.rounds, unassigned_bias=p.unassigned_bias)
                cands.append(more[:, 0, :N].cpu().numpy())
            if p.samples and time.perf_counter() < deadline:
                gen = torch.Generator(device=device).manual_seed(int(seed))
                now = time.perf_counter()  # half of what is left for the samples, the rest to score them
                sampled = decode(
                    model, batch, greedy=False, num_samples=p.samples, generator=gen, rounds=p.rounds,
                    deadline=now + 0.5 * (deadline - now), unassigned_bias=p.unassigned_bias,
                )
                cands.append(sampled[0, :, :N].cpu().numpy())
        cand = np.concatenate(cands, axis=0)
    else:
        arr = InstanceArrays.of(instance, 1.0)
        cand = _base_candidates(instance, p, seed)
        scores = [float(rollout_tours(arr, cand[0], cfg0)[2])]
        curve.add(scores[0])
    first = len(scores)  # scored with cfg0
    for k in range(first, cand.shape[0], CHUNK):
        if time.perf_counter() >= deadline:
            break
        scores.extend(float(v) for v in rollout_rewards(arr, cand[k : k + CHUNK], cfg))
        curve.add(max(scores))
    configs = [cfg0] * first + [cfg] * (len(scores) - first)
    if p.rescore and not p.reoptimize and time.perf_counter() < deadline:
        cfg_re = cfg0
        top = np.argsort(-np.asarray(scores), kind="stable")[: p.rescore]
        for i in top:  # one at a time: a re-optimised rollout at N = 1000 takes a noticeable time
            if time.perf_counter() >= deadline:
                break
            again = float(rollout_rewards(arr, cand[i : i + 1], cfg_re)[0])
            if again > scores[i]:
                scores[i], configs[i] = again, cfg_re
                curve.add(max(scores))
    stats.update(candidates=int(cand.shape[0]), evaluated=len(scores))
    return cand, scores, configs, arr


def _distinct_best(cand: np.ndarray, scores: list[float], k: int) -> list[int]:
    """Indices of the ``k`` best-scored candidates with distinct assignments (ties: the earlier one)."""
    order = sorted(range(len(scores)), key=lambda i: (-scores[i], i))
    picks: list[int] = []
    for i in order:
        if len(picks) == k:
            break
        if all(not np.array_equal(cand[i], cand[j]) for j in picks):
            picks.append(i)
    return picks


def run_search(instance: Instance, *, time_limit: float, seed: int, p: GripParams, t0: float) -> Outcome:
    """Search mode (see the module docstring); ``t0`` is when the call began (``time.perf_counter()``)."""
    rewards = np.asarray(instance.rewards, dtype=np.float64)
    curve = _Curve(t0)
    stats: dict[str, Any] = {"search": True, "start": p.start, "stages": p.stages}
    start_deadline = t0 + START_SHARE * time_limit
    end = t0 + time_limit

    def reward_of(sol: Solution) -> float:
        return float(sum(float(rewards[list(t)].sum()) if t else 0.0 for t in sol.tours))

    # phase 1: the starting solutions
    starts: list[Solution]
    if p.start == "insertion":
        ins = registry.get("insertion").load()(
            instance, time_limit=max(start_deadline - time.perf_counter(), 1e-3), seed=seed
        )
        starts = [ins.solution]
        curve.add(reward_of(ins.solution))
        stats.update(candidates=1, evaluated=1)
    else:
        cand, scores, configs, arr = _grip_phase(instance, p, seed, start_deadline, curve, stats)
        picks = _distinct_best(cand, scores, max(1, p.refine_top))
        starts = [Solution(rollout_tours(arr, cand[i], configs[i])[0]) for i in picks]
        stats["chosen"] = picks[0]
    best = starts[0]
    best_reward = reward_of(best)
    stats["start_reward"] = best_reward
    stats["start_s"] = round(time.perf_counter() - t0, 6)

    # phase 2: refine the best few
    if p.refine_top:
        run_refine = registry.get("refine").load()
        now = time.perf_counter()
        refine_end = min(max(start_deadline + REFINE_SHARE * time_limit, now + 0.5 * REFINE_SHARE * time_limit),
                         t0 + 0.9 * time_limit)
        for rank, sol in enumerate(starts):
            left = refine_end - time.perf_counter()
            if left <= 0:
                break
            begin = time.perf_counter()
            ref = run_refine(instance, time_limit=left / (len(starts) - rank), seed=seed, initial=sol)
            curve.add_relative(ref.incumbents, begin)
            if ref.objective is not None and float(ref.objective) > best_reward:
                best, best_reward = ref.solution, float(ref.objective)
                if p.start == "grip":
                    stats["chosen"] = picks[rank]
        stats["refine_reward"] = best_reward
        stats["refine_s"] = round(time.perf_counter() - t0, 6)

    # phase 3: PyVRP from the best so far
    left = end - time.perf_counter()
    pyvrp_spec = registry.get("pyvrp")
    if left >= MIN_PYVRP_S and pyvrp_spec.available and evaluate(instance, best).feasible:
        begin = time.perf_counter()
        out = pyvrp_spec.load()(instance, time_limit=left, seed=seed, initial=best)
        curve.add_relative(out.incumbents, begin)
        stats["pyvrp_iterations"] = out.stats.get("iterations")
        if out.solution is not None and out.objective is not None and float(out.objective) > best_reward:
            best, best_reward = out.solution, float(out.objective)
        stats["pyvrp_reward"] = best_reward
    else:
        stats["pyvrp_skipped"] = (
            "no time left" if left < MIN_PYVRP_S
            else "references extra not installed" if not pyvrp_spec.available
            else "start infeasible"  # cannot happen: GRIP's rollouts and refine keep every tour within budget
        )
    best_reward = reward_of(best)  # summed as the checker sums it
    curve.add(best_reward)
    t_last, v_last = curve.points[-1]
    if v_last != best_reward:  # equal up to summation order: report the checker's number
        curve.points[-1] = (t_last, best_reward)
    stats["search_s"] = round(time.perf_counter() - t0, 6)
    return Outcome(
        solution=best, status=Status.FEASIBLE, objective=best_reward, incumbents=curve.points, stats=stats
    )
