"""The results CSV: one row per run, appended and made durable one row at a time.

The header is :data:`FIELDS`: :data:`mssbcr.result.RECORD_FIELDS` (what :meth:`mssbcr.Result.to_record`
gives) followed by the batch columns ``time_limit`` (the requested seconds, ``none`` for no limit),
``solution`` (the solution file written for the row, if any) and ``warnings`` (the warnings the run raised,
one line, `` | `` between them). The file is written so that a batch killed at any moment (``kill -9``, a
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

A file that is not a results CSV (another header, or a first line that is not the start of the header)
is refused with :class:`~mssbcr.FormatError` and never modified. A CSV written by an older mssbcr
(header :data:`LEGACY_FIELDS`, without the batch columns) can still be read (:attr:`ResultsFile.legacy`,
the batch columns empty: unknown), but :class:`ResultsWriter` refuses to append to it, since its rows
cannot be matched to a time limit; :func:`upgrade_legacy` converts one whose runs are known.
"""

from __future__ import annotations

import contextlib
import csv
import io
import json
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .exceptions import FormatError, InvalidParameterError, ResultsBusyError
from .result import RECORD_FIELDS

#: The columns a batch adds to :data:`mssbcr.result.RECORD_FIELDS` (see the module docstring).
BATCH_FIELDS = ("time_limit", "solution", "warnings")
#: The header of a results CSV.
FIELDS = (*RECORD_FIELDS, *BATCH_FIELDS)
#: The header of a results CSV written before the batch columns existed (readable, not appendable).
LEGACY_FIELDS = tuple(RECORD_FIELDS)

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


def _real(path: str | os.PathLike[str]) -> Path:
    """The real path of ``path`` (symlinks resolved), so one file has one lock whatever it is called."""
    return Path(os.path.realpath(os.fspath(path)))


@dataclass(frozen=True)
class ResultsFile:
    """What an existing results CSV holds: its complete rows (as text dicts keyed by :data:`FIELDS`),
    whether its tail was cut, and whether it is an older file without the batch columns (``legacy``: those
    columns are ``""`` in ``rows``, meaning unknown)."""

    path: Path
    rows: tuple[dict[str, str], ...]
    truncated_tail: bool
    legacy: bool = False

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> ResultsFile:
        """Read ``path`` tolerantly: a missing or empty file has no rows; a cut last line is ignored.

        Raises :class:`FormatError` if the header is neither :data:`FIELDS` nor :data:`LEGACY_FIELDS`, if
        the file has no complete line and is not the start of the header (a file that is not a results CSV,
        e.g. a one-line JSON file), or if a complete line does not have one value per column.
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
            if data and not HEADER_LINE.startswith(data.decode("utf-8", errors="replace")):
                head = " ".join(data[:40].decode("utf-8", errors="replace").split())
                raise FormatError(
                    f"{p}: not a mssbcr results CSV (it starts with {head!r}, not with the header "
                    f"{','.join(FIELDS[:3])},...); refusing to overwrite it, choose another file"
                )
            return cls(p, (), truncated)
        lines = text.splitlines(keepends=True)
        header = tuple(next(csv.reader([lines[0]]), []))
        if header not in (FIELDS, LEGACY_FIELDS):
            raise FormatError(
                f"{p}: not a mssbcr results CSV: header must be {','.join(FIELDS)!r}, "
                f"got {','.join(header)[:200]!r}"
            )
        legacy = header == LEGACY_FIELDS
        missing = dict.fromkeys(BATCH_FIELDS, "") if legacy else {}
        rows = []
        for lineno, values in enumerate(csv.reader(lines[1:]), start=2):
            if not values:
                continue
            if len(values) != len(header):
                raise FormatError(f"{p}: line {lineno} has {len(values)} values, expected {len(header)}")
            rows.append({**dict(zip(header, values, strict=True)), **missing})
        return cls(p, tuple(rows), truncated, legacy)

    def keys(self, *, with_errors: bool = True) -> set[Key]:
        """Keys of the rows; ``with_errors=False`` leaves out rows whose ``error`` is non-empty."""
        return {
            row_key(r, f"{self.path}") for r in self.rows if with_errors or not r.get("error")
        }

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
        tmp = real.with_name(real.name + ".tmp")
        with open(tmp, "w", encoding="utf-8", newline="") as fh:
            fh.write(HEADER_LINE)
            fh.writelines(format_row(r) for r in upgraded)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, real)
        return len(upgraded)


class ResultsWriter:
    """Append rows to a results CSV, durably, one at a time. Use as a context manager.

    Opening repairs the file for appending: it writes the header into a new or empty file and removes a cut
    last line (see the module docstring). ``drop_keys`` rewrites the file atomically (temporary file +
    ``os.replace``) without the rows of those keys, so that a retried key ends up with exactly one row.
    """

    def __init__(self, path: str | os.PathLike[str], *, drop_keys: Iterable[Key] = ()) -> None:
        self.path = _real(path)
        existing = check_appendable(path)  # validates the header and every complete line
        drop = set(drop_keys)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        if drop and any(row_key(r) in drop for r in existing.rows):
            kept = [r for r in existing.rows if row_key(r) not in drop]
            tmp = self.path.with_name(self.path.name + ".tmp")
            with open(tmp, "w", encoding="utf-8", newline="") as fh:
                fh.write(HEADER_LINE)
                fh.writelines(format_row(r) for r in kept)
                fh.flush()
                os.fsync(fh.fileno())
            os.replace(tmp, self.path)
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
        rows = ResultsFile.read(path).rows
        with path.open(newline="") as f:
            header = next(csv.reader(f))
        keep = [r for r in rows if r["method"] not in wanted]
        if len(keep) == len(rows):
            return 0
        tmp = path.with_name(path.name + ".tmp")
        with tmp.open("w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=header, extrasaction="ignore")
            w.writeheader()
            w.writerows(keep)
        os.replace(tmp, path)
    return len(rows) - len(keep)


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
        old = {k: v for k, v in json.loads(side.read_text()).items()
               if not (k.endswith("]") and k[k.rfind("[") + 1: -1] in gone)}
        clash = {k: (old[k], v) for k, v in settings.items() if k in old and old[k] != v}
        if clash:
            text = "; ".join(f"{k}: {a!r} before, {b!r} now" for k, (a, b) in sorted(clash.items()))
            hint = "pass another --tag, --redo those methods, or delete the CSV"
            raise InvalidParameterError(f"{p} was made with other settings ({text}); {hint}")
    merged = {**old, **settings}
    side.parent.mkdir(parents=True, exist_ok=True)
    side.write_text(json.dumps(merged, indent=1, sort_keys=True) + "\n")


__all__ = [
    "BATCH_FIELDS", "FIELDS", "HEADER_LINE", "LEGACY_FIELDS", "ResultsFile", "ResultsWriter", "check_appendable",
    "check_settings", "drop_method_rows", "format_row", "params_text", "read_results", "results_lock", "row_key",
    "settings_path", "time_limit_text", "upgrade_legacy",
]
