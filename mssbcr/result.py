"""Results are records: one per (instance, method, seed), printable and writable as a CSV row."""

from __future__ import annotations

import json
import math
import numbers
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .exceptions import shown
from .solution import Evaluation, Solution
from .status import Status

#: Columns of :meth:`Result.to_record`, the first columns of the results CSV (see :mod:`mssbcr.csvio`).
RECORD_FIELDS = (
    "instance",
    "method",
    "seed",
    "status",
    "reward",
    "length",
    "rpcb",
    "vlp",
    "feasible",
    "bound",
    "gap",
    "time_s",
    "num_nodes",
    "num_agents",
    "num_visited",
    "error",
    "params",
    "stats",
)

#: Containers nested deeper than this in a method's statistics are written as their short text.
_MAX_DEPTH = 16


def json_safe(value: Any, _depth: int = 0) -> Any:
    """``value`` as plain JSON data, for the ``stats`` column.

    ``None``, ``bool``, ``int``, ``str`` and finite floats stay as they are (numpy scalars become the Python
    ones, ``numpy.bool_`` a ``bool``); a non-finite float becomes the text ``"inf"``, ``"-inf"`` or ``"nan"``
    (JSON has no such numbers); mappings become objects with string keys, sequences and arrays lists (a set
    sorted by its entries' text); anything else its ``str`` (a :class:`~mssbcr.Status` its value).
    """
    if value is None or isinstance(value, bool):
        return value
    if isinstance(value, str):
        return str(value)
    if isinstance(value, np.bool_):
        return bool(value)
    if isinstance(value, numbers.Integral):
        return int(value)
    if isinstance(value, numbers.Real):
        x = float(value)
        return x if math.isfinite(x) else ("nan" if math.isnan(x) else ("inf" if x > 0 else "-inf"))
    if _depth >= _MAX_DEPTH:
        return shown(value)
    if isinstance(value, Mapping):
        return {str(k): json_safe(v, _depth + 1) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        value = value.tolist()
    if isinstance(value, list | tuple):
        return [json_safe(v, _depth + 1) for v in value]
    if isinstance(value, set | frozenset):
        return sorted((json_safe(v, _depth + 1) for v in value), key=str)
    if isinstance(value, np.generic):
        return json_safe(value.item(), _depth + 1)
    return str(value)


def stats_text(stats: Mapping[str, Any] | None) -> str:
    """The ``stats`` cell of a run: the method's statistics (:attr:`Result.stats`) as one line of JSON with
    sorted keys (see :func:`json_safe`), ``""`` for none."""
    if not stats:
        return ""
    return json.dumps(json_safe(stats), sort_keys=True, separators=(",", ":"), allow_nan=False)


@dataclass(frozen=True)
class Result:
    """The checked outcome of :func:`mssbcr.solve`.

    ``evaluation`` is always the checker's (:func:`mssbcr.evaluate`), never the backend's own numbers.
    ``gap`` is :func:`mssbcr.metrics.gap` of the reward against ``bound``. ``incumbents`` holds
    ``(seconds, reward)`` pairs for anytime methods. ``runtime`` is the wall-clock seconds of the solve (the
    method and the checks); the method's once-per-process warm-up (compilation, weights) runs before that clock
    starts and is reported as ``stats["warmup_s"]`` by the call that ran it.
    """

    instance: str
    method: str
    seed: int
    status: Status
    solution: Solution | None
    evaluation: Evaluation | None
    bound: float | None
    gap: float | None
    runtime: float
    num_nodes: int
    num_agents: int
    stats: dict[str, Any] = field(default_factory=dict)
    incumbents: tuple[tuple[float, float], ...] = ()
    params: dict[str, Any] = field(default_factory=dict)

    @property
    def reward(self) -> float:
        """Total reward (0 when there is no solution)."""
        return self.evaluation.reward if self.evaluation else 0.0

    @property
    def feasible(self) -> bool:
        return bool(self.evaluation and self.evaluation.feasible)

    def summary(self) -> str:
        head = f"{self.method} on {self.instance} (seed {self.seed}): {self.status}, {self.runtime:.3f} s"
        lines = [head]
        if self.evaluation is not None:
            lines.append(self.evaluation.summary())
        if self.bound is not None:
            lines.append(f"bound {self.bound:.6g}  gap {100 * (self.gap or 0.0):.4f}%")
        return "\n".join(lines)

    def to_record(self) -> dict[str, Any]:
        """One flat row for the results CSV (keys: :data:`RECORD_FIELDS`)."""
        ev = self.evaluation
        return {
            "instance": self.instance,
            "method": self.method,
            "seed": self.seed,
            "status": str(self.status),
            "reward": ev.reward if ev else "",
            "length": ev.length if ev else "",
            "rpcb": ev.rpcb if ev else "",
            "vlp": ev.vlp if ev else "",
            "feasible": ev.feasible if ev else "",
            "bound": "" if self.bound is None else self.bound,
            "gap": "" if self.gap is None else self.gap,
            "time_s": round(self.runtime, 6),
            "num_nodes": self.num_nodes,
            "num_agents": self.num_agents,
            "num_visited": ev.num_visited if ev else "",
            "error": "",
            "params": json.dumps(self.params, sort_keys=True, default=str) if self.params else "",
            "stats": stats_text(self.stats),
        }
