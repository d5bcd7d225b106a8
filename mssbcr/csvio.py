"""The results CSV: one row per (instance, method, seed), appended and made durable one row at a time.

The header is :data:`mssbcr.result.RECORD_FIELDS`. The file is written so that a batch killed at any moment
(``kill -9``, a power cut) loses at most the row being written and never duplicates a finished one:

- each row is written with one ``write``, then flushed and ``fsync``-ed before the next task's row;
- on opening an existing file, a last line without its newline (a row cut by the kill) is removed, so the
  next row starts on a clean line; every other line must be a complete row;
- string values are written on one line (``\\r`` and ``\\n`` become spaces), so every row is exactly one
  physical line and "ends with a newline" means "complete".

Only one batch may write a given file at a time: :func:`results_lock` holds an exclusive lock on
``<file>.lock`` (POSIX ``flock``, released by the OS even after ``kill -9``) from reading the done keys to
the last row; a second batch on the same file fails at once with :class:`~mssbcr.ResultsBusyError`
instead of running the same keys again and duplicating their rows.

The *key* of a row is ``(instance, method, seed)`` with ``seed`` an ``int``; see :meth:`ResultsFile.read`.
"""

from __future__ import annotations

import contextlib
import csv
import io
import os
from collections.abc import Iterable, Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .exceptions import FormatError, ResultsBusyError
from .result import RECORD_FIELDS

Key = tuple[str, str, int]


def row_key(row: Mapping[str, Any], where: str = "row") -> Key:
    """``(instance, method, seed)`` of a record; ``seed`` must be an integer (or its decimal text)."""
    seed = row.get("seed")
    try:
        seed_int = int(seed)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise FormatError(f"{where}: field 'seed' must be an integer, got {seed!r}") from None
    return (str(row.get("instance", "")), str(row.get("method", "")), seed_int)


def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return repr(float(value))  # shortest text that round-trips (also for numpy floats)
    text = str(value)
    if "\n" in text or "\r" in text:
        text = text.replace("\r\n", " ").replace("\r", " ").replace("\n", " ")
    return text


def format_row(record: Mapping[str, Any]) -> str:
    """One CSV line (with its newline) of ``record`` in :data:`RECORD_FIELDS` order; missing fields are empty.

    A key outside :data:`RECORD_FIELDS` is an error (it would be silently lost otherwise).
    """
    extra = sorted(set(record) - set(RECORD_FIELDS))
    if extra:
        raise FormatError(f"record has fields outside RECORD_FIELDS: {', '.join(extra)}")
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_cell(record.get(f)) for f in RECORD_FIELDS])
    return buf.getvalue()


HEADER_LINE = ",".join(RECORD_FIELDS) + "\n"


@dataclass(frozen=True)
class ResultsFile:
    """What an existing results CSV holds: its complete rows (as text dicts) and whether its tail was cut."""

    path: Path
    rows: tuple[dict[str, str], ...]
    truncated_tail: bool

    @classmethod
    def read(cls, path: str | os.PathLike[str]) -> ResultsFile:
        """Read ``path`` tolerantly: a missing or empty file has no rows; a cut last line is ignored.

        Raises :class:`FormatError` if the header is not :data:`RECORD_FIELDS` or a complete line does not
        have one value per column (the file is not a results CSV written by mssbcr).
        """
        p = Path(path)
        try:
            data = p.read_bytes()
        except FileNotFoundError:
            return cls(p, (), False)
        text = data.decode("utf-8", errors="replace")
        truncated = bool(text) and not text.endswith("\n")
        if truncated:
            text = text[: text.rfind("\n") + 1]
        if not text:
            return cls(p, (), truncated)
        lines = text.splitlines(keepends=True)
        header = next(csv.reader([lines[0]]))
        if tuple(header) != RECORD_FIELDS:
            raise FormatError(
                f"{p}: not a mssbcr results CSV: header must be {','.join(RECORD_FIELDS)!r}, "
                f"got {','.join(header)!r}"
            )
        rows = []
        for lineno, values in enumerate(csv.reader(lines[1:]), start=2):
            if not values:
                continue
            if len(values) != len(RECORD_FIELDS):
                raise FormatError(
                    f"{p}: line {lineno} has {len(values)} values, expected {len(RECORD_FIELDS)}"
                )
            rows.append(dict(zip(RECORD_FIELDS, values, strict=True)))
        return cls(p, tuple(rows), truncated)

    def keys(self, *, with_errors: bool = True) -> set[Key]:
        """Keys of the rows; ``with_errors=False`` leaves out rows whose ``error`` is non-empty."""
        return {
            row_key(r, f"{self.path}") for r in self.rows if with_errors or not r.get("error")
        }

    def error_keys(self) -> set[Key]:
        """Keys that have a row with an error and no row without one."""
        return self.keys() - self.keys(with_errors=False)


class ResultsWriter:
    """Append rows to a results CSV, durably, one at a time. Use as a context manager.

    Opening repairs the file for appending: it writes the header into a new or empty file and removes a cut
    last line (see the module docstring). ``drop_keys`` rewrites the file atomically (temporary file +
    ``os.replace``) without the rows of those keys, so that a retried key ends up with exactly one row.
    """

    def __init__(self, path: str | os.PathLike[str], *, drop_keys: Iterable[Key] = ()) -> None:
        self.path = Path(path)
        existing = ResultsFile.read(self.path)  # validates the header and every complete line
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
        """Append one record (keys from :data:`RECORD_FIELDS`) and make it durable before returning."""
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
    p = Path(path)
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
    """The complete rows of a results CSV, as text dictionaries keyed by :data:`RECORD_FIELDS`."""
    return list(ResultsFile.read(path).rows)


__all__ = [
    "HEADER_LINE", "ResultsFile", "ResultsWriter", "format_row", "read_results", "results_lock", "row_key",
]
