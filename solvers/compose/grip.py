"""``method="grip"`` as declared pipelines: GRIP's core, then ``refine`` on its best candidates, and in
search mode ``refine`` and PyVRP after the start.

- one pass: ``Stage(CORE)`` alone; with ``refine_top = k > 0`` the core within :data:`ONE_PASS_SHARE` of the
  limit, then ``refine`` from each of its ``k`` best distinct candidates (its solution, then its
  ``Outcome.pool``), the rest of the time split evenly;
- search mode (``search=True``): the start within :data:`~solvers.grip.search.START_SHARE` of the limit (the
  core, or ``insertion`` with ``start="insertion"``), ``refine`` from the ``refine_top`` best within
  :data:`~solvers.grip.search.REFINE_SHARE` of the limit, then ``pyvrp`` from the best for what is left
  (skipped below :data:`~solvers.grip.search.MIN_PYVRP_S` seconds or without the ``references`` extra).

The pipeline's nested statistics are flattened into the keys GRIP has always reported (:func:`flat_stats`);
every key is there whether its phase ran or not (``pyvrp_iterations: 0`` with ``pyvrp_skipped`` saying why).

Two things the :class:`~mssbcr.compose.Stage` API does not say, worked around here: a ``starts`` stage keeps
only its last start's statistics, so the ``refine`` stage is a small function stage (:data:`REFINE`) that
records each start's reward and times (for ``chosen`` and ``refine_s``); and a stage's share is of the time
*left*, so search mode's refine share of the limit is taken as ``REFINE_SHARE / (1 - START_SHARE)`` of what
the start leaves (the same when the start keeps to its share).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, InvalidParameterError, Outcome, registry
from mssbcr.compose import Pipeline, Progress, Stage
from mssbcr.metrics import meets
from mssbcr.registry import MethodSpec
from solvers.grip.options import GripParams
from solvers.grip.search import MIN_PYVRP_S, REFINE_SHARE, START_SHARE

#: GRIP's core (not a method of its own): one pass, or search mode's start.
CORE = MethodSpec(
    name="grip",
    target="solvers.grip.inference:run",
    requires=("torch",),
    extra="grip",
    description="GRIP's core: the policy's candidates through Stages III-V, the best and a pool",
)
#: ``refine`` from one start, recording its reward and times (see the module docstring).
REFINE = MethodSpec(
    name="refine",
    target="solvers.compose.grip:refine_recorded",
    accepts_initial=True,
    description="refine from one of GRIP's candidates, recorded",
)
#: One pass with ``refine_top``: the core's share of the limit (the ``refine`` starts get the rest).
ONE_PASS_SHARE = 0.5


def refine_recorded(
    instance: Instance, *, time_limit: float | None, seed: int, record: list[dict[str, Any]], **params: Any
) -> Outcome:
    """The ``refine`` method, its reward and start and end times appended to ``record``."""
    began = time.perf_counter()
    out = registry.get("refine").load()(instance, time_limit=time_limit, seed=seed, **params)
    record.append({"objective": out.objective, "began": began, "ended": time.perf_counter()})
    return out


def _has_nodes(progress: Progress) -> bool:
    return progress.instance.num_nodes > 0


def _pyvrp_fits(progress: Progress) -> bool:
    return _has_nodes(progress) and progress.deadline.remaining() >= MIN_PYVRP_S


def declared(p: GripParams, record: list[dict[str, Any]]) -> Pipeline:
    """The pipeline of a ``grip`` call with parameters ``p``; ``record`` collects the ``refine`` starts."""
    refine = Stage(
        REFINE, starts=p.refine_top, params={"record": record}, when=lambda pr: p.refine_top > 0 and _has_nodes(pr)
    )
    if not p.search:
        if not p.refine_top:
            return Pipeline("grip", (Stage(CORE, main=True, warm=False),))
        return Pipeline("grip", (Stage(CORE, share=ONE_PASS_SHARE, main=True, warm=False), refine))
    start = (
        Stage(CORE, share=START_SHARE, main=True, warm=False)
        if p.start == "grip"
        else Stage("insertion", share=START_SHARE, warm=False)
    )
    refine = Stage(
        REFINE,
        share=REFINE_SHARE / (1.0 - START_SHARE),
        starts=p.refine_top,
        params={"record": record},
        when=refine.when,
    )
    return Pipeline("grip", (start, refine, Stage("pyvrp", optional=True, when=_pyvrp_fits)))


def grip(instance: Instance, *, time_limit: float | Deadline | None, seed: int, **params: Any) -> Outcome:
    """``method="grip"``: the declared pipeline of these parameters, its statistics flat."""
    deadline = Deadline.after(time_limit)
    p = GripParams.from_kwargs(**params)
    if p.search and not deadline.limited:
        raise InvalidParameterError("search=True needs a time_limit (search mode spends the whole limit), got None")
    if not instance.dense:  # city scale: GRIP on cells, then city (solvers/compose/cells.py)
        from solvers.compose import cells

        out = cells.declared(instance, p, params)(instance, time_limit=deadline, seed=seed, **params)
        return Outcome(
            out.solution,
            out.status,
            objective=out.objective,
            bound=out.bound,
            incumbents=improving(out.incumbents, out.objective, deadline.elapsed()),
            stats=cells.flat_stats(out.stats),
        )
    record: list[dict[str, Any]] = []
    out = declared(p, record)(instance, time_limit=deadline, seed=seed, **params)
    stats = flat_stats(p, out.stats, record, out.objective, deadline)
    if instance.num_nodes == 0 and p.search:
        stats.update(refine_skipped="no nodes", pyvrp_skipped="no nodes")
    incumbents = improving(out.incumbents, out.objective, deadline.elapsed())
    return Outcome(
        out.solution, out.status, objective=out.objective, bound=out.bound, incumbents=incumbents, stats=stats
    )


def _chosen(core: dict[str, Any], record: list[dict[str, Any]]) -> tuple[Any, float]:
    """The candidate the answer comes from (a refined start replaces it only if strictly better) and the
    reward the core's candidates reached."""
    picks = core.get("pool_candidates") or [core.get("chosen")]
    chosen, reward = picks[0], float(core.get("reward_before_refine", -math.inf))
    for rank, r in enumerate(record):
        if r["objective"] is not None and float(r["objective"]) > reward:
            chosen, reward = (picks[rank] if rank < len(picks) else None), float(r["objective"])
    return chosen, reward


def flat_stats(
    p: GripParams, nested: dict[str, Any], record: list[dict[str, Any]], reward: float | None, deadline: Deadline
) -> dict[str, Any]:
    """The statistics GRIP reports, from the pipeline's (``nested``) and the recorded ``refine`` starts."""
    stages = nested.get("pipeline", {}).get("stages", [])
    rewards = {s["stage"]: s["reward"] for s in stages}
    seconds = {s["stage"]: s["seconds"] for s in stages}
    core = nested.get("grip") if isinstance(nested.get("grip"), dict) else {}
    refined = {
        "refine_s": round(record[-1]["ended"] - record[0]["began"], 6) if record else None,
        "refine_skipped": None if record else _why(nested.get("refine"), "refine_top=0"),
    }
    if not p.search:
        stats = {k: v for k, v in core.items() if k != "pool_candidates"}
        if core:
            stats["chosen"] = _chosen(core, record)[0]
        return {**stats, **refined}
    start_key = "grip" if p.start == "grip" else "insertion"
    start_reward = rewards.get(start_key)
    stats: dict[str, Any] = {
        "search": True,
        "start": p.start,
        "stages": p.stages,
        "candidates": 1,
        "evaluated": 1,
        "network_s": None,
        "augmented": False,
        "chosen": None,
        **{k: v for k, v in core.items() if k != "pool_candidates"},
    }
    if core:
        stats["chosen"] = _chosen({**core, "reward_before_refine": start_reward}, record)[0]
    stats.update(
        start_reward=start_reward,
        start_s=seconds.get(start_key),
        **refined,
        refine_reward=rewards.get("refine", start_reward),
    )
    if record:
        stats["refine_s"] = round(record[-1]["ended"] - deadline.start, 6)
    else:
        stats["refine_s"] = stats["start_s"]
    py = nested.get("pyvrp")
    stats.update(
        pyvrp_iterations=py.get("iterations", 0) if isinstance(py, dict) else 0,
        pyvrp_reward=reward,
        pyvrp_skipped=None if isinstance(py, dict) else _why(py, "no time left"),
        search_s=round(deadline.elapsed(), 6),
    )
    return stats


def _why(skipped: object, default: str) -> str:
    """Why a stage did not run, in the words GRIP's statistics have used."""
    if skipped == "unavailable":
        return "references extra not installed"
    if skipped == "skipped: no time left":
        return "no time left"
    return default


def improving(points: list[tuple[float, float]], final: float | None, now: float) -> list[tuple[float, float]]:
    """``points`` as strict improvements (equal up to the order rewards are summed in: not one), the last the
    checker's ``final`` reward."""
    out: list[tuple[float, float]] = []
    for t, v in points:
        if not out or v > out[-1][1] + 1e-9 * max(1.0, abs(out[-1][1])):
            out.append((max(float(t), out[-1][0]) if out else float(t), float(v)))
    if final is None:
        return out
    if out and meets(out[-1][1], final, 1e-9):
        out[-1] = (out[-1][0], float(final))
    elif not out or final > out[-1][1]:
        out.append((round(max(now, out[-1][0] if out else 0.0), 6), float(final)))
    return out


def warm_up(params: dict[str, Any] | None = None, instance: Any = None) -> None:
    """The ``grip`` pipeline's warm-up: the core's (torch, weights, rollouts), then its stages' -- ``refine``
    (``refine_top`` and search mode) and, with the ``references`` extra, ``pyvrp`` (search mode). For a
    call's ``params`` outside search mode, only what they reach: the core's for them
    (:func:`solvers.grip.warmup.grip`, no torch for greedy decodings) and ``refine``'s with ``refine_top``."""
    from solvers.grip.inference import warm_up as warm_core

    if instance is not None and not instance.dense:  # city scale: the cells' core, then city
        from solvers.compose.cells import _OWN, CELL_DEFAULTS
        from solvers.grip.warmup import grip as warm_core_for

        own = {k: v for k, v in (params or {}).items() if k not in _OWN}
        warm_core_for({**CELL_DEFAULTS, **own})
        registry.get("city").warm_up()
        if (params or {}).get("start") == "insertion":
            registry.get("insertion").warm_up()
        return
    if params is not None and params.get("search") is not True:
        from solvers.grip.warmup import grip as warm_core_for

        warm_core_for(params, instance)
        if params.get("refine_top"):
            registry.get("refine").warm_up()
        return
    warm_core()
    registry.get("refine").warm_up()
    pyvrp = registry.get("pyvrp")
    if pyvrp.available:
        pyvrp.warm_up()


def tier(params: dict[str, Any], instance: Any) -> bool:
    """``MethodSpec.tier`` of ``grip``: a greedy one pass (no samples, no search, no ``refine_top``) on a small
    instance runs its rollouts in plain Python (:func:`solvers.routing.jit.interpret`), with nothing to compile;
    the shipped weights are read here (numpy, no torch), before the clock. Anything else warms up as it always
    did."""
    from solvers.routing.jit import compile_all, interpret

    if params.get("search") or params.get("samples") or params.get("refine_top") or params.get("checkpoint"):
        compile_all()  # this call runs compiled (and so does the process from now on)
        return False
    if not interpret(params, instance):
        return False
    from solvers.grip.checkpoint import NUMPY, load_policy, resolve_checkpoint

    if resolve_checkpoint(None).is_file():
        load_policy(None, NUMPY)  # cached per process: the weights are not the call's time
    return True


def teacher(name: str, time_limit: float | None) -> Callable[[Instance], Any]:
    """A label teacher for :func:`solvers.grip.imitation.make_labels`: ``instance -> Solution`` by the method
    ``name`` (seed 0) within ``time_limit``."""
    import mssbcr

    def solve(instance: Instance) -> Any:
        return mssbcr.solve(instance, name, time_limit=time_limit, seed=0).solution

    solve.__name__ = name
    return solve


def insertion_rewards(instances: list[Instance]) -> np.ndarray | None:
    """The ``insertion`` greedy's reward per instance (the trainer's validation baseline), or ``None`` when
    that method is not available."""
    import mssbcr

    try:
        return np.asarray([mssbcr.solve(inst, "insertion").evaluation.reward for inst in instances])
    except (mssbcr.UnknownMethodError, mssbcr.MissingDependencyError, ImportError):
        return None


__all__ = [
    "CORE",
    "ONE_PASS_SHARE",
    "REFINE",
    "declared",
    "flat_stats",
    "grip",
    "improving",
    "insertion_rewards",
    "refine_recorded",
    "teacher",
    "tier",
    "warm_up",
]
