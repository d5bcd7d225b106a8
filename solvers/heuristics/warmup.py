"""Warm-ups of the heuristics (``MethodSpec.warmup``): compile, or load from numba's on-disk cache, every
specialisation a backend's first call would otherwise compile inside its time limit.

Each warm-up runs the backend itself, without a time limit, on a tiny instance built the way every instance
is (read-only float64 distances, read-only int64 depot indices): the compiled functions it reaches get the
argument types of a real call, and a function numba compiles is compiled whole, whichever branch a tiny
instance takes. ``mssbcr.solve`` runs each once per process, before its clock starts.
"""

from __future__ import annotations

from mssbcr import Solution
from solvers.routing.warmup import tiny_instance


def insertion() -> None:
    from .insertion import run

    inst = tiny_instance()
    for ratio in ("reward_per_length", "reward"):
        run(inst, time_limit=None, seed=0, ratio=ratio)
        run(inst, time_limit=None, seed=0, ratio=ratio, granular=True)


def city() -> None:
    """``city`` (its construction is the granular ``insertion``, compiled with it)."""
    from .city import run

    inst = tiny_instance()
    run(inst, time_limit=None, seed=0, iterations=20)
    insertion()


def greedy() -> None:
    from .greedy import run

    run(tiny_instance(), time_limit=None, seed=0)


def el() -> None:
    from .el import run

    for variant in ("eamc", "pomc"):
        run(tiny_instance(), time_limit=None, seed=0, variant=variant, iterations=20)


def refine() -> None:
    """``refine`` from empty tours and from a solution (which reads its tours' lengths), and ``insertion``,
    whose greedy fill it uses."""
    from .refine import run

    insertion()
    inst = tiny_instance()
    run(inst, time_limit=None, seed=0)
    run(inst, time_limit=None, seed=0, initial=Solution([[0, 1], [2]]))
