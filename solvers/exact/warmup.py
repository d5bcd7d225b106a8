"""Warm-ups of the exact backends (``MethodSpec.warmup``): what their first call would otherwise spend inside
its time limit — importing OR-Tools / cvxpy / HiGHS (seconds each on a loaded machine); the warm start's stages
are warmed by the pipelines' warm-ups (:mod:`solvers.compose.exact`). Each runs the backend itself, without a
time limit, on the heuristics' tiny warm-up instance; ``mssbcr.solve`` runs it once per process before its clock starts.
"""

from __future__ import annotations


def _tiny():
    from solvers.routing.warmup import tiny_instance

    return tiny_instance()


def cpsat() -> None:
    from .cpsat import run

    run(_tiny(), time_limit=None, seed=0)


def milp() -> None:
    from .milp import run

    run(_tiny(), time_limit=None, seed=0)
