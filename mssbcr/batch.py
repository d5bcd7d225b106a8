"""Batch solving: many instances x seeds with one method, resumable, in parallel, one CSV row per run.

The pieces, each usable alone (``mssbcr solve`` is a few calls to them):

- :func:`make_tasks` turns files and folders into :class:`Task` objects (reading each instance once);
- :func:`run_task` solves one task and returns its CSV record; it never raises for a bad instance or a
  failing solver: the one-line error goes into the record's ``error`` column;
- an executor runs :func:`run_task` over the tasks: :class:`LocalExecutor` (processes), or
  ``mssbcr.dask_executor.DaskExecutor`` (a Dask cluster), both with ``map_unordered(fn, tasks)`` and
  ``close()``;
- :func:`run_batch` skips the keys an existing results CSV already holds, runs the rest and appends each
  record as it arrives (flushed and ``fsync``-ed, see :mod:`mssbcr.csvio`).

Resuming. A row's key is ``(instance, method, seed)`` (:attr:`Task.key`). A row *with an error* is not
"done": by default a rerun retries its key, and the old error row is removed first (atomically) so that each
key keeps exactly one row, the latest attempt. ``retry_errors=False`` keeps error rows as they are. A row
without an error is never run or written again; a killed run loses at most the rows still being computed.
Changing ``params`` or ``time_limit`` does not change the key: use another CSV for another configuration.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import logging
import math
import multiprocessing
import re
import sys
import time
import traceback
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from . import registry
from .csvio import Key, ResultsFile, ResultsWriter, results_lock
from .exceptions import FormatError, InvalidParameterError, MssbcrError
from .instance import InstanceWarning
from .io import instance_from_dict, instance_to_dict, read_instance, write_solution
from .solve import solve

logger = logging.getLogger(__name__)

#: Keywords of :func:`mssbcr.solve` itself, which a task sets from its own fields.
_RESERVED_PARAMS = frozenset({"instance", "method", "time_limit", "seed", "refine", "initial"})

#: File suffixes picked up when a folder is searched (JSON instances and TOP text files).
INSTANCE_SUFFIXES = (".json", ".txt")


def _one_line(text: str) -> str:
    return " ".join(text.split())


def error_message(exc: BaseException) -> str:
    """The one-line text of ``exc`` for the ``error`` column: mssbcr errors as they are, others with their
    type name (``ZeroDivisionError: division by zero``)."""
    msg = _one_line(str(exc))
    if isinstance(exc, MssbcrError):
        return msg or type(exc).__name__
    return f"{type(exc).__name__}: {msg}" if msg else type(exc).__name__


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
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidParameterError(f"Task.seed must be an integer >= 0, got {self.seed!r}")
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
        """``(instance, method, seed)`` as written in the CSV (method ``name+refine`` with ``refine``)."""
        return (self.instance, self.name, self.seed)

    @property
    def name(self) -> str:
        """The CSV ``method`` text: ``label`` if set, else ``method`` or ``method+refine``."""
        return self.label if self.label is not None else record_method(self.method, self.refine)


# ---------------------------------------------------------------------------------------------- tasks
def find_instance_files(
    paths: Iterable[str | Path], *, exclude: Iterable[str | Path] = ()
) -> list[str]:
    """The instance files named by ``paths``, in order, each once, as path strings.

    A file is taken whatever its suffix; a folder is searched recursively for ``*.json`` and ``*.txt``
    (sorted; hidden files and folders skipped; anything under an ``exclude`` folder skipped). A path that
    does not exist, or a folder without instance files, raises :class:`FormatError`. The strings are the
    paths as given, normalised by :class:`pathlib.Path` (``./a//b.json`` -> ``a/b.json``), so the same
    command line always gives the same keys.
    """
    excluded = [Path(e).resolve() for e in exclude]
    out: dict[str, None] = {}
    for raw in paths:
        p = Path(raw)
        if p.is_dir():
            found = []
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
            out.update(dict.fromkeys(found))
        elif p.exists():
            out[str(p)] = None
        else:
            raise FormatError(f"{p}: no such file or directory")
    return list(out)


def _solution_file(solutions_dir: Path, instance: str, method: str, seed: int) -> str:
    stem = str(Path(instance).with_suffix("")).lstrip("/\\")
    flat = re.sub(r"[^A-Za-z0-9._+-]+", "__", stem.replace("..", "up"))
    return str(solutions_dir / f"{flat}.{method}.s{seed}.json")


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
    The method must be registered and installed (:class:`~mssbcr.UnknownMethodError`,
    :class:`~mssbcr.MissingDependencyError`); so must ``refine`` when ``refine=True``. With
    ``solutions_dir``, each task writes its solution to
    ``solutions_dir/<instance path, flattened>.<method>.s<seed>.json``.
    """
    for name in (method, "refine") if refine else (method,):
        spec = registry.get(name)
        if not spec.available:
            spec.load()  # raises MissingDependencyError naming the pip extra (before importing anything)
    seeds = list(dict.fromkeys(seeds))
    if not seeds:
        raise InvalidParameterError("seeds must hold at least one seed, got none")
    for s in seeds:
        if isinstance(s, bool) or not isinstance(s, int) or s < 0:
            raise InvalidParameterError(f"seed must be an integer >= 0, got {s!r}")
    params = dict(params or {})
    sol_dir = None if solutions_dir is None else Path(solutions_dir)
    if sol_dir is not None and sol_dir.exists() and not sol_dir.is_dir():  # else every row fails on it
        raise InvalidParameterError(f"solutions_dir must be a folder, got the file {str(sol_dir)!r}")
    files = find_instance_files(paths, exclude=[sol_dir] if sol_dir is not None else [])
    name = record_method(method, refine)
    tasks = []
    for path in files:
        text, err = _read_one(path)
        for seed in seeds:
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
                    solution_path=None if sol_dir is None else _solution_file(sol_dir, path, name, seed),
                )
            )
    return tasks


# ---------------------------------------------------------------------------------------------- one run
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
        "error": _one_line(message) or "unknown error",
        "params": json.dumps(task.params, sort_keys=True, default=str) if task.params else "",
    }


def run_task(task: Task) -> dict[str, Any]:
    """Solve one task with :func:`mssbcr.solve` and return its CSV record (:data:`RECORD_FIELDS` keys).

    Never raises for a bad instance, bad parameters or a failing backend: the record then carries the
    one-line error (``error`` column) and empty result columns. The ``instance`` column is the task's path,
    not the instance's name. With ``solution_path``, the solution is written there (JSON) before returning.
    """
    start = time.perf_counter()
    if task.read_error is not None:
        return failure_record(task, task.read_error)
    sizes: dict[str, Any] = {}
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", InstanceWarning)  # already reported when the file was read
            inst = instance_from_dict(json.loads(task.instance_json or "null"), where=task.instance)
        sizes = {"num_nodes": inst.num_nodes, "num_agents": inst.num_agents}
        result = solve(
            inst, task.method, time_limit=task.time_limit, seed=task.seed, refine=task.refine, **task.params
        )
        if task.solution_path is not None and result.solution is not None:
            write_solution(result.solution, task.solution_path, inst.name)
    except (MssbcrError, OSError) as exc:
        return failure_record(task, error_message(exc), elapsed=time.perf_counter() - start, **sizes)
    except Exception as exc:  # a backend bug must not stop the batch: the run gets an error row
        logger.debug("%s failed:\n%s", task.key, traceback.format_exc())
        return failure_record(task, error_message(exc), elapsed=time.perf_counter() - start, **sizes)
    record = result.to_record()
    record["instance"] = task.instance
    record["method"] = task.name
    return record


# ---------------------------------------------------------------------------------------------- executors
def _init_worker(manual_specs: dict[str, registry.MethodSpec], log_level: int) -> None:
    """Make a fresh worker process see the methods registered programmatically in the parent."""
    for spec in manual_specs.values():
        registry.register(spec)
    logging.getLogger("mssbcr").setLevel(log_level)


class LocalExecutor:
    """Run tasks on this machine: in this process (``jobs=1``) or in ``jobs`` worker processes.

    Workers are started with ``spawn`` (safe with the threads numba, torch and tqdm start) and see the
    methods registered with :func:`mssbcr.registry.register` in the parent. Each worker runs one task at a
    time; set ``OMP_NUM_THREADS=1`` in the environment to keep ``jobs`` workers from oversubscribing cores.
    As always with ``spawn``, a script that uses ``jobs > 1`` needs the ``if __name__ == "__main__":``
    guard (the workers import the main module); the ``mssbcr`` command and notebooks need nothing.
    """

    def __init__(self, jobs: int = 1) -> None:
        if isinstance(jobs, bool) or not isinstance(jobs, int) or jobs < 1:
            raise InvalidParameterError(f"jobs must be an integer >= 1, got {jobs!r}")
        self.jobs = jobs
        self._pool: cf.ProcessPoolExecutor | None = None

    def _get_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            self._pool = cf.ProcessPoolExecutor(
                max_workers=self.jobs,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker,
                initargs=(dict(registry._MANUAL), logging.getLogger("mssbcr").getEffectiveLevel()),
            )
        return self._pool

    def map_unordered(self, fn: Callable[[Task], dict], tasks: Iterable[Task]) -> Iterator[dict]:
        """Yield ``fn(task)`` for every task, in completion order (task order when ``jobs=1``).

        ``fn`` returns a record (normally :func:`run_task`). If a worker process dies (killed for memory, a
        crash in native code), the tasks it took down come back as :func:`failure_record` rows.
        """
        tasks = list(tasks)
        if self.jobs == 1:
            for t in tasks:
                yield fn(t)
            return
        pool = self._get_pool()
        futures = {pool.submit(fn, t): t for t in tasks}
        broken = False
        try:
            for fut in cf.as_completed(futures):
                try:
                    yield fut.result()
                except cf.process.BrokenProcessPool as exc:
                    broken = True
                    yield failure_record(futures[fut], f"worker process died ({error_message(exc)})")
        finally:
            for fut in futures:
                fut.cancel()
            if broken:  # the pool is unusable now; the next call starts a fresh one
                pool.shutdown(wait=False, cancel_futures=True)
                self._pool = None

    def close(self) -> None:
        if self._pool is not None:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self._pool = None

    def __enter__(self) -> LocalExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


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


def run_batch(
    tasks: Iterable[Task],
    out_csv: str | Path,
    executor: Any = None,
    progress: bool = True,
    *,
    retry_errors: bool = True,
) -> BatchSummary:
    """Run the tasks whose key ``out_csv`` does not hold yet and append their records as they finish.

    ``executor`` has ``map_unordered(fn, tasks)`` (default: a :class:`LocalExecutor` with one job, closed at
    the end; an executor passed in is left open). ``progress`` shows a tqdm bar on stderr. Rows with an
    error are retried unless ``retry_errors=False`` (see the module docstring). Tasks with the same key are
    run once.
    """
    out = Path(out_csv)
    unique: dict[Key, Task] = {}
    for t in tasks:
        unique.setdefault(t.key, t)
    with results_lock(out):  # one writer per file: a second batch would run the same keys again
        existing = ResultsFile.read(out)
        done = existing.keys(with_errors=not retry_errors)
        old_errors = existing.error_keys()
        pending = [t for k, t in unique.items() if k not in done]
        retried = {t.key for t in pending} & old_errors
        kept_errors = len((set(unique) & old_errors) - retried)
        own = executor is None
        if own:
            executor = LocalExecutor(1)
        failures: list[tuple[Key, str]] = []
        ran = 0
        try:
            from tqdm import tqdm

            with (
                ResultsWriter(out, drop_keys=retried) as writer,
                tqdm(
                    total=len(pending), desc="solve", unit="run", file=sys.stderr, disable=not progress,
                    dynamic_ncols=True,
                ) as bar,
            ):
                if pending:
                    for record in executor.map_unordered(run_task, pending):
                        writer.write(record)
                        ran += 1
                        if record.get("error"):
                            failures.append(((str(record["instance"]), str(record["method"]),
                                              int(record["seed"])), str(record["error"])))
                            bar.set_postfix(failed=len(failures))
                        bar.update(1)
        finally:
            if own:
                executor.close()
    return BatchSummary(
        out_csv=out,
        total=len(unique),
        skipped=len(unique) - len(pending),
        ran=ran,
        failed=len(failures) + kept_errors,
        failures=tuple(failures),
    )


__all__ = [
    "INSTANCE_SUFFIXES",
    "BatchSummary",
    "LocalExecutor",
    "Task",
    "error_message",
    "failure_record",
    "find_instance_files",
    "make_tasks",
    "record_method",
    "run_batch",
    "run_task",
]
