"""The exact methods ``cpsat``, ``milp`` and ``bnp`` as declared pipelines.

Each is its warm start, then its solver:

1. ``insertion`` for 10% of the time left, at most 5 s (skipped with ``warm_start=False`` or without nodes);
2. ``refine`` from the best so far (the user's ``initial`` included) for 5% of the time left, at most 2 s;
3. the solver itself (``solvers.exact.<name>:run``, the *core*), with the call's parameters and ``initial=``
   the best so far.

``bnp``'s core also gets two hooks, methods it calls while it runs: ``improve`` (``pyvrp`` from the incumbent
after a root that leaves a gap, for min(10 s, 5% of the time left)) and ``hand_over`` (the ``milp`` pipeline for
the rest of the time, when the tree is slow on a small graph; ``solvers/exact/FORMULATION.md``). A core called
directly runs neither the warm start nor the hooks.

The pipelines' outcome carries the core's statistics at the top of ``stats`` (as a direct call of the core
would), with ``pipeline`` (its name and stages) and the warm-start stages' own statistics beside them.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, registry
from mssbcr.compose import Hook, Pipeline, Progress, Stage
from mssbcr.params import make_params
from mssbcr.registry import MethodSpec

#: The warm start's shares of the time left (and caps, seconds): ``insertion``, then ``refine``.
INSERTION_SHARE, INSERTION_CAP = 0.1, 5.0
REFINE_SHARE, REFINE_CAP = 0.05, 2.0
#: A warm-start stage with less time than this is skipped.
MIN_STAGE_SECONDS = 0.01
#: ``bnp``'s PyVRP hook: its share of the time left when the root leaves a gap, and its cap.
IMPROVE_SHARE, IMPROVE_CAP = 0.05, 10.0


def _warm_start(progress: Progress) -> bool:
    """The call's ``warm_start`` (default true; anything but a boolean is left to the core to refuse)."""
    value = progress.params.get("warm_start", True)
    return isinstance(value, bool | np.bool_) and bool(value)


def _insertion_wanted(progress: Progress) -> bool:
    return (
        _warm_start(progress)
        and progress.instance.num_nodes > 0
        and _seconds(progress.deadline, INSERTION_SHARE, INSERTION_CAP) > MIN_STAGE_SECONDS
    )


def _refine_wanted(progress: Progress) -> bool:
    return (
        _warm_start(progress)
        and progress.best is not None
        and _seconds(progress.deadline, REFINE_SHARE, REFINE_CAP) > MIN_STAGE_SECONDS
    )


def _seconds(deadline: Deadline, share: float, cap: float) -> float:
    seconds = deadline.share(share, cap).seconds
    return cap if seconds is None else seconds


def _core(name: str, requires: tuple[str, ...]) -> MethodSpec:
    """The solver of pipeline ``name`` (not a public method of its own)."""
    return MethodSpec(
        name=name,
        target=f"solvers.exact.{name}:run",
        description=f"the {name} solver alone",
        requires=requires,
        extra="exact",
        exact=True,
        anytime=True,
        accepts_initial=True,
    )


def _stages(core: MethodSpec, hooks: tuple[Hook, ...] = ()) -> tuple[Stage, ...]:
    return (
        Stage("insertion", share=INSERTION_SHARE, cap=INSERTION_CAP, warm=False, when=_insertion_wanted, optional=True),
        Stage("refine", share=REFINE_SHARE, cap=REFINE_CAP, when=_refine_wanted, optional=True),
        Stage(core, main=True, hooks=hooks),
    )


@dataclass(frozen=True)
class ExactPipeline:
    """A declared pipeline whose last stage is an exact solver: the call's parameters are checked against the
    solver's before any stage runs (one clear error, no time spent), and the solver's statistics come first."""

    pipeline: Pipeline
    core: str
    params: str  # "module:class" of the core's parameters

    def __call__(
        self, instance: Instance, *, time_limit: float | Deadline | None = None, seed: int = 0, **params: Any
    ) -> Outcome:
        own = {k: v for k, v in params.items() if k not in ("improve", "hand_over")}
        module, _, name = self.params.partition(":")
        make_params(getattr(importlib.import_module(module), name), self.core, own)
        out = self.pipeline(instance, time_limit=time_limit, seed=seed, **params)
        stats = dict(out.stats)
        core = stats.pop(self.core, None)
        if isinstance(core, dict):
            stats = {**core, **stats}
        return replace(out, stats=stats)


CPSAT_CORE = _core("cpsat", ("ortools",))
MILP_CORE = _core("milp", ("cvxpy", "highspy"))
BNP_CORE = _core("bnp", ("highspy", "numba"))

CPSAT = ExactPipeline(Pipeline("cpsat", _stages(CPSAT_CORE)), "cpsat", "solvers.exact.cpsat:CpsatParams")
MILP = ExactPipeline(Pipeline("milp", _stages(MILP_CORE)), "milp", "solvers.exact.milp:MilpParams")
BNP = ExactPipeline(
    Pipeline(
        "bnp",
        _stages(
            BNP_CORE,
            (
                Hook("improve", "pyvrp", share=IMPROVE_SHARE, cap=IMPROVE_CAP),
                Hook("hand_over", "milp", share=1.0, min_seconds=0.1),
            ),
        ),
    ),
    "bnp",
    "solvers.exact.bnp:BnpParams",
)


# --------------------------------------------------------------------------------------------- warm-ups


def _warm(*names: str) -> None:
    """Warm up the registered methods ``names`` that are installed (each once per process)."""
    specs = registry.all_specs()
    for name in names:
        spec = specs.get(name)
        if spec is not None and spec.available:
            spec.warm_up()


def warm_up_cpsat() -> None:
    """The ``cpsat`` pipeline's warm-up: its warm-start stages, then the solver (OR-Tools' import)."""
    from solvers.exact.warmup import cpsat

    _warm("insertion", "refine")
    cpsat()


def warm_up_milp() -> None:
    """The ``milp`` pipeline's warm-up: its warm-start stages, then the solver (cvxpy's and HiGHS's imports)."""
    from solvers.exact.warmup import milp

    _warm("insertion", "refine")
    milp()


def warm_up_bnp() -> None:
    """The ``bnp`` pipeline's warm-up: its warm-start stages and its hand-over (``milp``), then the solver's
    pricing kernels. ``pyvrp`` is not warmed: it runs only after a root that leaves a gap."""
    from solvers.exact.bnp import warm_up

    _warm("insertion", "refine", "milp")
    warm_up()


__all__ = [
    "BNP",
    "BNP_CORE",
    "CPSAT",
    "CPSAT_CORE",
    "MILP",
    "MILP_CORE",
    "ExactPipeline",
    "warm_up_bnp",
    "warm_up_cpsat",
    "warm_up_milp",
]
