"""Readers for the team orienteering problem (TOP) benchmark files shipped in ``instances/top/``.

Two text formats, told apart by the number of columns of the point rows:

- **Chao, Golden & Wasil (1996)** (``instances/top/chao1996/p<set>.<m>.<letter>.txt``)::

      n <points, start and end included>
      m <vehicles>
      tmax <route-length budget per vehicle>
      x y score        # point 1: the start point (score 0)
      x y score        # points 2 .. n-1: customers
      x y score        # point n: the end point (score 0)

  Read as: depot 0 = the start point and depot 1 = the end point (a single depot 0 when both have the same
  coordinates, as in set 7); node ``i`` = customer ``i`` (file point ``i + 2``); ``m`` agents that all start
  at depot 0 and end at the end depot; every budget = ``tmax``; Euclidean float distances.

- **Multi-source TOP** (MSTOP, ``instances/top/mstop_multisource/g<sets>_<m>_<letter>.txt``): the same
  three header lines, then ``x y score s v`` per point, where ``s = 1`` marks a source (start depot) and
  ``v`` is the number of vehicles starting there; the last point is the common destination. Read as:
  depots = the sources in file order, then the destination (reusing a source's depot if it has the same
  coordinates, as in the ``g127_*`` files); nodes = the other points in file order; ``v`` agents per
  source, in source order, each ending at the destination; every budget = ``tmax``.

The instance name is the file stem (``p1.2.a``, ``g123_2_c``). The small-budget benchmark instances leave
customers out of reach on purpose, so the reader does not report them (:func:`mssbcr.solve` on the instance
does, as :class:`~mssbcr.InstanceWarning`); call ``instance.diagnostics()`` to list them.
"""

from __future__ import annotations

import csv
import math
import sys
from pathlib import Path
from typing import NamedTuple

import numpy as np

from .exceptions import FormatError, InvalidInstanceError, file_errors, shown
from .instance import Instance

#: The largest point or vehicle count a header may declare (a Python list index; larger is refused).
MAX_COUNT = sys.maxsize

#: Column names of a point row, by format.
CHAO_COLUMNS: tuple[str, ...] = ("x", "y", "score")
MSTOP_COLUMNS = ("x", "y", "score", "s", "v")


class BestKnown(NamedTuple):
    """A reference value of one TOP instance: ``value`` is a verified lower bound on the optimum unless
    ``proven`` (see ``instances/top/README.md``)."""

    value: float
    proven: bool


def _read_text(p: Path) -> str:
    with file_errors(p):
        return p.read_text(encoding="utf-8")


def _header(p: Path, lines: list[tuple[int, str]], k: int, key: str, what: str, integer: bool) -> float:
    if k >= len(lines):
        raise FormatError(f"{p}: expected header line {k + 1} '{key} <{what}>', but the file ends")
    lineno, text = lines[k]
    parts = text.split()
    if len(parts) != 2 or parts[0] != key:
        raise FormatError(f"{p}, line {lineno}: expected '{key} <{what}>', got {shown(text.strip())}")
    try:
        value = float(parts[1])
    except ValueError:
        raise FormatError(f"{p}, line {lineno}: {key} must be a number, got {shown(parts[1])}") from None
    if not math.isfinite(value) or value < 0 or (integer and not value.is_integer()):
        kind = "a non-negative integer" if integer else "a finite number >= 0"
        raise FormatError(f"{p}, line {lineno}: {key} must be {kind}, got {shown(parts[1])}")
    if integer and "." in parts[1]:
        raise FormatError(f"{p}, line {lineno}: {key} must be an integer, got {shown(parts[1])}")
    if integer and value > MAX_COUNT:
        raise FormatError(f"{p}, line {lineno}: {key} must be at most {MAX_COUNT}, got {shown(parts[1])}")
    return value


def _rows(p: Path, lines: list[tuple[int, str]]) -> tuple[tuple[str, ...], list[tuple[int, list[float]]]]:
    """The point rows as floats, with their line numbers, and the detected column names."""
    if not lines:
        raise FormatError(f"{p}: expected point rows after the header, but the file ends")
    first = lines[0][1].split()
    if len(first) == len(CHAO_COLUMNS):
        columns = CHAO_COLUMNS
    elif len(first) == len(MSTOP_COLUMNS):
        columns = MSTOP_COLUMNS
    else:
        raise FormatError(
            f"{p}, line {lines[0][0]}: expected 3 columns 'x y score' (Chao TOP) or 5 columns "
            f"'x y score s v' (multi-source TOP), got {len(first)}"
        )
    out = []
    for lineno, text in lines:
        parts = text.split()
        if len(parts) != len(columns):
            raise FormatError(
                f"{p}, line {lineno}: expected {len(columns)} columns '{' '.join(columns)}' like the first "
                f"point row, got {len(parts)}"
            )
        values = []
        for col, s in zip(columns, parts, strict=True):
            try:
                v = float(s)
            except ValueError:
                raise FormatError(f"{p}, line {lineno}: {col} must be a number, got {shown(s)}") from None
            if not math.isfinite(v):
                raise FormatError(f"{p}, line {lineno}: {col} must be finite, got {shown(s)}")
            values.append(v)
        if values[2] < 0:
            raise FormatError(f"{p}, line {lineno}: score must be >= 0, got {shown(parts[2])}")
        out.append((lineno, values))
    return columns, out


def _zero_score(p: Path, lineno: int, values: list[float], what: str) -> None:
    if values[2] != 0:
        raise FormatError(f"{p}, line {lineno}: the {what} must have score 0, got {values[2]:g}")


def read_top(path: str | Path) -> Instance:
    """Read a Chao (1996) TOP or a multi-source TOP text file (see the module docstring for the mapping).

    Raises :class:`~mssbcr.exceptions.FormatError` naming the file, the line and what was expected.
    """
    p = Path(path)
    text = _read_text(p)
    lines = [(k, line) for k, line in enumerate(text.splitlines(), start=1) if line.strip()]
    n = int(_header(p, lines, 0, "n", "number of points", integer=True))
    m = int(_header(p, lines, 1, "m", "number of vehicles", integer=True))
    tmax = _header(p, lines, 2, "tmax", "route-length budget", integer=False)
    if m < 1:
        raise FormatError(f"{p}, line {lines[1][0]}: m must be >= 1, got {m}")
    if n < 2:
        raise FormatError(f"{p}, line {lines[0][0]}: n must be >= 2 (start and end points), got {n}")
    columns, rows = _rows(p, lines[3:])
    if len(rows) != n:
        raise FormatError(f"{p}: header line {lines[0][0]} says n = {n} points, but {len(rows)} point rows follow")
    if columns == CHAO_COLUMNS:
        depots, nodes, rewards, starts, ends = _chao(p, rows, m)
    else:
        depots, nodes, rewards, starts, ends = _mstop(p, rows, m, lines[1][0])
    try:
        return Instance(
            depots=depots,
            nodes=nodes,
            rewards=rewards,
            budgets=np.full(m, tmax),
            starts=starts,
            ends=ends,
            name=p.stem,
        )
    except InvalidInstanceError as exc:  # e.g. coordinates too large for their distances
        raise InvalidInstanceError(f"{p}: {exc}") from None


def _chao(p: Path, rows: list[tuple[int, list[float]]], m: int):
    (l0, start), (l1, end) = rows[0], rows[-1]
    _zero_score(p, l0, start, "start point (first point row)")
    _zero_score(p, l1, end, "end point (last point row)")
    depots = [start[:2]] if start[:2] == end[:2] else [start[:2], end[:2]]
    customers = rows[1:-1]
    nodes = [v[:2] for _, v in customers]
    rewards = [v[2] for _, v in customers]
    return depots, nodes, rewards, [0] * m, [len(depots) - 1] * m


def _mstop(p: Path, rows: list[tuple[int, list[float]]], m: int, m_line: int):
    depots: list[list[float]] = []
    nodes: list[list[float]] = []
    rewards: list[float] = []
    starts: list[int] = []
    last = len(rows) - 1
    for k, (lineno, (x, y, score, s, v)) in enumerate(rows):
        if s not in (0.0, 1.0):
            raise FormatError(f"{p}, line {lineno}: s must be 0 or 1 (1 = source), got {s:g}")
        if not v.is_integer() or v < 0:
            raise FormatError(f"{p}, line {lineno}: v must be a vehicle count (integer >= 0), got {v:g}")
        if s == 1.0:
            if k == last:
                raise FormatError(f"{p}, line {lineno}: the last point is the destination, it cannot be a source")
            if v < 1:
                raise FormatError(f"{p}, line {lineno}: a source must start v >= 1 vehicles, got {v:g}")
            _zero_score(p, lineno, [x, y, score], "source")
            if len(starts) + v > m:  # checked before the list grows (v may be 1e30)
                raise FormatError(
                    f"{p}, line {m_line}: m = {m} vehicles, but the sources start more (sum of v, up to line "
                    f"{lineno}: {len(starts) + v:.0f})"
                )
            starts.extend([len(depots)] * int(v))
            depots.append([x, y])
        elif v != 0:
            raise FormatError(f"{p}, line {lineno}: v must be 0 for a point that is not a source, got {v:g}")
        elif k == last:
            _zero_score(p, lineno, [x, y, score], "destination (last point row)")
        else:
            nodes.append([x, y])
            rewards.append(score)
    if not starts:
        raise FormatError(f"{p}: no point row is a source (s = 1)")
    if len(starts) != m:
        raise FormatError(f"{p}, line {m_line}: m = {m} vehicles, but the sources start {len(starts)} (sum of v)")
    dest = rows[-1][1][:2]
    end = depots.index(dest) if dest in depots else len(depots)
    if end == len(depots):
        depots.append(dest)
    return depots, nodes, rewards, starts, [end] * m


def read_top_best_known(path: str | Path | None = None) -> dict[str, BestKnown]:
    """``{instance name: BestKnown(value, proven)}`` from ``best_known.csv`` (default: the shipped one,
    ``instances/top/best_known.csv``).

    ``proven`` is True only where the file says ``proven_optimal = yes``; elsewhere ``value`` is a verified
    lower bound (or, for ``chao1996-heuristic`` rows, an unverified heuristic value), so a gap against it is
    optimistic. Columns: ``instance,best_known,source,proven_optimal``.
    """
    if path is None:
        from .datasets import data_path

        path = data_path("top", "best_known.csv")
    p = Path(path)
    rows = list(csv.reader(_read_text(p).splitlines()))
    expected = ["instance", "best_known", "source", "proven_optimal"]
    if not rows or [c.strip() for c in rows[0]] != expected:
        raise FormatError(f"{p}, line 1: expected the header {','.join(expected)}, got {rows[0] if rows else ''}")
    out: dict[str, BestKnown] = {}
    proven_values = {"yes": True, "no": False, "unknown": False}
    for lineno, row in enumerate(rows[1:], start=2):
        if not row:
            continue
        if len(row) != len(expected):
            raise FormatError(f"{p}, line {lineno}: expected {len(expected)} columns, got {len(row)}")
        name, value, _source, proven = (c.strip() for c in row)
        try:
            v = float(value)
        except ValueError:
            raise FormatError(f"{p}, line {lineno}: best_known must be a number, got {value!r}") from None
        if not math.isfinite(v) or v < 0:
            raise FormatError(f"{p}, line {lineno}: best_known must be finite and >= 0, got {value!r}")
        if proven not in proven_values:
            raise FormatError(f"{p}, line {lineno}: proven_optimal must be yes, no or unknown, got {proven!r}")
        if name in out:
            raise FormatError(f"{p}, line {lineno}: instance {name!r} appears twice")
        out[name] = BestKnown(v, proven_values[proven])
    return out


__all__ = ["BestKnown", "read_top", "read_top_best_known"]
