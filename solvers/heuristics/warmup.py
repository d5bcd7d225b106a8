"""Warm-ups of the heuristics (``MethodSpec.warmup``): compile, or load from numba's on-disk cache, every
specialisation a backend's first call would otherwise compile inside its time limit.

Each warm-up runs the backend itself, without a time limit, on a tiny instance built the way every instance
is (read-only float64 distances, read-only int64 depot indices): the compiled functions it reaches get the
argument types of a real call, and a function numba compiles is compiled whole, whichever branch a tiny
instance takes. ``mssbcr.solve`` runs each once per process, before its clock starts.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from mssbcr import InvalidParameterError, Solution
from solvers.routing.warmup import tiny_instance


def insertion(params: Mapping[str, Any] | None = None, instance: Any = None) -> None:
    """``insertion``: for a call's ``params`` and ``instance``, the one search it takes (dense, or granular by
    the backend's rule: ``granular=True``, or an instance without a dense matrix); without them, both searches
    (the ratio is a value the compiled code reads, not a specialisation). The granular search costs most of
    a cold warm-up (60 of 85 s on a loaded 2-core machine), and a ⟨5,50⟩ call never reaches it."""
    from .insertion import InsertionParams, run

    inst = tiny_instance()
    if params is None:
        run(inst, time_limit=None, seed=0)
        run(inst, time_limit=None, seed=0, granular=True)
        return
    try:
        p = InsertionParams.from_kwargs(**params)
    except InvalidParameterError:
        return  # the call itself reports it
    granular = bool(p.granular or (p.granular is None and instance is not None and not instance.dense))
    run(inst, time_limit=None, seed=0, **{**params, "granular": granular})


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
    """``refine`` from empty tours and from a solution (which reads its tours' lengths), and the dense
    ``insertion``, whose greedy fill it uses (``refine`` needs a dense matrix: never the granular search)."""
    from .refine import run

    insertion({}, None)
    inst = tiny_instance()
    run(inst, time_limit=None, seed=0)
    run(inst, time_limit=None, seed=0, initial=Solution([[0, 1], [2]]))
