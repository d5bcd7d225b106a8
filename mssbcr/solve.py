"""``solve()``: run any registered method and check everything it claims."""

from __future__ import annotations

import math
import os
import time
from typing import Any

from . import registry
from .exceptions import InstanceTooLargeError, InvalidParameterError, SolverError
from .instance import Instance
from .metrics import OPTIMALITY_TOL, gap, meets
from .params import check_int
from .registry import Outcome
from .result import Result
from .solution import Solution, evaluate
from .status import Status

#: Relative tolerance for a backend's claimed reward against the checker's.
CLAIM_TOL = 1e-6


def _check_time_limit(time_limit: float | None) -> float | None:
    if time_limit is None:
        return None
    if isinstance(time_limit, bool) or not isinstance(time_limit, int | float):
        raise InvalidParameterError(f"time_limit must be a number of seconds or None, got {time_limit!r}")
    if not (math.isfinite(time_limit) and time_limit > 0):
        raise InvalidParameterError(f"time_limit must be finite and > 0, got {time_limit}")
    return float(time_limit)


def _check_seed(seed: int) -> int:
    check_int("seed", seed, 0, numpy=True)
    return int(seed)


def _check_scale(instance: Instance, specs: list[registry.MethodSpec]) -> None:
    """Refuse, before anything runs, a method that needs the dense matrix on an instance above the limit."""
    if instance.dense:
        return
    for spec in specs:
        if not spec.scalable:
            from .instance import DENSE_LIMIT

            scalable = ", ".join(sorted(n for n, s in registry.all_specs().items() if s.scalable))
            raise InstanceTooLargeError(
                f"method {spec.name!r} needs the dense distance matrix, which {instance.name} "
                f"({instance.num_locations:,} locations) is too large for (DENSE_LIMIT = {DENSE_LIMIT:,}); "
                f"methods that scale: {scalable}"
            )


def _checked(instance: Instance, method: str, out: Outcome) -> tuple[Solution | None, Any, Status, float | None]:
    """Verify one backend outcome; returns (solution, evaluation, status, bound)."""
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


def _refine_after(
    instance: Instance,
    run_refine: Any,
    solution: Solution | None,
    ev: Any,
    status: Status,
    bound: float | None,
    stats: dict[str, Any],
    time_limit: float | None,
    seed: int,
) -> tuple[Solution, Any, Status]:
    """``solve(refine=True)``: the method's solution through ``refine`` within ``time_limit``, checked again;
    its stats go to ``stats["refine"]``. Returns ``(solution, evaluation, status)``."""
    if solution is None:
        solution = Solution.empty(instance.num_agents)
    ref = run_refine(instance, time_limit=time_limit, seed=seed, initial=solution)
    solution, ev2, _, _ = _checked(instance, "refine", ref)
    stats["refine"] = dict(ref.stats)
    if ev is not None and ev2 is not None and ev2.reward < ev.reward - CLAIM_TOL * max(1.0, ev.reward):
        raise SolverError(f"refine lowered the reward from {ev.reward:.10g} to {ev2.reward:.10g}")
    if status is Status.NO_SOLUTION:
        status = Status.FEASIBLE
    if bound is not None and ev2 is not None and meets(ev2.reward, bound):
        status = Status.OPTIMAL
    return solution, ev2, status


def solve(
    instance: Instance | str | os.PathLike[str],
    method: str = "greedy",
    *,
    time_limit: float | None = None,
    seed: int = 0,
    refine: bool = False,
    **params: Any,
) -> Result:
    """Solve ``instance`` with a registered ``method`` and return a checked :class:`Result`.

    Parameters
    ----------
    instance:
        An :class:`Instance`, or the path of an instance file (read with :func:`mssbcr.read_instance`).
    method:
        A name from :func:`mssbcr.methods`.
    time_limit:
        Wall-clock seconds for the whole call (model building included); ``None`` lets the method decide.
    seed:
        The one seed from which every random generator of the method derives.
    refine:
        Pass the method's solution through the ``refine`` local search (within the remaining time).
    params:
        Method-specific keyword parameters (see the method's documentation); unknown ones are an error.

    The method's warm-up (:meth:`MethodSpec.warm_up <mssbcr.registry.MethodSpec.warm_up>`: numba compilation,
    weights) runs once per process before the clock starts; its seconds are in ``stats["warmup_s"]`` of the
    call that ran it, never in ``runtime`` or the time limit.

    Every solution is re-evaluated with :func:`mssbcr.evaluate`: an infeasible solution, a claimed reward the
    checker does not reproduce, a bound below the solution, or OPTIMAL without a matching bound raise
    :class:`~mssbcr.exceptions.SolverError`.
    """
    if not isinstance(instance, Instance):
        if not isinstance(instance, str | os.PathLike):
            raise InvalidParameterError(f"instance must be an Instance or a file path, got {instance!r:.60}")
        from .io import read_instance

        instance = read_instance(instance)
    time_limit = _check_time_limit(time_limit)
    seed = _check_seed(seed)
    if not isinstance(refine, bool):  # a truthy "no" or -1 must not switch the local search on
        raise InvalidParameterError(f"refine must be True or False, got {refine!r}")
    spec = registry.get(method)
    refining = refine and method != "refine"
    _check_scale(instance, [spec, registry.get("refine")] if refining else [spec])
    run = spec.load()
    run_refine = registry.get("refine").load() if refining else None
    # compilation and weight loading, once per process, are not the method's time: warm up before the clock
    warm = [w for w in (spec.warm_up(), registry.get("refine").warm_up() if refining else None) if w is not None]
    start = time.perf_counter()
    outcome = run(instance, time_limit=time_limit, seed=seed, **params)
    solution, ev, status, bound = _checked(instance, method, outcome)
    stats = dict(outcome.stats)
    if warm:
        stats["warmup_s"] = round(sum(warm), 6)  # spent before the clock started, not in the runtime
    incumbents = [(float(t), float(v)) for t, v in outcome.incumbents]
    name = method
    if run_refine is not None:
        remaining = None if time_limit is None else max(time_limit - (time.perf_counter() - start), 1e-3)
        solution, ev, status = _refine_after(instance, run_refine, solution, ev, status, bound, stats, remaining, seed)
        name = f"{method}+refine"
    runtime = time.perf_counter() - start
    return Result(
        instance=instance.name,
        method=name,
        seed=seed,
        status=status,
        solution=solution,
        evaluation=ev,
        bound=bound,
        gap=gap(ev.reward if ev else 0.0, bound),
        runtime=runtime,
        num_nodes=instance.num_nodes,
        num_agents=instance.num_agents,
        stats=stats,
        incumbents=tuple(incumbents),
        params={k: v for k, v in params.items() if k != "initial"},
    )


__all__ = ["OPTIMALITY_TOL", "solve"]
