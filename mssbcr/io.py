"""Files: instance and solution JSON (versioned), classic TOP benchmark readers, the results CSV.

Formats (also specified in the README):

- instance: ``{"format": "mssbcr.instance.v1", "name": str, "depots": [[x, y], ...], "nodes": [[x, y], ...],
  "rewards": [r, ...], "agents": [{"start": int, "end": int, "budget": float}, ...],
  "distances": null | [[...], ...]}``
- solution: ``{"format": "mssbcr.solution.v1", "instance": str, "tours": [[node, ...], ...]}``

A field outside these (a misspelt ``"distance"`` or ``"ned"``) is a :class:`FormatError`: ignoring it would
silently change the instance. Numbers must be JSON numbers (``true`` or ``"3"`` is refused by
:class:`Instance`); a leading UTF-8 byte-order mark is allowed.

Hostile files are one :class:`FormatError` (or :class:`InvalidInstanceError`) sentence naming the file and the
field, never a RecursionError, OverflowError or digit-limit ValueError: lists nested past what the JSON parser
can hold (``field nodes[0][0]... is nested too deeply``), an integer literal of more than 4300 digits
(``field rewards[3] is an integer of 5001 digits``) or beyond the largest float, NaN/Infinity, binary or
unreadable files.
"""

from __future__ import annotations

import json
import os
import re
import warnings
from pathlib import Path
from typing import Any

from .csvio import ResultsFile, ResultsWriter, read_results  # noqa: F401 (re-exported results CSV io)
from .exceptions import FormatError, InvalidInstanceError, file_errors, shown
from .instance import Instance, InstanceWarning
from .solution import Solution

INSTANCE_FORMAT = "mssbcr.instance.v1"
SOLUTION_FORMAT = "mssbcr.solution.v1"

PathLike = str | os.PathLike[str]


def instance_to_dict(instance: Instance) -> dict[str, Any]:
    """The JSON-ready dictionary of ``instance`` (format ``mssbcr.instance.v1``).

    An instance on a street network (``instance.network``, built by ``Instance.from_graph`` above
    ``DENSE_LIMIT`` locations) has no JSON form yet: it is refused rather than written as a Euclidean one.
    """
    if instance.network is not None:
        raise FormatError(
            f"{instance.name} is built on a street network ({instance.num_locations:,} locations), which "
            "mssbcr.instance.v1 files cannot hold; keep the graph and build it again with Instance.from_graph"
        )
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
        raise FormatError(f"{where}: unknown field {unknown[0]!r} in {what} (known fields: {', '.join(known)})")


def _check_object(data: Any, where: str, fmt: str, fields: Any, what: str) -> None:
    """``data`` is a JSON object of format ``fmt`` with no field outside ``fields`` (``what`` names it)."""
    if not isinstance(data, dict):
        raise FormatError(f"{where}: expected a JSON object, got {type(data).__name__}")
    got = data.get("format")
    if got != fmt:
        raise FormatError(f"{where}: field 'format' must be {fmt!r}, got {got!r}")
    _reject_unknown(data, fields, where, what)


def instance_from_dict(data: Any, where: str = "instance") -> Instance:
    """Build an instance from a ``mssbcr.instance.v1`` dictionary (errors name the field)."""
    _check_object(data, where, INSTANCE_FORMAT, INSTANCE_FIELDS, "the instance")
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
                raise FormatError(f"{where}: agents[{j}].{key} must be a number, got {shown(v)}")
        starts.append(a["start"])
        ends.append(a.get("end", a["start"]))
        b = a["budget"]
        budgets.append(b)
    try:
        fields: dict[str, Any] = {
            "depots": depots if depots else [],
            "nodes": nodes if nodes else [],
            "rewards": rewards,
            "budgets": budgets,
            "starts": starts,
            "ends": ends,
            "distances": distances,
            "name": name,
        }  # lists: Instance validates and converts
        return Instance(**fields)
    except InvalidInstanceError as exc:
        raise InvalidInstanceError(f"{where}: {exc}") from None


def _read_text(p: Path) -> str:
    """The text of ``p``; every reason it cannot be read is a :class:`FormatError` naming the file."""
    with file_errors(p):
        return p.read_text(encoding="utf-8-sig")  # a leading byte-order mark (Windows editors) is harmless


def _path(path: Any) -> Path:
    try:
        return Path(path)
    except TypeError:
        raise FormatError(f"path must be a file name (str or os.PathLike), got {shown(path)}") from None


#: Nesting beyond this many levels of ``[`` and ``{`` is reported by :func:`_too_deep` (the formats need 3).
MAX_DEPTH = 100


def _load_json(path: PathLike) -> Any:
    p = _path(path)
    text = _read_text(p)
    constants: list[_Constant] = []

    def _mark_constant(c: str) -> _Constant:
        constants.append(_Constant(c))
        return constants[-1]

    def _mark_huge(digits: str) -> int | _Constant:
        if len(digits) <= 400:  # beyond 309 digits no float holds it; Instance names those
            return int(digits)
        constants.append(_Constant(digits, huge=True))
        return constants[-1]

    try:
        try:
            data = json.loads(text, parse_constant=_mark_constant)
        except json.JSONDecodeError:
            raise
        except ValueError:  # an integer literal beyond Python's 4300-digit str-to-int limit: name its field
            constants.clear()
            data = json.loads(text, parse_constant=_mark_constant, parse_int=_mark_huge)
    except json.JSONDecodeError as exc:
        raise FormatError(f"{p}: malformed JSON at line {exc.lineno}, column {exc.colno}: {exc.msg}") from None
    except RecursionError:
        raise _nested_too_deeply(p, text) from None
    if constants:
        where, c = ("", data) if isinstance(data, _Constant) else _find_constant(data)
        what = f"field {where}" if where else "the top-level value"
        if c.huge:
            raise FormatError(f"{p}: {what} is an integer of {len(c.lstrip('-'))} digits, too large for a number")
        raise FormatError(f"{p}: {what} is {c}, which is not allowed in mssbcr files (use finite numbers)")
    return data


class _Constant(str):
    """Placeholder for a NaN / Infinity / -Infinity literal (or, ``huge``, an integer of too many digits),
    so the error can name its field."""

    huge: bool

    def __new__(cls, text: str, huge: bool = False) -> _Constant:
        self = super().__new__(cls, text)
        self.huge = huge
        return self


def _find_constant(obj: Any) -> tuple[str, _Constant]:
    """``(path, literal)`` of the first :class:`_Constant` in parsed JSON, e.g. ``('rewards[0]', 'NaN')``.

    Iterative (a file may nest as deeply as the JSON parser allows); the caller knows there is one.
    """
    stack: list[tuple[str, Any]] = [("", obj)]
    while stack:
        where, value = stack.pop()
        if isinstance(value, _Constant):
            return where, value
        items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
        children = []
        for key, v in items:
            if isinstance(v, dict | list | _Constant):
                path = f"{where}[{key}]" if isinstance(key, int) else (f"{where}.{key}" if where else str(key))
                children.append((path, v))
        stack.extend(reversed(children))  # depth-first, in file order
    return "", _Constant("")


_TOKEN = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{},:]')


def _too_deep(text: str, limit: int = MAX_DEPTH, shown_levels: int = 3) -> str | None:
    """Where ``text`` first nests more than ``limit`` levels deep: the path of that value, cut after
    ``shown_levels`` steps (``nodes[0][0]...``), '' for the top-level value, None if it does not.

    A scan of the brackets (strings skipped), for files the JSON parser refused with a RecursionError.
    """
    frames: list[list[Any]] = []  # per open container: [kind, path steps, index or key, expecting a key]
    for m in _TOKEN.finditer(text):
        tok = m.group()
        top = frames[-1] if frames else None
        if tok in "[{":
            steps: list[str] = []
            if top is not None:
                steps = [*top[1], f"[{top[2]}]" if top[0] == "[" else str(top[2])]
            frames.append([tok, steps, 0 if tok == "[" else "", tok == "{"])
            if len(frames) > limit:
                if not steps or steps[0].startswith("["):
                    return ""
                head = steps[0] + "".join(st if st.startswith("[") else f".{st}" for st in steps[1:shown_levels])
                return head + ("..." if len(steps) > shown_levels else "")
        elif tok in "]}":
            if frames:
                frames.pop()
        elif top is None:
            continue
        elif tok == ",":
            if top[0] == "[":
                top[2] += 1
            else:
                top[3] = True
        elif tok == ":":
            top[3] = False
        elif top[0] == "{" and top[3]:  # a string in key position
            try:
                top[2] = json.loads(tok)
            except ValueError:
                top[2] = tok[1:-1]
    return None


def _nested_too_deeply(p: Path, text: str) -> FormatError:
    where = _too_deep(text)
    if where is None:
        return FormatError(f"{p}: nested too deeply to be read here (lists and objects inside each other)")
    what = f"field {where}" if where else "the top-level value"
    return FormatError(f"{p}: {what} is nested too deeply (more than {MAX_DEPTH} levels of lists and objects)")


def report_diagnostics(instance: Instance, stacklevel: int = 2) -> None:
    """Each of :meth:`Instance.diagnostics` as an :class:`~mssbcr.InstanceWarning` (where instances enter:
    :func:`read_instance`, :func:`mssbcr.solve`, the CLI and the batch)."""
    for message in instance.diagnostics():
        warnings.warn(message, InstanceWarning, stacklevel=stacklevel + 1)


def read_instance(path: PathLike) -> Instance:
    """Read an instance file: ``mssbcr.instance.v1`` JSON, or a Chao TOP / multi-source TOP text file.

    A JSON instance's :meth:`~Instance.diagnostics` are reported as :class:`~mssbcr.InstanceWarning`; a TOP
    file's are not (Chao's sets leave customers out of reach on purpose).
    """
    p = _path(path)
    if p.suffix.lower() == ".txt":
        from .top import read_top

        return read_top(p)
    inst = instance_from_dict(_load_json(p), where=str(p))
    report_diagnostics(inst, stacklevel=2)
    return inst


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
    _check_object(data, where, SOLUTION_FORMAT, SOLUTION_FIELDS, "the solution")
    name = _require(data, "instance", str, where)
    tours = _require(data, "tours", list, where)
    for j, t in enumerate(tours):
        if not isinstance(t, list):
            raise FormatError(f"{where}: tours[{j}] must be a list of node indices, got {shown(t)}")
        for k, v in enumerate(t):
            if isinstance(v, bool) or not isinstance(v, int):
                raise FormatError(f"{where}: tours[{j}][{k}] must be an integer node index, got {shown(v)}")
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
