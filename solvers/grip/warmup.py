"""Warm-up of ``grip`` (``MethodSpec.warmup``): what a call's parameters reach, before its clock starts.

For a call (``params``, ``instance``) the method itself runs on the tiny warm-up instance with those
parameters: the default one pass loads the weights into the numpy forward (no torch import, see
:mod:`solvers.grip.numpy_forward`) and compiles, or loads from numba's cache, the rollouts; ``samples`` also
imports torch, ``refine_top`` also compiles ``refine``. Search mode (which needs a time limit) and a warm-up
without a call warm everything any option could reach (:func:`solvers.compose.grip.warm_up`).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from mssbcr import InvalidParameterError, registry
from solvers.routing.warmup import tiny_instance

#: The warm-up cuts these counts of a call to the smallest that reach the same code (a call with
#: ``samples=1024`` is warmed by two samples on the tiny instance).
SMALLEST = {"samples": 2, "rescore": 1, "refine_top": 1}

#: The (cut) parameters warmed up in this process.
_WARMED: set[str] = set()


def _cut(params: Mapping[str, Any]) -> dict[str, Any]:
    return {k: min(v, SMALLEST[k]) if k in SMALLEST and type(v) is int else v for k, v in params.items()}


def grip(params: Mapping[str, Any] | None = None, instance: Any = None) -> None:
    """The ``grip`` warm-up for a call's ``params`` (``instance``: unused, GRIP's kernels do not depend on
    it), or of every option when ``params`` is ``None`` or asks for search mode."""
    if params is None or params.get("search") is True:
        try:
            from solvers.compose.grip import warm_up  # the pipeline's: the core's, refine's and pyvrp's
        except ImportError:  # pragma: no cover - a tree without the pipeline: the core's covers them all
            from solvers.grip.inference import warm_up
        warm_up()
        return
    cut = _cut(params)
    key = repr(sorted(cut.items(), key=lambda kv: kv[0]))
    if key in _WARMED:
        return
    try:
        registry.get("grip").load()(tiny_instance(), time_limit=None, seed=0, **cut)
    except InvalidParameterError:
        return  # bad parameters, or no weights: the call itself reports it
    _WARMED.add(key)
