"""The ``grip`` core's warm-up for one call (:func:`solvers.compose.grip.warm_up` runs it outside search
mode): what the call's parameters reach, before its clock starts.

The core runs on the tiny warm-up instance with those parameters, its counts cut to the smallest that reach
the same code: the default one pass loads the weights into the numpy forward (no torch import, see
:mod:`solvers.grip.numpy_forward`) and compiles, or loads from numba's cache, the rollouts; ``samples`` also
imports torch.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from mssbcr import InvalidParameterError
from solvers.routing.warmup import tiny_instance

#: The warm-up cuts these counts of a call to the smallest that reach the same code (a call with
#: ``samples=1024`` is warmed by two samples on the tiny instance).
SMALLEST = {"samples": 2, "rescore": 1, "refine_top": 1}

#: The (cut) parameters warmed up in this process.
_WARMED: set[str] = set()


def _cut(params: Mapping[str, Any]) -> dict[str, Any]:
    return {k: min(v, SMALLEST[k]) if k in SMALLEST and type(v) is int else v for k, v in params.items()}


def _weights(params: Mapping[str, Any]) -> None:
    """Load the weights of a greedy one pass on the CPU (the numpy forward's, cached per process) before the
    clock, as the first warm-up did; other calls' weights load with their first warm-up."""
    if params.get("samples") or params.get("device", "auto") not in ("auto", "cpu"):
        return
    from .checkpoint import NUMPY, load_policy
    from .numpy_forward import serves

    try:
        checkpoint = params.get("checkpoint")
        if serves(checkpoint, "cpu", 0):
            load_policy(checkpoint, NUMPY)
    except (InvalidParameterError, TypeError, ValueError, OSError):
        return  # no weights, or bad parameters: the call itself reports them


def grip(params: Mapping[str, Any], instance: Any = None) -> None:
    """The core's warm-up for a call's ``params`` (not search mode; ``instance``: unused, GRIP's kernels do
    not depend on it)."""
    from .inference import run

    cut = _cut(params)
    key = repr(sorted(cut.items(), key=lambda kv: kv[0]))
    if key in _WARMED:
        _weights(params)  # compiled already; the weights (cached per process) may have been dropped since
        return
    try:
        run(tiny_instance(), time_limit=None, seed=0, **cut)
    except InvalidParameterError:
        return  # bad parameters, or no weights: the call itself reports it
    _WARMED.add(key)
