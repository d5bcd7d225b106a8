"""Composing methods: a :class:`Pipeline` runs :class:`Stage`\\ s in order within one :class:`Deadline`.

A stage is a registered method, its share of the time left when it starts, and whether it starts from the
best solution so far (``initial=``). A :class:`Hook` is a method a stage may call *while it runs* (a
branch-and-price calling a heuristic after its root): the pipeline hands the stage a callable under the
hook's parameter name, bound to the hook's share of the time left at the moment it is called. Backends never
call each other; they are composed here, by name, through the registry, and every outcome is checked as
:func:`mssbcr.solve` checks it before it becomes the best so far.

The shipped pipelines are declared in ``solvers/compose.py`` and registered like any method; a user can
declare their own::

    from mssbcr.compose import Pipeline, Stage
    polish = Pipeline("greedy+pyvrp", (Stage("greedy", share=0.2), Stage("pyvrp")))
    outcome = polish(inst, time_limit=10.0, seed=0)

A pipeline's bound is the smallest bound any stage proved (each is valid for the same instance); it stops
early once the best reward meets that bound.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any

from . import registry
from .deadline import Deadline
from .exceptions import MssbcrError, SolverError
from .instance import Instance
from .metrics import OPTIMALITY_TOL, meets
from .registry import Outcome
from .solution import Solution, evaluate
from .status import Status

#: Relative tolerance for a backend's claimed reward against the checker's.
CLAIM_TOL = 1e-6


def checked(instance: Instance, method: str, out: Outcome) -> tuple[Solution | None, Any, Status, float | None]:
    """Verify one backend outcome; returns ``(solution, evaluation, status, bound)``.

    An infeasible solution, a claimed reward the checker does not reproduce, a bound below the solution, or
    OPTIMAL without a matching bound raise :class:`~mssbcr.exceptions.SolverError`.
    """
    if not isinstance(out, Outcome):
        raise SolverError(f"method {method!r} returned {type(out).__name__}, not an Outcome")
    status = Status(out.status)
    bound = None if out.bound is None else float(out.bound)
    if bound is not None and not math.isfinite(bound):
        bound = None
    if out.solution is None:
        if status is not Status.NO_SOLUTION:
            raise SolverError(f"method {method!r} returned status {status} without a solution")
        return None, None, status, bound
    if status is Status.NO_SOLUTION:
        status = Status.FEASIBLE
    ev = evaluate(instance, out.solution)
    if not ev.feasible:
        worst = max(range(len(ev.excess)), key=lambda j: ev.excess[j])
        raise SolverError(
            f"method {method!r} returned an infeasible solution: agent {worst} is over budget by "
            f"{ev.excess[worst]:.6g} (length {ev.lengths[worst]:.6g})"
        )
    if out.objective is not None and abs(out.objective - ev.reward) > CLAIM_TOL * max(1.0, abs(ev.reward)):
        raise SolverError(
            f"method {method!r} claims reward {out.objective:.10g} but the checker measures {ev.reward:.10g}"
        )
    if bound is not None and bound < ev.reward - OPTIMALITY_TOL * max(1.0, abs(ev.reward)):
        raise SolverError(
            f"method {method!r} returned bound {bound:.10g} below its own solution's reward {ev.reward:.10g}"
        )
    if status is Status.OPTIMAL and (bound is None or not meets(ev.reward, bound)):
        raise SolverError(
            f"method {method!r} reports OPTIMAL but its bound {bound} does not meet the reward {ev.reward:.10g}"
        )
    if status is Status.FEASIBLE and bound is not None and meets(ev.reward, bound):
        status = Status.OPTIMAL
    return out.solution, ev, status, bound


@dataclass
class Progress:
    """What the stages so far have produced; what a stage's ``when`` and a hook see."""

    instance: Instance
    deadline: Deadline
    seed: int
    params: Mapping[str, Any]
    best: Solution | None = None
    reward: float = -math.inf
    bound: float | None = None
    outcomes: dict[str, Outcome] = field(default_factory=dict)
    pool: list[Solution] = field(default_factory=list)
    incumbents: list[tuple[float, float]] = field(default_factory=list)

    def take(self, name: str, out: Outcome, began: float) -> None:
        """Check ``out`` and keep its solution if it is better, its bound if it is smaller; its incumbents join
        the pipeline's as strict improvements, the last one the checker's reward."""
        solution, ev, _, bound = checked(self.instance, name, out)
        self.outcomes[name] = out
        offset = began - self.deadline.start
        for t, v in out.incumbents:
            self._improved(offset + float(t), float(v))
        if ev is not None and ev.reward > self.reward:
            self.best, self.reward = solution, float(ev.reward)
            last = self.incumbents[-1] if self.incumbents else None
            if last is not None and meets(last[1], self.reward, CLAIM_TOL):
                self.incumbents[-1] = (last[0], self.reward)  # the stage's last incumbent, as the checker sums it
            else:
                self._improved(self.deadline.elapsed(), self.reward)
        if bound is not None:
            self.bound = bound if self.bound is None else min(self.bound, bound)

    def _improved(self, t: float, v: float) -> None:
        last = self.incumbents[-1] if self.incumbents else None
        if last is None or v > last[1] + CLAIM_TOL * max(1.0, abs(last[1])):
            self.incumbents.append((round(max(t, last[0] if last else 0.0), 6), v))

    @property
    def proven(self) -> bool:
        return self.best is not None and self.bound is not None and meets(self.reward, self.bound)


@dataclass(frozen=True)
class Stage:
    """One method of a pipeline.

    - ``method``: a registered method name.
    - ``share``: the fraction of the time left when the stage starts (``1.0``: all of it); ``cap``: at most
      this many seconds (also the stage's limit when the call has none).
    - ``warm``: start from the best solution so far (``initial=``; only for methods that accept one).
    - ``params``: fixed parameters; ``main``: the stage also gets the call's own parameters.
    - ``when``: run only if this returns true for the :class:`Progress` so far (else the stage's statistics
      say ``"skipped: <skip>"``).
    - ``optional``: skip (and say so in the stats) when the method's extra is not installed.
    - ``hooks``: methods this stage may call while it runs (see :class:`Hook`).
    - ``starts``: run the method from each of the best ``starts`` solutions so far (the best, then the
      previous stage's ``pool``), the stage's time split evenly over those left; an int or a function of
      the :class:`Progress`.
    - ``name``: the key of its statistics (default: ``method``).
    """

    method: str | registry.MethodSpec
    share: float = 1.0
    cap: float | None = None
    warm: bool = True
    params: Mapping[str, Any] = field(default_factory=dict)
    main: bool = False
    when: Callable[[Progress], bool] | None = None
    skip: str = "not needed"
    optional: bool = False
    hooks: tuple[Hook, ...] = ()
    starts: int | Callable[[Progress], int] = 1
    name: str | None = None

    @property
    def key(self) -> str:
        return self.name or (self.method if isinstance(self.method, str) else self.method.name)

    def spec(self) -> registry.MethodSpec:
        """The method's spec: registered by name, or given (a pipeline's own, unregistered, core method)."""
        return registry.get(self.method) if isinstance(self.method, str) else self.method


@dataclass(frozen=True)
class Hook:
    """A method a stage may call while it runs: the stage gets ``params[param]``, a callable
    ``(solution=None, deadline=None, **params) -> Outcome | None`` that runs ``method`` (from ``solution`` unless
    it is ``None``) within ``share`` of the time left (at most ``cap`` seconds) of ``deadline`` (the caller's
    own, e.g. a window it was given; default: the pipeline's) and returns its checked outcome (``None`` when
    the hook cannot run: its extra is missing or less than ``min_seconds`` are left)."""

    param: str
    method: str
    share: float
    cap: float | None = None
    min_seconds: float = 0.2
    params: Mapping[str, Any] = field(default_factory=dict)


def _feasible(instance: Instance, solution: Solution) -> bool:
    try:
        return evaluate(instance, solution).feasible
    except MssbcrError:
        return False


def _hook_callable(hook: Hook, progress: Progress, stats: dict[str, Any]) -> Callable[..., Outcome | None]:
    spec = registry.all_specs().get(hook.method)

    def call(solution: Solution | None = None, deadline: Deadline | None = None, **params: Any) -> Outcome | None:
        if spec is None or not spec.available:
            stats[hook.method] = "unavailable"
            return None
        deadline = (deadline or progress.deadline).share(hook.share, hook.cap)
        if deadline.remaining() < hook.min_seconds:
            stats[hook.method] = "no time left"
            return None
        extra = {**hook.params, **params, **({} if solution is None else {"initial": solution})}
        out = spec.load()(progress.instance, time_limit=deadline.limit(), seed=progress.seed, **extra)
        checked(progress.instance, hook.method, out)
        stats[hook.method] = dict(out.stats)
        return out

    return call


@dataclass(frozen=True)
class Pipeline:
    """Stages run in order within one deadline (see the module docstring); callable like a backend."""

    name: str
    stages: tuple[Stage, ...]

    def __call__(
        self, instance: Instance, *, time_limit: float | Deadline | None = None, seed: int = 0, **params: Any
    ) -> Outcome:
        progress = Progress(instance, Deadline.after(time_limit), seed, params)
        stats: dict[str, Any] = {"pipeline": {"name": self.name, "stages": []}}
        initial = params.get("initial")
        if isinstance(initial, Solution) and _feasible(instance, initial):  # the backends judge any other
            progress.take("initial", Outcome(initial), progress.deadline.start)
        for i, stage in enumerate(self.stages):
            if progress.proven:
                stats[stage.key] = "skipped: proven optimal"
            elif i and progress.deadline.expired():
                stats[stage.key] = "skipped: no time left"
            else:
                self._run_stage(stage, i == len(self.stages) - 1, progress, stats)
        status = Status.NO_SOLUTION if progress.best is None else Status.OPTIMAL if progress.proven else Status.FEASIBLE
        return Outcome(
            progress.best,
            status,
            objective=None if progress.best is None else progress.reward,
            bound=progress.bound,
            incumbents=progress.incumbents,
            stats=stats,
        )

    def _run_stage(self, stage: Stage, last: bool, progress: Progress, stats: dict[str, Any]) -> None:
        if stage.when is not None and not stage.when(progress):
            stats[stage.key] = f"skipped: {stage.skip}"
            return
        spec = stage.spec()
        if not spec.available and stage.optional:
            stats[stage.key] = "unavailable"
            return
        run = spec.load()
        deadline = (
            progress.deadline
            if last and stage.share == 1.0 and stage.cap is None
            else progress.deadline.share(stage.share, stage.cap)
        )
        kwargs: dict[str, Any] = dict(stage.params)
        if stage.main:  # the call's parameters, its ``initial`` included (the backend validates it)
            kwargs.update(progress.params)
        sub: dict[str, Any] = {}
        for hook in stage.hooks:
            kwargs[hook.param] = _hook_callable(hook, progress, sub)
        starts = _starts(stage, spec, progress)
        began = time.perf_counter()
        runs = []
        for rank, initial in enumerate(starts):
            if rank and deadline.expired():
                break
            if initial is not None:
                kwargs["initial"] = initial
            part = deadline.share(1.0 / (len(starts) - rank)) if deadline.limited else deadline
            out = run(progress.instance, time_limit=part.limit(), seed=progress.seed, **kwargs)
            progress.take(stage.key, out, part.start)
            progress.pool = list(out.pool) if rank == 0 and out.pool else progress.pool
            runs.append({"objective": out.objective, "seconds": round(part.elapsed(), 6)})
            stats[stage.key] = {**dict(out.stats), **({"hooks": sub} if sub else {})}
        if len(runs) > 1:  # a stage run from several starts: each start's result
            stats[stage.key]["starts"] = runs
        stats["pipeline"]["stages"].append(
            {
                "stage": stage.key,
                "seconds": round(time.perf_counter() - began, 6),
                "reward": None if progress.best is None else progress.reward,
            }
        )


def _starts(stage: Stage, spec: registry.MethodSpec, progress: Progress) -> list[Solution | None]:
    """The solutions a stage runs from: ``[None]`` when it starts cold, else the best and then the pool."""
    if not (stage.warm and spec.accepts_initial and progress.best is not None):
        return [None]
    k = stage.starts(progress) if callable(stage.starts) else stage.starts
    out: list[Solution | None] = [progress.best]
    for sol in progress.pool:
        if len(out) >= k:
            break
        if not any(o is not None and sol.tours == o.tours for o in out):
            out.append(sol)
    return out


__all__ = ["CLAIM_TOL", "Hook", "Pipeline", "Progress", "Stage", "checked"]
