"""``solve()``: run any registered method and check everything it claims."""

from __future__ import annotations

import os
import time
from typing import Any

from . import registry
from .compose import CLAIM_TOL, Pipeline, Stage, checked
from .deadline import check_time_limit
from .exceptions import InstanceTooLargeError, InvalidParameterError
from .instance import Instance
from .metrics import OPTIMALITY_TOL, gap
from .params import check_int
from .result import Result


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


def _warm_up(specs: list[registry.MethodSpec], params: dict[str, Any], instance: Instance) -> list[float]:
    """Compilation and weight loading, once per process, are not the method's time: the warm-ups' seconds, run
    before the clock. A call in its methods' light tier (small instances: nothing to compile) has none, but
    what the tier's decision itself loaded (weights) counts when it took a noticeable time (over 1 ms)."""
    own = [params if i == 0 else {} for i in range(len(specs))]
    t0 = time.perf_counter()
    if all(s.light(p, instance) for s, p in zip(specs, own, strict=True)):
        spent = time.perf_counter() - t0
        return [spent] if spent > 1e-3 else []
    return [w for w in (s.warm_up(p, instance) for s, p in zip(specs, own, strict=True)) if w is not None]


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

    The method's warm-up (:meth:`MethodSpec.warm_up <mssbcr.registry.MethodSpec.warm_up>`: numba compilation,
    weights) runs once per process before the clock starts; its seconds are in ``stats["warmup_s"]`` of the
    call that ran it, never in ``runtime`` or the time limit.

    Every solution is re-evaluated with :func:`mssbcr.evaluate`: an infeasible solution, a claimed reward the
    checker does not reproduce, a bound below the solution, or OPTIMAL without a matching bound raise
    :class:`~mssbcr.exceptions.SolverError`.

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
    """
    from .io import read_instance, report_diagnostics

    if not isinstance(instance, Instance | str | os.PathLike):
        raise InvalidParameterError(f"instance must be an Instance or a file path, got {instance!r:.60}")
    time_limit = check_time_limit(time_limit)
    seed = _check_seed(seed)
    if not isinstance(refine, bool):  # a truthy "no" or -1 must not switch the local search on
        raise InvalidParameterError(f"refine must be True or False, got {refine!r}")
    if isinstance(instance, Instance):
        report_diagnostics(instance, stacklevel=2)  # a path's are reported when it is read
    else:
        instance = read_instance(instance)
    spec = registry.get(method)
    specs = [spec, registry.get("refine")] if refine and method != "refine" else [spec]
    _check_scale(instance, specs)
    name = "+".join(s.name for s in specs)
    run = spec.load() if len(specs) == 1 else Pipeline(name, (Stage(method, warm=False, main=True), Stage("refine")))
    for s in specs[1:]:
        s.load()  # a missing extra is an error before anything runs
    warm = _warm_up(specs, params, instance)
    start = time.perf_counter()
    outcome = run(instance, time_limit=time_limit, seed=seed, **params)
    checks = checked(instance, name, outcome)
    stats = dict(outcome.stats)
    stats = {**stats.pop(method, {}), **stats} if len(specs) > 1 else stats  # the method's own at the top
    if warm:
        stats["warmup_s"] = round(sum(warm), 6)  # spent before the clock started, not in the runtime
    return _result(instance, name, seed, checks, time.perf_counter() - start, stats, outcome, params)


def _result(
    instance: Instance,
    name: str,
    seed: int,
    checks: tuple,
    runtime: float,
    stats: dict[str, Any],
    outcome: Any,
    params: dict[str, Any],
) -> Result:
    """The :class:`Result` of a checked outcome (``checks``: :func:`mssbcr.compose.checked`'s tuple)."""
    solution, ev, status, bound = checks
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
        incumbents=tuple((float(t), float(v)) for t, v in outcome.incumbents),
        params={k: v for k, v in params.items() if k != "initial"},
    )


__all__ = ["CLAIM_TOL", "OPTIMALITY_TOL", "solve"]
