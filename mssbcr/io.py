"""Files: instance and solution JSON (versioned), classic TOP benchmark readers, the results CSV.

Formats (also specified in the README):

- instance: ``{"format": "mssbcr.instance.v1", "name": str, "depots": [[x, y], ...], "nodes": [[x, y], ...],
  "rewards": [r, ...], "agents": [{"start": int, "end": int, "budget": float}, ...],
  "distances": null | [[...], ...]}``
- solution: ``{"format": "mssbcr.solution.v1", "instance": str, "tours": [[node, ...], ...]}``

A field outside these (a misspelt ``"distance"`` or ``"ned"``) is a :class:`FormatError`: ignoring it would
silently change the instance. Numbers must be JSON numbers (``true`` or ``"3"`` is refused by
:class:`Instance`); a leading UTF-8 byte-order mark is allowed.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from .csvio import ResultsFile, ResultsWriter, read_results  # noqa: F401 (re-exported results CSV io)
from .exceptions import FormatError, InvalidInstanceError
from .instance import Instance
from .solution import Solution

INSTANCE_FORMAT = "mssbcr.instance.v1"
SOLUTION_FORMAT = "mssbcr.solution.v1"

PathLike = str | os.PathLike[str]


def instance_to_dict(instance: Instance) -> dict[str, Any]:
    """The JSON-ready dictionary of ``instance`` (format ``mssbcr.instance.v1``)."""
    return {
        "format": INSTANCE_FORMAT,
        "name": instance.name,
        "depots": instance.depots.tolist(),
        "nodes": instance.nodes.tolist(),
        "rewards": instance.rewards.tolist(),
        "agents": [{"start": a.start, "end": a.end, "budget": a.budget} for a in instance.agents],
        "distances": None if instance.distances is None else instance.distances.tolist(),
    }


def _require(data: dict[str, Any], key: str, types: type | tuple[type, ...], where: str) -> Any:
    if key not in data:
        raise FormatError(f"{where}: missing field {key!r}")
    value = data[key]
    if not isinstance(value, types):
        names = types.__name__ if isinstance(types, type) else " or ".join(t.__name__ for t in types)
        raise FormatError(f"{where}: field {key!r} must be {names}, got {type(value).__name__}")
    return value


INSTANCE_FIELDS = ("format", "name", "depots", "nodes", "rewards", "agents", "distances")
AGENT_FIELDS = ("start", "end", "budget")
SOLUTION_FIELDS = ("format", "instance", "tours")


def _reject_unknown(data: dict[str, Any], known: tuple[str, ...], where: str, what: str) -> None:
    """A misspelt optional field (``"distance"``, ``"ned"``) would silently fall back to its default."""
    unknown = [k for k in data if k not in known]
    if unknown:
        raise FormatError(
            f"{where}: unknown field {unknown[0]!r} in {what} (known fields: {', '.join(known)})"
        )


def instance_from_dict(data: Any, where: str = "instance") -> Instance:
    """Build an instance from a ``mssbcr.instance.v1`` dictionary (errors name the field)."""
    if not isinstance(data, dict):
        raise FormatError(f"{where}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt != INSTANCE_FORMAT:
        raise FormatError(f"{where}: field 'format' must be {INSTANCE_FORMAT!r}, got {fmt!r}")
    _reject_unknown(data, INSTANCE_FIELDS, where, "the instance")
    name = _require(data, "name", str, where)
    depots = _require(data, "depots", list, where)
    nodes = _require(data, "nodes", list, where)
    rewards = _require(data, "rewards", list, where)
    agents = _require(data, "agents", list, where)
    distances = data.get("distances")
    if distances is not None and not isinstance(distances, list):
        raise FormatError(f"{where}: field 'distances' must be null or a list of rows")
    starts, ends, budgets = [], [], []
    for j, a in enumerate(agents):
        if not isinstance(a, dict):
            raise FormatError(f"{where}: agents[{j}] must be an object with start, end, budget")
        _reject_unknown(a, AGENT_FIELDS, where, f"agents[{j}]")
        for key in ("start", "budget"):
            if key not in a:
                raise FormatError(f"{where}: agents[{j}] is missing field {key!r}")
        for key in ("start", "end", "budget"):
            v = a.get(key)
            if v is not None and (isinstance(v, bool) or not isinstance(v, int | float)):
                raise FormatError(f"{where}: agents[{j}].{key} must be a number, got {v!r}")
        starts.append(a["start"])
        ends.append(a.get("end", a["start"]))
        b = a["budget"]
        budgets.append(b)
    try:
        return Instance(
            depots=depots if depots else [],
            nodes=nodes if nodes else [],
            rewards=rewards,
            budgets=budgets,
            starts=starts,
            ends=ends,
            distances=distances,
            name=name,
        )
    except InvalidInstanceError as exc:
        raise InvalidInstanceError(f"{where}: {exc}") from None


def _load_json(path: PathLike) -> Any:
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8-sig")  # a leading byte-order mark (Windows editors) is harmless
    except FileNotFoundError:
        raise FormatError(f"{p}: no such file") from None
    except IsADirectoryError:
        raise FormatError(f"{p}: is a directory, not a file") from None
    except UnicodeDecodeError as exc:
        raise FormatError(f"{p}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None

    constants: list[_Constant] = []

    def _mark_constant(c: str) -> _Constant:
        constants.append(_Constant(c))
        return constants[-1]

    try:
        data = json.loads(text, parse_constant=_mark_constant)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{p}: malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    if constants:
        where, c = ("", str(data)) if isinstance(data, _Constant) else _find_constant(data)
        what = f"field {where}" if where else "the top-level value"
        raise FormatError(f"{p}: {what} is {c}, which is not allowed in mssbcr files (use finite numbers)")
    return data


class _Constant(str):
    """Placeholder for a NaN / Infinity / -Infinity literal, so the error can name its field."""


def _find_constant(obj: Any, where: str = "") -> tuple[str, str]:
    """``(path, literal)`` of the first :class:`_Constant` in parsed JSON, e.g. ``('rewards[0]', 'NaN')``."""
    items = obj.items() if isinstance(obj, dict) else enumerate(obj) if isinstance(obj, list) else ()
    for key, value in items:
        path = f"{where}[{key}]" if isinstance(key, int) else (f"{where}.{key}" if where else str(key))
        if isinstance(value, _Constant):
            return path, str(value)
        if isinstance(value, dict | list):
            found = _find_constant(value, path)
            if found[0]:
                return found
    return "", ""


def read_instance(path: PathLike) -> Instance:
    """Read an instance file: ``mssbcr.instance.v1`` JSON, or a Chao TOP / multi-source TOP text file."""
    p = Path(path)
    if p.suffix.lower() == ".txt":
        from .top import read_top

        return read_top(p)
    return instance_from_dict(_load_json(p), where=str(p))


def write_instance(instance: Instance, path: PathLike) -> Path:
    """Write ``instance`` as ``mssbcr.instance.v1`` JSON (floats round-trip exactly)."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(instance_to_dict(instance)) + "\n", encoding="utf-8")
    return p


def solution_to_dict(solution: Solution, instance_name: str) -> dict[str, Any]:
    return {"format": SOLUTION_FORMAT, "instance": instance_name, "tours": [list(t) for t in solution.tours]}


def solution_from_dict(data: Any, where: str = "solution") -> tuple[Solution, str]:
    """``(solution, instance name)`` from a ``mssbcr.solution.v1`` dictionary."""
    if not isinstance(data, dict):
        raise FormatError(f"{where}: expected a JSON object, got {type(data).__name__}")
    fmt = data.get("format")
    if fmt != SOLUTION_FORMAT:
        raise FormatError(f"{where}: field 'format' must be {SOLUTION_FORMAT!r}, got {fmt!r}")
    _reject_unknown(data, SOLUTION_FIELDS, where, "the solution")
    name = _require(data, "instance", str, where)
    tours = _require(data, "tours", list, where)
    for j, t in enumerate(tours):
        if not isinstance(t, list):
            raise FormatError(f"{where}: tours[{j}] must be a list of node indices")
        for k, v in enumerate(t):
            if isinstance(v, bool) or not isinstance(v, int):
                raise FormatError(f"{where}: tours[{j}][{k}] must be an integer node index, got {v!r}")
    return Solution(tours), name


def read_solution(path: PathLike) -> Solution:
    """Read a ``mssbcr.solution.v1`` file."""
    return solution_from_dict(_load_json(path), where=str(path))[0]


def write_solution(solution: Solution, path: PathLike, instance_name: str = "") -> Path:
    """Write ``solution`` as ``mssbcr.solution.v1`` JSON."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(solution_to_dict(solution, instance_name)) + "\n", encoding="utf-8")
    return p


__all__ = [
    "INSTANCE_FORMAT",
    "SOLUTION_FORMAT",
    "instance_from_dict",
    "instance_to_dict",
    "read_instance",
    "read_solution",
    "solution_from_dict",
    "solution_to_dict",
    "write_instance",
    "write_solution",
]
