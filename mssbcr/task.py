"""One run of a batch: the :class:`Task` record, its key and CSV ``method`` text, the record of a run that
failed, and the file its solution is written to.

Solution files. With a ``solution_path`` a run writes exactly one file, named by :func:`solution_file_name`:
``<instance path, sanitised>.<method>.s<seed>.<hash>.json``, where the readable part is the instance path as
given, without its suffix, keeping Unicode letters, digits and ``._+-`` (any other run of characters becomes
one ``_``; a path too long for a name of at most 200 bytes keeps its end), and ``<hash>`` is the first 12 hex
digits of the SHA-256 of the exact ``[instance path, method, seed, time_limit, params]`` (JSON), so different
runs never share a file. Files are written atomically (:mod:`mssbcr._atomic`: a temporary file in the folder,
then ``os.replace``, which replaces a symlink planted under that name rather than following it).
"""

from __future__ import annotations

import hashlib
import json
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ._atomic import atomic_write_text
from .csvio import Key, params_text, time_limit_text
from .exceptions import InvalidParameterError
from .params import check_int

#: Keywords of :func:`mssbcr.solve` itself, which a task sets from its own fields.
_RESERVED_PARAMS = frozenset({"instance", "method", "time_limit", "seed", "refine", "initial"})


def one_line(text: str) -> str:
    """``text`` with every run of whitespace (newlines included) as one space."""
    return " ".join(text.split())


def record_method(method: str, refine: bool) -> str:
    """The ``method`` column of a run: ``method``, or ``method+refine`` (as :func:`mssbcr.solve` names it)."""
    return f"{method}+refine" if refine and method != "refine" else method


@dataclass(frozen=True)
class Task:
    """One run: an instance (carried as JSON text, so a task pickles small and needs no shared disk), a
    method, a seed and the method's options.

    Exactly one of ``instance_json`` (the instance as ``mssbcr.instance.v1`` JSON) and ``read_error`` (why
    the file could not be read) is set. ``params`` must be JSON-serialisable.
    """

    instance: str
    instance_json: str | None
    read_error: str | None
    method: str
    seed: int
    time_limit: float | None
    refine: bool
    params: dict = field(default_factory=dict)
    solution_path: str | None = None
    #: The CSV ``method`` text of this run, when one method with several parameter sets is compared (the
    #: experiment scripts' GRIP variants); ``None``: ``method`` or ``method+refine``.
    label: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.instance, str) or not self.instance:
            raise InvalidParameterError(f"Task.instance must be a non-empty string, got {self.instance!r}")
        if (self.instance_json is None) == (self.read_error is None):
            raise InvalidParameterError(
                f"Task for {self.instance!r}: exactly one of instance_json and read_error must be set"
            )
        if not isinstance(self.method, str) or not self.method:
            raise InvalidParameterError(f"Task.method must be a non-empty string, got {self.method!r}")
        check_int("Task.seed", self.seed, 0)
        tl = self.time_limit
        if tl is not None and (
            isinstance(tl, bool) or not isinstance(tl, int | float) or not (math.isfinite(tl) and tl > 0)
        ):
            raise InvalidParameterError(f"Task.time_limit must be None or finite and > 0, got {tl!r}")
        if not isinstance(self.params, dict) or not all(isinstance(k, str) for k in self.params):
            raise InvalidParameterError(f"Task.params must be a dict with string keys, got {self.params!r}")
        if self.label is not None and (not isinstance(self.label, str) or not self.label):
            raise InvalidParameterError(f"Task.label must be None or a non-empty string, got {self.label!r}")
        reserved = sorted(set(self.params) & _RESERVED_PARAMS)
        if reserved:
            raise InvalidParameterError(
                f"Task.params must not set {', '.join(map(repr, reserved))} (a solve() argument of its own)"
            )
        try:
            json.dumps(self.params)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"Task.params must be JSON-serialisable: {exc}") from None

    @property
    def key(self) -> Key:
        """``(instance, method, seed, time_limit, params)`` as written in the CSV (method ``name+refine``
        with ``refine``; ``time_limit`` and ``params`` as :func:`mssbcr.csvio.row_key` reads them back)."""
        return (self.instance, self.name, self.seed, time_limit_text(self.time_limit), params_text(self.params))

    @property
    def name(self) -> str:
        """The CSV ``method`` text: ``label`` if set, else ``method`` or ``method+refine``."""
        return self.label if self.label is not None else record_method(self.method, self.refine)


_UNSAFE_NAME = re.compile(r"[^\w.+-]+")  # \w: Unicode letters and digits, and "_"

#: The longest solution file name, in UTF-8 bytes (file systems allow 255).
MAX_NAME_BYTES = 200


def _clip(text: str, max_bytes: int) -> str:
    """``text`` cut to at most ``max_bytes`` UTF-8 bytes, at a character boundary."""
    return text.encode("utf-8")[: max(max_bytes, 0)].decode("utf-8", errors="ignore")


def solution_file_name(
    instance: str, method: str, seed: int, time_limit: float | None = None, params: dict | None = None
) -> str:
    """The file name of one run's solution (see the module docstring): readable, at most
    :data:`MAX_NAME_BYTES` bytes, and different for every ``(instance, method, seed, time_limit, params)``."""
    exact = json.dumps([instance, method, seed, time_limit_text(time_limit), params_text(params)])
    digest = hashlib.sha256(exact.encode("utf-8", errors="surrogatepass")).hexdigest()[:12]
    stem = instance[: -len(Path(instance).suffix)] if Path(instance).suffix else instance
    readable = _UNSAFE_NAME.sub("_", stem).strip("._") or "instance"
    tail = f".{_clip(_UNSAFE_NAME.sub('_', method), 40)}.s{str(seed)[:24]}.{digest}.json"
    room = MAX_NAME_BYTES - len(tail.encode("utf-8"))
    kept = readable.encode("utf-8")[-room:].decode("utf-8", errors="ignore").lstrip("._") or "instance"
    return kept + tail  # a path too long keeps its end: the file name and the folders nearest to it


def write_solution_file(text: str, path: str | Path) -> Path:
    """Write ``text`` to ``path`` atomically (:func:`mssbcr._atomic.atomic_write_text`: a temporary file in the
    same folder created with ``O_EXCL | O_NOFOLLOW``, ``fsync``-ed, moved over ``path`` with ``os.replace``,
    which replaces a symlink standing there instead of writing through it, and the folder ``fsync``-ed). The
    folder is created if missing. Raises ``OSError``."""
    return atomic_write_text(path, text)


def failure_record(
    task: Task, message: str, *, elapsed: float = 0.0, num_nodes: Any = "", num_agents: Any = ""
) -> dict[str, Any]:
    """The CSV record of a run that failed with ``message`` (no solution: the result columns are empty)."""
    return {
        "instance": task.instance,
        "method": task.name,
        "seed": task.seed,
        "status": "",
        "time_s": round(elapsed, 6),
        "num_nodes": num_nodes,
        "num_agents": num_agents,
        "error": one_line(message) or "unknown error",
        "params": params_text(task.params),
        "time_limit": time_limit_text(task.time_limit),
    }


__all__ = [
    "MAX_NAME_BYTES",
    "Task",
    "failure_record",
    "one_line",
    "record_method",
    "solution_file_name",
    "write_solution_file",
]
