"""Backend parameters: every backend keeps its options in a small frozen dataclass validated in
``__post_init__``; this module builds one from keywords or from a TOML file, with errors that name the
parameter."""

from __future__ import annotations

import dataclasses
import os
import tomllib
from typing import Any, TypeVar

from .exceptions import FormatError, InvalidParameterError

P = TypeVar("P")


def make_params(cls: type[P], method: str, params: dict[str, Any]) -> P:
    """``cls(**params)``, refusing unknown keywords: ``unknown parameter(s) for method 'x': a, b; known: ...``."""
    known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = sorted(set(params) - known)
    if unknown:
        listing = ", ".join(sorted(known)) or "none"
        raise InvalidParameterError(
            f"unknown parameter(s) for method {method!r}: {', '.join(unknown)}; known: {listing}"
        )
    return cls(**params)


def load_params(path: str | os.PathLike[str], method: str | None = None) -> dict[str, Any]:
    """Keyword parameters from a TOML file: its top-level table, or its ``[method]`` table when ``method``
    is given and the file has one (so one file can hold the settings of several methods)."""
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise FormatError(f"{path}: no such file") from None
    except tomllib.TOMLDecodeError as exc:
        raise FormatError(f"{path}: malformed TOML: {exc}") from None
    if method is not None and isinstance(data.get(method), dict):
        data = data[method]
    return {k: v for k, v in data.items() if not isinstance(v, dict)}
