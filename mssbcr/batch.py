"""Batch solving: many instances x seeds with one method, resumable, in parallel, one CSV row per run.

The pieces, each usable alone (``mssbcr solve`` is a few calls to them):

- :func:`make_tasks` turns files and folders into :class:`Task` objects (reading each instance once);
- :func:`check_params` refuses misspelt or out-of-range method parameters once, before a batch;
- :func:`run_task` solves one task and returns its CSV record; it never raises for a bad instance or a
  failing solver: the one-line error (:func:`error_message`) goes into the record's ``error`` column;
- an executor runs :func:`run_task` over the tasks: :class:`LocalExecutor` (processes, :mod:`mssbcr.executors`),
  or ``mssbcr.dask_executor.DaskExecutor`` (a Dask cluster), both with ``map_unordered(fn, tasks)`` and
  ``close()``;
- :func:`run_batch` skips the keys an existing results CSV already holds, runs the rest and appends each
  record as it arrives (flushed and ``fsync``-ed, see :mod:`mssbcr.csvio`).

:class:`Task`, its failure record and its solution file live in :mod:`mssbcr.task`, the executors in
:mod:`mssbcr.executors`, the signal handling in :mod:`mssbcr._signals`; their public names are importable
from here as well.

Resuming. A row's key is ``(instance, method, seed, time_limit, params)`` (:attr:`Task.key`, the settings
in their canonical text, see :func:`mssbcr.csvio.row_key`): rerunning with another ``--time-limit``,
other parameters or ``refine`` (method ``name+refine``) runs again into new rows of the same CSV. A row
*with an error* is not "done": by default a rerun retries its key, and the old error row is removed first
(atomically) so that each key keeps exactly one row, the latest attempt. ``retry_errors=False`` keeps
error rows as they are. A row without an error is never run or written again; a killed run loses at most
the rows still being computed. A CSV from before the ``stats`` column resumes as it is (its old rows keep
an empty ``stats``).

Interrupts. While :func:`run_batch` runs (in the main thread) it handles SIGINT and SIGTERM itself: the
first one marks the batch interrupted, every record that arrives after the mark is discarded (also one a
backend returned early because it caught the signal itself, as OR-Tools does), worker processes are
terminated, and :class:`BatchInterrupted` (a :class:`KeyboardInterrupt`) is raised with the rows written
so far; an interrupted run never gets a row, so rerunning resumes it. Worker processes ignore SIGINT (the
parent stops them) and exit by themselves when the parent process dies, even by ``kill -9``.

Solution files. With ``solutions_dir`` every run writes exactly one file directly inside that folder,
named by :func:`solution_file_name` (see :mod:`mssbcr.task`) and written atomically; the ``solution`` column
holds the path. A run whose file cannot be written is an error row (retried on resume).
"""

from __future__ import annotations

import json
import logging
import os
import signal
import sys
import time
import traceback
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import registry
from ._signals import StopSignals
from .csvio import Key, ResultsFile, ResultsWriter, params_text, results_lock, row_key, time_limit_text
from .exceptions import FormatError, InvalidParameterError, MssbcrError, error_message
from .executors import Executor, LocalExecutor
from .instance import InstanceWarning
from .io import INSTANCE_FORMAT, instance_from_dict, instance_to_dict, read_instance, solution_to_dict
from .params import check_int
from .solve import solve
from .task import (
    MAX_NAME_BYTES,
    Task,
    failure_record,
    one_line,
    record_method,
    solution_file_name,
    write_solution_file,
)

logger = logging.getLogger(__name__)

#: File suffixes picked up when a folder is searched (JSON instances and TOP text files).
INSTANCE_SUFFIXES = (".json", ".txt")


# ---------------------------------------------------------------------------------------------- tasks
def _find(paths: Iterable[str | Path], exclude: Iterable[str | Path]) -> dict[str, bool]:
    """``{path: found by searching a folder}`` (see :func:`find_instance_files`)."""
    excluded = [Path(e).resolve() for e in exclude]
    out: dict[str, bool] = {}
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found: list[str] = []
            for f in sorted(p.rglob("*")):
                rel = f.relative_to(p)
                if any(part.startswith(".") for part in rel.parts):
                    continue
                if f.suffix.lower() not in INSTANCE_SUFFIXES or not f.is_file():
                    continue
                if excluded and any(f.resolve().is_relative_to(e) for e in excluded):
                    continue
                found.append(str(f))
            if not found:
                raise FormatError(f"{p}: no instance files (*.json, *.txt) in this folder")
            for name in found:
                out.setdefault(name, True)
        elif p.exists():
            out[str(p)] = False  # named on the command line: always a task, whatever it holds
        else:
            raise FormatError(f"{p}: no such file or directory")
    return out


def find_instance_files(paths: Iterable[str | Path], *, exclude: Iterable[str | Path] = ()) -> list[str]:
    """The instance files named by ``paths``, in order, each once, as path strings.

    A file is taken whatever its suffix; a folder is searched recursively for ``*.json`` and ``*.txt``
    (sorted; hidden files and folders skipped; anything under an ``exclude`` folder skipped). A path that
    does not exist, or a folder without instance files, raises :class:`FormatError`. The strings are the
    paths as given, normalised by :class:`pathlib.Path` (``./a//b.json`` -> ``a/b.json``), so the same
    command line always gives the same keys. (:func:`make_tasks` also skips, in searched folders only,
    JSON files whose ``format`` tag is not an instance's, such as solution files.)
    """
    return list(_find(paths, exclude))


def _not_an_instance(path: str) -> str | None:
    """The ``format`` tag of a JSON file that declares another format than an instance's, else ``None``."""
    if not path.lower().endswith(".json"):
        return None
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8-sig"))
    except (OSError, ValueError):
        return None
    fmt = data.get("format") if isinstance(data, dict) else None
    if isinstance(fmt, str) and not fmt.startswith("mssbcr.instance"):
        return fmt
    return None


def _read_one(path: str) -> tuple[str | None, str | None]:
    """``(instance JSON text, None)`` or ``(None, one-line error)``."""
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always", InstanceWarning)
            inst = read_instance(path)
        for w in caught:
            logger.info("%s", w.message)
        return json.dumps(instance_to_dict(inst)), None
    except (MssbcrError, OSError) as exc:
        return None, error_message(exc)
    except Exception as exc:  # a reader bug must not stop the batch: the file gets an error row
        logger.debug("reading %s failed:\n%s", path, traceback.format_exc())
        return None, error_message(exc)


def make_tasks(
    paths: Iterable[str | Path],
    method: str,
    seeds: Sequence[int] = (0,),
    time_limit: float | None = None,
    refine: bool = False,
    params: dict | None = None,
    solutions_dir: str | Path | None = None,
) -> list[Task]:
    """One :class:`Task` per (instance file, seed), instance-major, seeds in the given order.

    ``paths`` are files and folders (see :func:`find_instance_files`). Each file is read once here; a file
    that cannot be read gives tasks with ``read_error`` set (they become error rows, the batch goes on).
    In a searched folder, a JSON file whose ``format`` tag is not an instance's (a solution file,
    ``mssbcr.solution.v1``) is skipped, with one log line per folder; a file named in ``paths`` always
    gives tasks. The method must be registered and installed (:class:`~mssbcr.UnknownMethodError`,
    :class:`~mssbcr.MissingDependencyError`); so must ``refine`` when ``refine=True``. With
    ``solutions_dir`` (created here), each task writes its solution to
    ``solutions_dir/<solution_file_name(...)>`` (see the module docstring).
    """
    for name in (method, "refine") if refine else (method,):
        spec = registry.get(name)
        if not spec.available:
            spec.load()  # raises MissingDependencyError naming the pip extra (before importing anything)
    seeds = list(dict.fromkeys(seeds))
    if not seeds:
        raise InvalidParameterError("seeds must hold at least one seed, got none")
    for s in seeds:
        check_int("seed", s, 0)
    params = dict(params or {})
    sol_dir = None if solutions_dir is None else Path(solutions_dir)
    if sol_dir is not None and sol_dir.exists() and not sol_dir.is_dir():  # else every row fails on it
        raise InvalidParameterError(f"solutions_dir must be a folder, got the file {str(sol_dir)!r}")
    files = _find(paths, exclude=[sol_dir] if sol_dir is not None else [])
    if sol_dir is not None:
        try:
            sol_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise InvalidParameterError(
                f"solutions_dir {str(sol_dir)!r} cannot be created: {exc.strerror or exc}"
            ) from None
    name = record_method(method, refine)
    tasks = []
    skipped: dict[str, int] = {}
    for path, searched in files.items():
        text, err = _read_one(path)
        if err is not None and searched:
            fmt = _not_an_instance(path)
            if fmt is not None:
                skipped[fmt] = skipped.get(fmt, 0) + 1
                continue
        for seed in seeds:
            sol_path = (
                None if sol_dir is None else str(sol_dir / solution_file_name(path, name, seed, time_limit, params))
            )
            tasks.append(
                Task(
                    instance=path,
                    instance_json=text,
                    read_error=err,
                    method=method,
                    seed=seed,
                    time_limit=time_limit,
                    refine=refine,
                    params=params,
                    solution_path=sol_path,
                )
            )
    if skipped:
        what = ", ".join(f"{n} {fmt!r}" for fmt, n in sorted(skipped.items()))
        logger.warning("skipped %d JSON file(s) that are not instances (%s)", sum(skipped.values()), what)
    if not tasks and skipped:
        raise FormatError("no instance files to solve: every JSON file found is a solution or another format")
    return tasks


# ---------------------------------------------------------------------------------------------- one run
#: At most this many distinct warnings of one run are kept (the ``warnings`` column).
MAX_WARNINGS = 10


def _warning_lines(caught: Sequence[warnings.WarningMessage]) -> list[str]:
    """One line per distinct warning, ``Category: message``, at most :data:`MAX_WARNINGS` (plus a count)."""
    lines = list(dict.fromkeys(f"{w.category.__name__}: {one_line(str(w.message))}" for w in caught))
    if len(lines) > MAX_WARNINGS:
        lines = [*lines[:MAX_WARNINGS], f"... and {len(lines) - MAX_WARNINGS} more warning(s)"]
    return lines


def run_task(task: Task) -> dict[str, Any]:
    """Solve one task with :func:`mssbcr.solve` and return its CSV record (:data:`mssbcr.csvio.FIELDS` keys).

    Never raises for a bad instance, bad parameters or a failing backend: the record then carries the
    one-line error (``error`` column) and empty result columns (a :class:`KeyboardInterrupt` is not a
    failure: it propagates). The ``instance`` column is the task's path, not the instance's name. With
    ``solution_path``, the solution is written there (:func:`write_solution_file`) before returning and the
    ``solution`` column holds that path; if it cannot be written the record is an error. Warnings the run
    raises are caught and returned in ``warnings``, a list of one-line texts (the CSV joins them with
    `` | ``); :func:`run_batch` also logs each, prefixed with the run.
    """
    start = time.perf_counter()
    if task.read_error is not None:
        return failure_record(task, task.read_error)
    sizes: dict[str, Any] = {}
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        warnings.simplefilter("ignore", InstanceWarning)  # already reported when the file was read
        try:
            inst = instance_from_dict(json.loads(task.instance_json or "null"), where=task.instance)
            sizes = {"num_nodes": inst.num_nodes, "num_agents": inst.num_agents}
            result = solve(
                inst, task.method, time_limit=task.time_limit, seed=task.seed, refine=task.refine, **task.params
            )
            written = ""
            if task.solution_path is not None and result.solution is not None:
                text = json.dumps(solution_to_dict(result.solution, inst.name)) + "\n"
                try:
                    written = str(write_solution_file(text, task.solution_path))
                except OSError as exc:
                    raise FormatError(
                        f"could not write the solution file {task.solution_path}: {exc.strerror or exc}"
                    ) from None
        except (MssbcrError, OSError) as exc:
            record = failure_record(task, error_message(exc), elapsed=time.perf_counter() - start, **sizes)
        except Exception as exc:  # a backend bug must not stop the batch: the run gets an error row
            logger.debug("%s failed:\n%s", task.key, traceback.format_exc())
            record = failure_record(task, error_message(exc), elapsed=time.perf_counter() - start, **sizes)
        else:
            record = result.to_record()
            record.update(
                instance=task.instance,
                method=task.name,
                params=params_text(task.params),
                time_limit=time_limit_text(task.time_limit),
                solution=written,
            )
    lines = _warning_lines(caught)
    if lines:
        record["warnings"] = lines
    return record


_PROBE_INSTANCE: dict[str, Any] = {
    "format": INSTANCE_FORMAT,
    "name": "parameter-check",
    "depots": [[0.0, 0.0]],
    "nodes": [[0.1, 0.0], [0.0, 0.1], [0.1, 0.1]],
    "rewards": [1.0, 2.0, 3.0],
    "agents": [{"start": 0, "end": 0, "budget": 1.0}, {"start": 0, "end": 0, "budget": 0.3}],
    "distances": None,
}


def check_params(method: str, params: dict | None, *, refine: bool = False, time_limit: float = 1.0) -> None:
    """Refuse parameters the method does not accept, once, before a batch: raises the backend's
    :class:`~mssbcr.InvalidParameterError` (``unknown parameter(s) for method 'x': ...``).

    It solves a tiny fixed instance (2 agents, 3 nodes) with ``params`` within ``time_limit`` and keeps only
    an :class:`~mssbcr.InvalidParameterError`; any other failure is left to the batch, where it becomes the
    rows' error. Without ``params`` there is nothing to check.
    """
    if not params:
        return
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        inst = instance_from_dict(_PROBE_INSTANCE, where="parameter check")
        try:
            solve(inst, method, time_limit=time_limit, seed=0, refine=refine, **params)
        except InvalidParameterError:
            raise
        except Exception:  # not the parameters' fault: the batch reports it per row
            logger.debug("parameter check of %r:\n%s", method, traceback.format_exc())


# ---------------------------------------------------------------------------------------------- batch
@dataclass(frozen=True)
class BatchSummary:
    """What :func:`run_batch` did.

    - ``total``: distinct keys asked for; ``skipped``: of those, already in the CSV and not rerun;
    - ``ran``: rows written by this call; ``failures``: ``(key, error)`` of those rows with an error;
    - ``failed``: keys whose row in the CSV now has an error (this call's failures, plus old error rows kept
      with ``retry_errors=False``).
    """

    out_csv: Path
    total: int
    skipped: int
    ran: int
    failed: int
    failures: tuple[tuple[Key, str], ...] = ()

    @property
    def ok(self) -> bool:
        return self.failed == 0

    def summary(self) -> str:
        text = f"{self.ran} row(s) written to {self.out_csv} ({self.skipped} of {self.total} already done"
        return text + (f", {self.failed} failed)" if self.failed else ")")


class BatchInterrupted(KeyboardInterrupt):
    """:func:`run_batch` was stopped by SIGINT or SIGTERM (``signum``); ``summary`` says what was written.
    No interrupted run has a row, so rerunning the batch resumes it."""

    def __init__(self, summary: BatchSummary, signum: int = signal.SIGINT) -> None:
        super().__init__(f"interrupted: {summary.summary()}")
        self.summary = summary
        self.signum = int(signum)

    @property
    def exit_code(self) -> int:
        """The conventional exit code: 128 + the signal number (130 for SIGINT, 143 for SIGTERM)."""
        return 128 + self.signum

    def message(self) -> str:
        """One line for people."""
        name = signal.Signals(self.signum).name
        s = self.summary
        return (
            f"interrupted ({name}): {s.ran} row(s) written to {s.out_csv} by this run, "
            f"{s.skipped + s.ran} of {s.total} done; rerun the same command to resume"
        )


@dataclass
class _Plan:
    """What one :func:`run_batch` call does and has done: the tasks still to run, the old error rows they
    replace, and the counts its :class:`BatchSummary` reports."""

    out_csv: Path
    total: int
    pending: list[Task]
    retried: set[Key]
    kept_errors: int
    ran: int = 0
    failures: list[tuple[Key, str]] = field(default_factory=list)

    @classmethod
    def of(cls, existing: ResultsFile, unique: dict[Key, Task], retry_errors: bool, out_csv: Path) -> _Plan:
        done = existing.keys(with_errors=not retry_errors)
        old_errors = existing.error_keys()
        pending = [t for k, t in unique.items() if k not in done]
        retried = {t.key for t in pending} & old_errors
        return cls(out_csv, len(unique), pending, retried, len((set(unique) & old_errors) - retried))

    def count(self, record: dict[str, Any]) -> None:
        """Count a record just written."""
        self.ran += 1
        if record.get("error"):
            self.failures.append((row_key(record), str(record["error"])))

    def summary(self) -> BatchSummary:
        return BatchSummary(
            out_csv=self.out_csv,
            total=self.total,
            skipped=self.total - len(self.pending),
            ran=self.ran,
            failed=len(self.failures) + self.kept_errors,
            failures=tuple(self.failures),
        )


def _log_warnings(record: dict[str, Any]) -> None:
    """Log the warnings of a run, one line each, prefixed with the run."""
    lines = record.get("warnings") or []
    if isinstance(lines, list | tuple):
        for line in lines:
            logger.warning(
                "%s (%s, seed %s): %s", record.get("instance"), record.get("method"), record.get("seed"), line
            )


def _run_pending(executor: Executor, plan: _Plan, out: Path, progress: bool) -> None:
    """Run ``plan.pending`` on ``executor`` and append each record to ``out`` as it arrives; a stop signal
    raises :class:`BatchInterrupted` (see the module docstring)."""
    from tqdm import tqdm

    stop = StopSignals()
    with (
        stop,
        ResultsWriter(out, drop_keys=plan.retried) as writer,
        tqdm(
            total=len(plan.pending), desc="solve", unit="run", file=sys.stderr, disable=not progress, dynamic_ncols=True
        ) as bar,
    ):
        try:
            if not plan.pending:
                return
            for record in executor.map_unordered(run_task, plan.pending):
                if stop.check():  # arrived after the mark (maybe cut short by the signal)
                    raise KeyboardInterrupt
                _log_warnings(record)
                with stop.held():  # written and counted together
                    writer.write(record)
                    plan.count(record)
                if record.get("error"):
                    bar.set_postfix(failed=len(plan.failures))
                bar.update(1)
                stop.arm()
        except KeyboardInterrupt:
            stop.check()
            signum = stop.signum if stop.signum is not None else signal.SIGINT
            stop.signum = signum  # from here on, another signal only counts (cleanup goes on)
            terminate = getattr(executor, "terminate", None)
            if callable(terminate):
                terminate()
            raise BatchInterrupted(plan.summary(), signum) from None


def run_batch(
    tasks: Iterable[Task],
    out_csv: str | Path,
    executor: Executor | None = None,
    progress: bool = True,
    *,
    retry_errors: bool = True,
) -> BatchSummary:
    """Run the tasks whose key ``out_csv`` does not hold yet and append their records as they finish.

    ``executor`` is an :class:`Executor` (default: a :class:`LocalExecutor` with one job, closed at
    the end; an executor passed in is left open, but its workers are terminated on an interrupt when it has
    ``terminate()``). ``progress`` shows a tqdm bar on stderr. Rows with an error are retried unless
    ``retry_errors=False`` (see the module docstring). Tasks with the same key are run once. ``out_csv`` is
    used through its real path (a symlink to a CSV in use is refused by the lock like the CSV itself).
    The warnings of each run are logged, one line each, prefixed with the run. SIGINT or SIGTERM stops the
    batch with :class:`BatchInterrupted` (see the module docstring).
    """
    out = Path(os.path.realpath(out_csv))
    unique: dict[Key, Task] = {}
    for t in tasks:
        unique.setdefault(t.key, t)
    with results_lock(out):  # one writer per file: a second batch would run the same keys again
        plan = _Plan.of(ResultsFile.read(out), unique, retry_errors, Path(out_csv))
        own = executor is None
        if executor is None:
            executor = LocalExecutor(1)
        try:
            _run_pending(executor, plan, out, progress)
        finally:
            if own:
                executor.close()
    return plan.summary()


__all__ = [
    "INSTANCE_SUFFIXES",
    "MAX_NAME_BYTES",
    "BatchInterrupted",
    "BatchSummary",
    "Executor",
    "LocalExecutor",
    "Task",
    "check_params",
    "error_message",
    "failure_record",
    "find_instance_files",
    "make_tasks",
    "record_method",
    "run_batch",
    "run_task",
    "solution_file_name",
    "write_solution_file",
]
