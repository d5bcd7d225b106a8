"""Warm-ups of the reference backends (``MethodSpec.warmup``): import OR-Tools / PyVRP and run one tiny
search, so that a first time-limited call spends its limit searching, not importing."""

from __future__ import annotations


def ortools() -> None:
    from solvers.routing.warmup import tiny_instance

    from .ortools_routing import run

    run(tiny_instance(), time_limit=None, seed=0, solution_limit=1)


def pyvrp() -> None:
    from solvers.routing.warmup import tiny_instance

    from .pyvrp_backend import run

    run(tiny_instance(), time_limit=None, seed=0, max_iterations=1)
