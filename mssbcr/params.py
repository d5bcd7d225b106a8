"""Backend parameters: every backend keeps its options in a small frozen dataclass validated in
``__post_init__``; this module builds one from keywords or from a TOML file, with errors that name the
parameter, and holds the validators every such check uses (:func:`check_int`, :func:`check_bool`,
:func:`check_positive`, :func:`check_choice`): each raises :class:`InvalidParameterError` with one sentence
naming the parameter and the value (``workers must be an integer in [1, 64], got 0``)."""

from __future__ import annotations

import dataclasses
import datetime
import math
import numbers
import os
import re
import tomllib
from collections.abc import Callable
from typing import Any, TypeVar

from .exceptions import FormatError, InvalidParameterError, file_errors, shown

P = TypeVar("P")

#: The int64 limit, written so in messages.
INT64_MAX = 2**63 - 1


def _limit(x: int) -> str:
    return "2**63 - 1" if x == INT64_MAX else str(x)


def check_int(
    name: str, value: Any, lo: int | None = None, hi: int | None = None, *, none: bool = False, numpy: bool = False
) -> None:
    """``value`` is an integer in ``[lo, hi]`` (either end open when None), never a bool; ``None`` too when
    ``none``; numpy integers too when ``numpy``. Otherwise: ``{name} must be [None or ]an integer in [lo, hi]``
    (or ``>= lo``, ``<= hi``) ``, got {value!r}``."""
    if none and value is None:
        return
    kind = numbers.Integral if numpy else int
    if (
        not isinstance(value, bool)
        and isinstance(value, kind)
        and (lo is None or int(value) >= lo)
        and (hi is None or int(value) <= hi)
    ):
        return
    if lo is not None and hi is not None:
        where = f" in [{_limit(lo)}, {_limit(hi)}]"
    elif lo is not None:
        where = f" >= {_limit(lo)}"
    else:
        where = "" if hi is None else f" <= {_limit(hi)}"
    raise InvalidParameterError(f"{name} must be {'None or ' if none else ''}an integer{where}, got {value!r}")


def check_bool(name: str, value: Any) -> None:
    """``value`` is True or False (not 0, 1 or a truthy string): ``{name} must be True or False, got ...``."""
    if not isinstance(value, bool):
        raise InvalidParameterError(f"{name} must be True or False, got {value!r}")


def check_positive(name: str, value: Any, *, none: bool = False) -> None:
    """``value`` is a finite int or float > 0 (not a bool); ``None`` too when ``none``:
    ``{name} must be [None or ]a finite number > 0, got ...``."""
    if none and value is None:
        return
    number = not isinstance(value, bool) and isinstance(value, int | float)
    if not (number and math.isfinite(value) and value > 0):
        raise InvalidParameterError(f"{name} must be {'None or ' if none else ''}a finite number > 0, got {value!r}")


def check_number(name: str, value: Any, lo: float) -> None:
    """``value`` is a finite int or float >= ``lo`` (not a bool): ``{name} must be a finite number >= {lo},
    got ...``."""
    number = not isinstance(value, bool) and isinstance(value, int | float)
    if not (number and math.isfinite(value) and value >= lo):
        raise InvalidParameterError(f"{name} must be a finite number >= {lo:g}, got {value!r}")


def check_choice(name: str, value: Any, choices: Any) -> None:
    """``value`` is one of the strings ``choices``: ``{name} must be one of 'a', 'b', got ...``."""
    if not isinstance(value, str) or value not in choices:
        listing = ", ".join(repr(c) for c in choices)
        raise InvalidParameterError(f"{name} must be one of {listing}, got {value!r}")


def make_params(cls: type[P], method: str, params: dict[str, Any], *, what: str | None = None) -> P:
    """``cls(**params)``, refusing unknown keywords: ``unknown parameter(s) for method 'x': a, b; known: ...``.

    ``what`` names something other than a method's parameters (``"training config"``: ``unknown training config
    field(s): a``); ``params`` must be a mapping with string keys."""
    if not isinstance(params, dict) or not all(isinstance(k, str) for k in params):
        raise InvalidParameterError(
            f"{what or f'parameters of method {method!r}'} must be a mapping of names, got {type(params).__name__}"
        )
    known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(params) - known)
    if unknown:
        if what:  # a config of many fields: the sentence names what is wrong, the docs list the fields
            raise InvalidParameterError(f"unknown {what} field(s): {', '.join(unknown)}")
        listing = ", ".join(sorted(known)) or "none"
        raise InvalidParameterError(
            f"unknown parameter(s) for method {method!r}: {', '.join(unknown)}; known: {listing}"
        )
    return cls(**params)


def _toml_problem_line(text: str, bad: Callable[[str], bool]) -> str:
    """``", line N (key K)"`` of the first line of ``text`` where ``bad(line)`` ('' if there is none)."""
    for lineno, line in enumerate(text.splitlines(), start=1):
        if bad(line):
            key, eq, _ = line.partition("=")
            return f", line {lineno}" + (f" (key {shown(key.strip())})" if eq and key.strip() else "")
    return ""


def _check_value(path: str, key: str, value: Any) -> None:
    """Parameters are TOML numbers, booleans, strings or arrays of them: a date or a table is refused."""
    stack = [value]
    while stack:
        v = stack.pop()
        if isinstance(v, list):
            stack.extend(v)
        elif isinstance(v, dict):
            raise FormatError(f"{path}: {key} is a table, but a parameter must be a value (key = value)")
        elif isinstance(v, datetime.date | datetime.time):
            raise FormatError(
                f"{path}: {key} is a TOML date or time ({v}), which no parameter takes (quote it to pass text)"
            )


def load_params(path: str | os.PathLike[str], method: str | None = None) -> dict[str, Any]:
    """Keyword parameters from a TOML file: its top-level table, or its ``[method]`` table when ``method``
    is given and the file has one (so one file can hold the settings of several methods).

    Every problem with the file (missing, not UTF-8, malformed, nested too deeply, ``[method]`` not a table,
    a date or a sub-table where a parameter value belongs) is a :class:`FormatError` naming the file.
    """
    with file_errors(path, unusable=f"--params-file {path!r:.80}"), open(path, "rb") as fh:
        raw = fh.read()
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise FormatError(f"{path}: not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise FormatError(f"{path}: malformed TOML: {exc}") from None
    except RecursionError:
        where = _toml_problem_line(text, lambda line: line.count("[") + line.count("{") > 50)
        raise FormatError(f"{path}{where}: a value is nested too deeply (arrays or inline tables)") from None
    except ValueError:  # an integer beyond Python's 4300-digit str-to-int limit
        where = _toml_problem_line(text, lambda line: re.search(r"[0-9_]{4300}", line) is not None)
        raise FormatError(f"{path}{where}: an integer has too many digits") from None
    if method is not None and method in data:
        table = data[method]
        if not isinstance(table, dict):
            raise FormatError(
                f"{path}: {method} must be a table of parameters ([{method}]), got {type(table).__name__} "
                f"{shown(table)}"
            )
        for key, value in table.items():
            _check_value(str(path), f"{method}.{key}", value)
        return dict(table)
    out = {k: v for k, v in data.items() if not isinstance(v, dict)}  # the other tables: other methods'
    for key, value in out.items():
        _check_value(str(path), key, value)
    return out
