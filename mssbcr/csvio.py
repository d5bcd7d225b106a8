"""The results CSV: one row per run, appended and made durable one row at a time.

The header is :data:`FIELDS`: :data:`mssbcr.result.RECORD_FIELDS` (what :meth:`mssbcr.Result.to_record`
gives, ending with ``stats``: the method's statistics as one line of JSON, see :func:`row_stats`) followed by
the batch columns ``time_limit`` (the requested seconds, ``none`` for no limit), ``solution`` (the solution
file written for the row, if any) and ``warnings`` (the warnings the run raised, one line, `` | `` between
them). The file is written so that a batch killed at any moment (``kill -9``, a
power cut) loses at most the row being written and never duplicates a finished one:

- each row is written with one ``write``, then flushed and ``fsync``-ed before the next task's row;
- on opening an existing file, a last line without its newline (a row cut by the kill) is removed, so the
  next row starts on a clean line; every other line must be a complete row;
- string values are written on one line (``\\r`` and ``\\n`` become spaces), so every row is exactly one
  physical line and "ends with a newline" means "complete".

Only one batch may write a given file at a time: :func:`results_lock` holds an exclusive lock on
``<file>.lock`` (POSIX ``flock``, released by the OS even after ``kill -9``) from reading the done keys to
the last row; a second batch on the same file fails at once with :class:`~mssbcr.ResultsBusyError`
instead of running the same keys again and duplicating their rows.

The lock and every read and write go through the real path of the file (``os.path.realpath``), so a
symlink to a CSV in use is refused like the CSV itself.

The *key* of a row (:func:`row_key`) is ``(instance, method, seed, time_limit, params)``: ``seed`` an
``int``, ``time_limit`` its canonical text (``none``, or the seconds as ``repr(float)``), ``params`` the
canonical JSON of the method's parameters (sorted keys; ``""`` for none). Rerunning with another time
limit or other parameters therefore runs again into new rows instead of skipping.

Every complete row is checked when the file is read: a value that no writer of the format makes (a
``seed`` that is not an integer, a ``stats`` cell that is not a JSON object, ...) is refused with one
:class:`~mssbcr.FormatError` sentence naming the line, the field and the value.

A file that is not a results CSV (another header, or a first line that is not the start of the header)
is refused with :class:`~mssbcr.FormatError` and never modified. Older headers are read with the columns
they lack empty: a CSV from before the ``stats`` column (:data:`PRE_STATS_FIELDS`) is resumed as it is,
:class:`ResultsWriter` rewriting it once (atomically) with the current header and empty ``stats`` for its
old rows; a CSV from before the batch columns (header :data:`LEGACY_FIELDS`, :attr:`ResultsFile.legacy`,
the batch columns empty: unknown) can be read, but :class:`ResultsWriter` refuses to append to it, since
its rows cannot be matched to a time limit; :func:`upgrade_legacy` converts one whose runs are known.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import math
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from ._atomic import atomic_write_text, atomic_writer
from .exceptions import FormatError, InvalidParameterError, ResultsBusyError, shown
from .result import RECORD_FIELDS, stats_text

#: The columns a batch adds to :data:`mssbcr.result.RECORD_FIELDS` (see the module docstring).
BATCH_FIELDS = ("time_limit", "solution", "warnings")
#: The header of a results CSV.
FIELDS = (*RECORD_FIELDS, *BATCH_FIELDS)
#: The header of a results CSV written before the batch columns existed (readable, not appendable).
LEGACY_FIELDS = tuple(f for f in RECORD_FIELDS if f != "stats")
#: The header of a results CSV written before the ``stats`` column existed (readable and resumable).
PRE_STATS_FIELDS = (*LEGACY_FIELDS, *BATCH_FIELDS)
#: Every header a results CSV may have, with the columns it lacks (read as ``""``).
_HEADERS: dict[tuple[str, ...], tuple[str, ...]] = {
    FIELDS: (),
    PRE_STATS_FIELDS: ("stats",),
    LEGACY_FIELDS: ("stats", *BATCH_FIELDS),
}

#: ``(instance, method, seed, time_limit text, params canonical JSON)``, see :func:`row_key`.
Key = tuple[str, str, int, str, str]


def time_limit_text(time_limit: float | None) -> str:
    """The ``time_limit`` cell of a run: ``none`` for no limit, else the seconds as ``repr(float)``."""
    return "none" if time_limit is None else repr(float(time_limit))


def params_text(params: Mapping[str, Any] | None) -> str:
    """The ``params`` cell of a run: its keywords as JSON with sorted keys, ``""`` for none."""
    return json.dumps(dict(params), sort_keys=True, default=str) if params else ""


def _canonical_time_limit(text: str) -> str:
    if text in ("", "none"):
        return text  # "": unknown (an older CSV)
    try:
        return time_limit_text(float(text))
    except ValueError:
        return text


def _canonical_params(text: str) -> str:
    if not text:
        return ""
    try:
        value = json.loads(text)
    except ValueError:
        return text
    return params_text(value) if isinstance(value, dict) else text


def row_key(row: Mapping[str, Any], where: str = "row") -> Key:
    """The key of a record (see the module docstring); ``seed`` must be an integer (or its decimal text).

    ``time_limit`` and ``params`` are canonicalised (``20`` and ``20.0`` are one limit; JSON key order does
    not matter), so a row written by hand or by another version keys like the run that made it.
    """
    seed = row.get("seed")
    try:
        seed_int = int(seed)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise FormatError(f"{where}: field 'seed' must be an integer, got {seed!r}") from None
    return (
        str(row.get("instance", "")),
        str(row.get("method", "")),
        seed_int,
        _canonical_time_limit(str(row.get("time_limit", "") or "")),
        _canonical_params(str(row.get("params", "") or "")),
    )


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, Mapping):
        return stats_text(value)  # a record built by hand may carry its stats as a dict
    if isinstance(value, list | tuple):
        return " | ".join(_cell(v) for v in value)
    if isinstance(value, float):
        return repr(float(value))  # shortest text that round-trips (also for numpy floats)
    text = str(value)
    if "\n" in text or "\r" in text:
        text = text.replace("\r\n", " ").replace("\r", " ").replace("\n", " ")
    return text


def format_row(record: Mapping[str, Any], fields: tuple[str, ...] = FIELDS) -> str:
    """One CSV line (with its newline) of ``record`` in :data:`FIELDS` order; missing fields are empty.

    A key outside the columns is an error (it would be silently lost otherwise).
    """
    extra = sorted(set(record) - set(fields))
    if extra:
        raise FormatError(f"record has fields outside the results CSV columns: {', '.join(extra)}")
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(record.get(f)) for f in fields])
    return buf.getvalue()


HEADER_LINE = ",".join(FIELDS) + "\n"

#: Columns holding a number (or nothing: a run without a solution) and an integer (or nothing).
_FLOAT_FIELDS = ("reward", "length", "rpcb", "vlp", "bound", "gap", "time_s")
_INT_FIELDS = ("num_nodes", "num_agents", "num_visited")


def _json_object(text: str) -> dict[str, Any] | None:
    """``text`` read as a JSON object, else ``None``."""
    try:
        value = json.loads(text)
    except (ValueError, RecursionError):
        return None
    return value if isinstance(value, dict) else None


@functools.lru_cache(maxsize=256)
def _is_json_object(text: str) -> bool:
    """Whether ``text`` is a JSON object (cached: a file holds few distinct ``params`` cells)."""
    return _json_object(text) is not None


def _number(text: str, kind: type) -> float | None:
    try:
        return kind(text)
    except ValueError:
        return None


def _row_problem(row: Mapping[str, str]) -> tuple[str, str] | None:
    """``(field, what it must be)`` for the first value of ``row`` that no writer of the format makes."""
    if _number(row["seed"], int) is None:
        return "seed", "an integer"
    for name in _FLOAT_FIELDS:
        if row[name] and _number(row[name], float) is None:
            return name, "a number or empty"
    for name in _INT_FIELDS:
        if row[name] and _number(row[name], int) is None:
            return name, "an integer or empty"
    if row["feasible"] not in ("", "True", "False"):
        return "feasible", "True, False or empty"
    limit = row["time_limit"]
    if limit not in ("", "none"):
        seconds = _number(limit, float)
        if seconds is None or not (math.isfinite(seconds) and seconds > 0):
            return "time_limit", "none or a number of seconds > 0"
    if row["params"] and not _is_json_object(row["params"]):
        return "params", "a JSON object or empty"
    if row["stats"] and _json_object(row["stats"]) is None:
        return "stats", "a JSON object or empty"
    return None


def row_stats(row: Mapping[str, Any]) -> dict[str, Any]:
    """The method's statistics of a results row: its ``stats`` cell read back as a dict (``{}`` for an empty
    cell, or a row of a file from before the column). Values are as :func:`mssbcr.result.json_safe` wrote
    them: a non-finite float comes back as the text ``"inf"``, ``"-inf"`` or ``"nan"``. A cell that is not a
    JSON object raises :class:`FormatError` (:meth:`ResultsFile.read` refuses such rows already)."""
    text = str(row.get("stats") or "")
    if not text:
        return {}
    value = _json_object(text)
    if value is None:
        raise FormatError(f"field 'stats' must be a JSON object or empty, got {shown(text)}")
    return value


def _real(path: str | os.PathLike[str]) -> Path:
    """The real path of ``path`` (symlinks resolved), so one file has one lock whatever it is called."""
    return Path(os.path.realpath(os.fspath(path)))


def _rewrite(path: Path, rows: Iterable[Mapping[str, str]], fields: tuple[str, ...] = FIELDS) -> None:
    """Replace the results CSV ``path`` atomically (:mod:`mssbcr._atomic`) by ``rows`` under the header
    ``fields`` (a row's other columns are left out)."""
    with atomic_writer(path, newline="") as fh:
        fh.write(",".join(fields) + "\n")
        fh.writelines(format_row({f: r.get(f, "") for f in fields}, fields) for r in rows)


@dataclass(frozen=True)
class ResultsFile:
    """What an existing results CSV holds: its complete rows (as text dicts keyed by :data:`FIELDS`),
    whether its tail was cut, its ``header`` (:data:`FIELDS`, or an older one: the columns it lacks are
    ``""`` in ``rows``), and whether it is an older file without the batch columns (``legacy``: those columns
    unknown)."""

    path: Path
    rows: tuple[dict[str, str], ...]
    truncated_tail: bool
    legacy: bool = False
    header: tuple[str, ...] = FIELDS

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> ResultsFile:
        """Read ``path`` tolerantly: a missing or empty file has no rows; a cut last line is ignored.

        Raises :class:`FormatError` if the header is not :data:`FIELDS` or an older one
        (:data:`PRE_STATS_FIELDS`, :data:`LEGACY_FIELDS`), if the file has no complete line and is not the
        start of a header (a file that is not a results CSV, e.g. a one-line JSON file), or if a complete
        line does not have one value per column or holds a value no writer makes (see the module docstring).
        """
        p = Path(path)
        try:
            data = _real(p).read_bytes()
        except FileNotFoundError:
            return cls(p, (), False)
        text = data.decode("utf-8", errors="replace")
        truncated = bool(text) and not text.endswith("\n")
        if truncated:
            text = text[: text.rfind("\n") + 1]
        if not text:
            start = data.decode("utf-8", errors="replace")
            if data and not any(",".join(h).startswith(start) for h in _HEADERS):
                head = " ".join(data[:40].decode("utf-8", errors="replace").split())
                raise FormatError(
                    f"{p}: not a mssbcr results CSV (it starts with {head!r}, not with the header "
                    f"{','.join(FIELDS[:3])},...); refusing to overwrite it, choose another file"
                )
            return cls(p, (), truncated)
        lines = text.splitlines(keepends=True)
        header = tuple(next(csv.reader([lines[0]]), []))
        if header not in _HEADERS:
            raise FormatError(
                f"{p}: not a mssbcr results CSV: header must be {','.join(FIELDS)!r}, got {','.join(header)[:200]!r}"
            )
        rows = []
        current = header == FIELDS
        for lineno, values in enumerate(csv.reader(lines[1:]), start=2):
            if not values:
                continue
            if len(values) != len(header):
                raise FormatError(f"{p}: line {lineno} has {len(values)} values, expected {len(header)}")
            given = dict(zip(header, values, strict=True))
            row = given if current else {f: given.get(f, "") for f in FIELDS}
            problem = _row_problem(row)
            if problem is not None:
                name, what = problem
                raise FormatError(f"{p}: line {lineno}: field {name!r} must be {what}, got {shown(row[name])}")
            rows.append(row)
        return cls(p, tuple(rows), truncated, header == LEGACY_FIELDS, header)

    def keys(self, *, with_errors: bool = True) -> set[Key]:
        """Keys of the rows; ``with_errors=False`` leaves out rows whose ``error`` is non-empty."""
        return {row_key(r, f"{self.path}") for r in self.rows if with_errors or not r.get("error")}

    def error_keys(self) -> set[Key]:
        """Keys that have a row with an error and no row without one."""
        return self.keys() - self.keys(with_errors=False)


def check_appendable(path: str | os.PathLike[str]) -> ResultsFile:
    """Read ``path`` (:meth:`ResultsFile.read`) and refuse it with :class:`FormatError` if rows cannot be
    appended to it: it is not a results CSV, or it is an older one without the time_limit column."""
    existing = ResultsFile.read(path)
    if existing.legacy:
        raise FormatError(
            f"{path}: this results CSV was written by an older mssbcr without the time_limit column, so "
            "its rows cannot be matched to a time limit; write to a new file (reading it still works)"
        )
    return existing


def upgrade_legacy(path: str | os.PathLike[str], tasks: Iterable[Any]) -> int:
    """Rewrite an older results CSV (header :data:`LEGACY_FIELDS`) in the current format, taking each row's
    ``time_limit`` from the task that made it; returns the number of rows upgraded (0 for a current file).

    ``tasks`` are the runs that made the file (:class:`mssbcr.batch.Task`, or anything with its ``key``): a row
    belongs to the task whose key agrees on instance, method, seed and params. The caller vouches that the
    rows were made with these tasks' time limits (the experiment scripts keep them in ``<csv>.settings.json``
    and refuse other settings). A row no task accounts for, or one that two tasks with different time limits
    both match, leaves the file as it is and raises :class:`FormatError`. The rewrite is atomic (temporary
    file + ``os.replace``) and holds the writer lock (:func:`results_lock`).
    """
    real = _real(path)
    with results_lock(real):
        existing = ResultsFile.read(real)
        if not existing.legacy:
            return 0
        limits: dict[tuple[str, str, int, str], set[str]] = {}
        for t in tasks:
            instance, method, seed, limit, params = t.key
            limits.setdefault((instance, method, seed, params), set()).add(limit)
        upgraded = []
        for lineno, row in enumerate(existing.rows, start=2):
            instance, method, seed, _, params = row_key(row, f"{path}: line {lineno}")
            found = limits.get((instance, method, seed, params), set())
            if len(found) != 1:
                why = "matches none of the runs given" if not found else "matches runs with different time limits"
                raise FormatError(
                    f"{path}: line {lineno} ({instance}, {method}, seed {seed}) predates the time_limit column and "
                    f"{why}; write to a new file (reading it still works)"
                )
            upgraded.append({**row, "time_limit": next(iter(found))})
        _rewrite(real, upgraded)
        return len(upgraded)


class ResultsWriter:
    """Append rows to a results CSV, durably, one at a time. Use as a context manager.

    Opening repairs the file for appending: it writes the header into a new or empty file and removes a cut
    last line (see the module docstring). ``drop_keys`` rewrites the file atomically (temporary file +
    ``os.replace``, :mod:`mssbcr._atomic`) without the rows of those keys, so that a retried key ends up with
    exactly one row; a file from before the ``stats`` column is rewritten the same way once, with the current
    header (its rows' ``stats`` empty).
    """

    def __init__(self, path: str | os.PathLike[str], *, drop_keys: Iterable[Key] = ()) -> None:
        self.path = _real(path)
        existing = check_appendable(path)  # validates the header and every complete line
        drop = set(drop_keys)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        dropping = bool(drop) and any(row_key(r) in drop for r in existing.rows)
        if dropping or existing.header != FIELDS:  # an older header: the rows as they are, under the current one
            _rewrite(self.path, [r for r in existing.rows if row_key(r) not in drop])
        elif existing.truncated_tail:
            size = self.path.read_bytes().rfind(b"\n") + 1
            with open(self.path, "r+b") as fb:
                fb.truncate(size)
                fb.flush()
                os.fsync(fb.fileno())
        self._fh = open(self.path, "a", encoding="utf-8", newline="")  # closed in close()
        if self._fh.tell() == 0:
            self._write(HEADER_LINE)
        self.rows_written = 0

    def _write(self, line: str) -> None:
        self._fh.write(line)
        self._fh.flush()
        os.fsync(self._fh.fileno())

    def write(self, record: Mapping[str, Any]) -> None:
        """Append one record (keys from :data:`FIELDS`) and make it durable before returning."""
        self._write(format_row(record))
        self.rows_written += 1

    def close(self) -> None:
        if not self._fh.closed:
            self._fh.close()

    def __enter__(self) -> ResultsWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


@contextlib.contextmanager
def results_lock(path: str | os.PathLike[str]) -> Iterator[None]:
    """Hold the exclusive writer lock of the results CSV ``path`` (see the module docstring).

    Raises :class:`~mssbcr.ResultsBusyError` at once if another process holds it. Where ``fcntl`` does
    not exist (Windows), no lock is taken.
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not POSIX
        yield
        return
    p = _real(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    lock = p.with_name(p.name + ".lock")
    while True:
        fh = open(lock, "a+b")  # closed below (the lock goes with it)
        try:
            fcntl.flock(fh.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            fh.close()
            raise ResultsBusyError(
                f"{p}: another batch is writing this results file right now (lock {lock}); "
                "wait for it to finish or write to another --out"
            ) from None
        try:
            same = os.stat(lock).st_ino == os.fstat(fh.fileno()).st_ino
        except FileNotFoundError:
            same = False
        if same:
            break
        fh.close()  # the holder removed the file between our open and flock: lock the new one
    try:
        yield
    finally:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(lock)  # while still locked, so that no one locks a file that is going away
        fh.close()


def read_results(path: str | os.PathLike[str]) -> list[dict[str, str]]:
    """The complete rows of a results CSV, as text dictionaries keyed by :data:`FIELDS`."""
    return list(ResultsFile.read(path).rows)


# ---------------------------------------------------------------------------------------------- reruns
def drop_method_rows(path: str | os.PathLike[str], methods: Iterable[str]) -> int:
    """Remove the rows whose ``method`` text is one of ``methods`` from the results CSV ``path``, atomically
    and under :func:`results_lock`, so that the next batch runs them again (a ``--redo``, e.g. after new
    weights); returns how many were removed (0 for a missing file). A file of the older format
    (:attr:`ResultsFile.legacy`) is rewritten as it is, its header kept, less those rows."""
    wanted = set(methods)
    p = Path(path)
    if not wanted or not p.exists():
        return 0
    existing = ResultsFile.read(p)
    if existing.legacy:
        return _drop_legacy_rows(p, wanted)
    keys = {row_key(r) for r in existing.rows if r["method"] in wanted}
    if keys:
        ResultsWriter(p, drop_keys=keys).close()
    return len(keys)


def _drop_legacy_rows(path: Path, wanted: set[str]) -> int:
    """:func:`drop_method_rows` for a file of the older format, which :class:`ResultsWriter` does not append
    to: an atomic rewrite under the writer lock, its header kept."""
    with results_lock(path):
        existing = ResultsFile.read(path)
        keep = [r for r in existing.rows if r["method"] not in wanted]
        if len(keep) == len(existing.rows):
            return 0
        _rewrite(_real(path), keep, existing.header)
    return len(existing.rows) - len(keep)


def settings_path(path: str | os.PathLike[str]) -> Path:
    """The settings fingerprint kept beside a results CSV: ``<csv>.settings.json``."""
    p = Path(path)
    return p.with_name(p.name + ".settings.json")


def check_settings(path: str | os.PathLike[str], settings: Mapping[str, Any], forget: Iterable[str] = ()) -> None:
    """Refuse to resume the results CSV ``path`` if it was made with other settings; record them otherwise.

    The settings that change a row's value but are not part of its key (a generator option, a fingerprint of
    a weights file) are kept in :func:`settings_path`. ``settings`` maps a name to a JSON value; a name
    missing from the recorded file is added, a name recorded with another value is an
    :class:`~mssbcr.InvalidParameterError` naming each clash. Recorded names of the form ``...[method]`` with
    ``method`` in ``forget`` (methods whose rows were just removed, :func:`drop_method_rows`) are dropped
    first.
    """
    p = Path(path)
    side = settings_path(p)
    old: dict[str, Any] = {}
    gone = set(forget)
    if side.exists() and p.exists():
        old = {
            k: v
            for k, v in json.loads(side.read_text()).items()
            if not (k.endswith("]") and k[k.rfind("[") + 1 : -1] in gone)
        }
        clash = {k: (old[k], v) for k, v in settings.items() if k in old and old[k] != v}
        if clash:
            text = "; ".join(f"{k}: {a!r} before, {b!r} now" for k, (a, b) in sorted(clash.items()))
            hint = "pass another --tag, --redo those methods, or delete the CSV"
            raise InvalidParameterError(f"{p} was made with other settings ({text}); {hint}")
    merged = {**old, **settings}
    atomic_write_text(side, json.dumps(merged, indent=1, sort_keys=True) + "\n")


__all__ = [
    "BATCH_FIELDS",
    "FIELDS",
    "HEADER_LINE",
    "LEGACY_FIELDS",
    "PRE_STATS_FIELDS",
    "ResultsFile",
    "ResultsWriter",
    "check_appendable",
    "check_settings",
    "drop_method_rows",
    "format_row",
    "params_text",
    "read_results",
    "results_lock",
    "row_key",
    "row_stats",
    "settings_path",
    "time_limit_text",
    "upgrade_legacy",
]
