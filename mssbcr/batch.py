"""Batch solving: many instances x seeds with one method, resumable, in parallel, one CSV row per run.

The pieces, each usable alone (``mssbcr solve`` is a few calls to them):

- :func:`make_tasks` turns files and folders into :class:`Task` objects (reading each instance once);
- :func:`check_params` refuses misspelt or out-of-range method parameters once, before a batch;
- :func:`run_task` solves one task and returns its CSV record; it never raises for a bad instance or a
  failing solver: the one-line error goes into the record's ``error`` column;
- an executor runs :func:`run_task` over the tasks: :class:`LocalExecutor` (processes), or
  ``mssbcr.dask_executor.DaskExecutor`` (a Dask cluster), both with ``map_unordered(fn, tasks)`` and
  ``close()``;
- :func:`run_batch` skips the keys an existing results CSV already holds, runs the rest and appends each
  record as it arrives (flushed and ``fsync``-ed, see :mod:`mssbcr.csvio`).

Resuming. A row's key is ``(instance, method, seed, time_limit, params)`` (:attr:`Task.key`, the settings
in their canonical text, see :func:`mssbcr.csvio.row_key`): rerunning with another ``--time-limit``,
other parameters or ``refine`` (method ``name+refine``) runs again into new rows of the same CSV. A row
*with an error* is not "done": by default a rerun retries its key, and the old error row is removed first
(atomically) so that each key keeps exactly one row, the latest attempt. ``retry_errors=False`` keeps
error rows as they are. A row without an error is never run or written again; a killed run loses at most
the rows still being computed.

Interrupts. While :func:`run_batch` runs (in the main thread) it handles SIGINT and SIGTERM itself: the
first one marks the batch interrupted, every record that arrives after the mark is discarded (also one a
backend returned early because it caught the signal itself, as OR-Tools does), worker processes are
terminated, and :class:`BatchInterrupted` (a :class:`KeyboardInterrupt`) is raised with the rows written
so far; an interrupted run never gets a row, so rerunning resumes it. Worker processes ignore SIGINT (the
parent stops them) and exit by themselves when the parent process dies, even by ``kill -9``.

Solution files. With ``solutions_dir`` every run writes exactly one file directly inside that folder,
named by :func:`solution_file_name`: ``<instance path, sanitised>.<method>.s<seed>.<hash>.json``, where
the readable part is the instance path as given, without its suffix, keeping Unicode letters, digits and
``._+-`` (any other run of characters becomes one ``_``; a path too long for a name of at most 200 bytes
keeps its end), and ``<hash>`` is the first 12 hex digits of the SHA-256 of the exact
``[instance path, method, seed, time_limit, params]`` (JSON), so different runs never share a file. Files
are written atomically (a temporary file in the folder, then ``os.replace``, which replaces a symlink
planted under that name rather than following it); the ``solution`` column holds the path. A run whose
file cannot be written is an error row (retried on resume).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import hashlib
import json
import logging
import math
import multiprocessing
import os
import re
import secrets
import signal
import sys
import threading
import time
import traceback
import warnings
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Protocol, runtime_checkable

from . import registry
from .csvio import Key, ResultsFile, ResultsWriter, params_text, results_lock, row_key, time_limit_text
from .exceptions import FormatError, InvalidParameterError, MssbcrError
from .instance import InstanceWarning
from .io import INSTANCE_FORMAT, instance_from_dict, instance_to_dict, read_instance, solution_to_dict
from .params import check_int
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
        check_int("Task.seed", self.seed, 0)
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
        """``(instance, method, seed, time_limit, params)`` as written in the CSV (method ``name+refine``
        with ``refine``; ``time_limit`` and ``params`` as :func:`mssbcr.csvio.row_key` reads them back)."""
        return (self.instance, self.name, self.seed, time_limit_text(self.time_limit), params_text(self.params))

    @property
    def name(self) -> str:
        """The CSV ``method`` text: ``label`` if set, else ``method`` or ``method+refine``."""
        return self.label if self.label is not None else record_method(self.method, self.refine)


# ---------------------------------------------------------------------------------------------- tasks
def _find(paths: Iterable[str | Path], exclude: Iterable[str | Path]) -> dict[str, bool]:
    """``{path: found by searching a folder}`` (see :func:`find_instance_files`)."""
    excluded = [Path(e).resolve() for e in exclude]
    out: dict[str, bool] = {}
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
            for f in found:
                out.setdefault(f, True)
        elif p.exists():
            out[str(p)] = False  # named on the command line: always a task, whatever it holds
        else:
            raise FormatError(f"{p}: no such file or directory")
    return out


def find_instance_files(
    paths: Iterable[str | Path], *, exclude: Iterable[str | Path] = ()
) -> list[str]:
    """The instance files named by ``paths``, in order, each once, as path strings.

    A file is taken whatever its suffix; a folder is searched recursively for ``*.json`` and ``*.txt``
    (sorted; hidden files and folders skipped; anything under an ``exclude`` folder skipped). A path that
    does not exist, or a folder without instance files, raises :class:`FormatError`. The strings are the
    paths as given, normalised by :class:`pathlib.Path` (``./a//b.json`` -> ``a/b.json``), so the same
    command line always gives the same keys. (:func:`make_tasks` also skips, in searched folders only,
    JSON files whose ``format`` tag is not an instance's, such as solution files.)
    """
    return list(_find(paths, exclude))


_UNSAFE_NAME = re.compile(r"[^\w.+-]+")  # \w: Unicode letters and digits, and "_"

#: The longest solution file name, in UTF-8 bytes (file systems allow 255).
MAX_NAME_BYTES = 200


def _clip(text: str, max_bytes: int) -> str:
    """``text`` cut to at most ``max_bytes`` UTF-8 bytes, at a character boundary."""
    return text.encode("utf-8")[: max(max_bytes, 0)].decode("utf-8", errors="ignore")


def solution_file_name(
    instance: str, method: str, seed: int, time_limit: float | None = None, params: dict | None = None
) -> str:
    """The file name of one run's solution (see the module docstring): readable, at most
    :data:`MAX_NAME_BYTES` bytes, and different for every ``(instance, method, seed, time_limit, params)``."""
    exact = json.dumps([instance, method, seed, time_limit_text(time_limit), params_text(params)])
    digest = hashlib.sha256(exact.encode("utf-8", errors="surrogatepass")).hexdigest()[:12]
    stem = instance[: -len(Path(instance).suffix)] if Path(instance).suffix else instance
    readable = _UNSAFE_NAME.sub("_", stem).strip("._") or "instance"
    tail = f".{_clip(_UNSAFE_NAME.sub('_', method), 40)}.s{str(seed)[:24]}.{digest}.json"
    room = MAX_NAME_BYTES - len(tail.encode("utf-8"))
    kept = readable.encode("utf-8")[-room:].decode("utf-8", errors="ignore").lstrip("._") or "instance"
    return kept + tail  # a path too long keeps its end: the file name and the folders nearest to it


def write_solution_file(text: str, path: str | Path) -> Path:
    """Write ``text`` to ``path`` atomically: a temporary file in the same folder (created with
    ``O_EXCL | O_NOFOLLOW``), flushed and ``fsync``-ed, then moved over ``path`` with ``os.replace``, which
    replaces a symlink standing there instead of writing through it. The folder is created if missing. Raises
    ``OSError``."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    tmp = p.with_name(f".{_clip(p.name, 150)}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    fd = os.open(tmp, flags, 0o644)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, p)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
    return p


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
            sol_path = None if sol_dir is None else str(
                sol_dir / solution_file_name(path, name, seed, time_limit, params)
            )
            tasks.append(Task(instance=path, instance_json=text, read_error=err, method=method, seed=seed,
                              time_limit=time_limit, refine=refine, params=params, solution_path=sol_path))
    if skipped:
        what = ", ".join(f"{n} {fmt!r}" for fmt, n in sorted(skipped.items()))
        logger.warning("skipped %d JSON file(s) that are not instances (%s)", sum(skipped.values()), what)
    if not tasks and skipped:
        raise FormatError("no instance files to solve: every JSON file found is a solution or another format")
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
        "params": params_text(task.params),
        "time_limit": time_limit_text(task.time_limit),
    }


#: At most this many distinct warnings of one run are kept (the ``warnings`` column).
MAX_WARNINGS = 10


def _warning_lines(caught: Sequence[warnings.WarningMessage]) -> list[str]:
    """One line per distinct warning, ``Category: message``, at most :data:`MAX_WARNINGS` (plus a count)."""
    lines = list(dict.fromkeys(f"{w.category.__name__}: {_one_line(str(w.message))}" for w in caught))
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
            record.update(instance=task.instance, method=task.name, params=params_text(task.params),
                          time_limit=time_limit_text(task.time_limit), solution=written)
    lines = _warning_lines(caught)
    if lines:
        record["warnings"] = lines
    return record


_PROBE_INSTANCE: dict[str, Any] = {
    "format": INSTANCE_FORMAT, "name": "parameter-check", "depots": [[0.0, 0.0]],
    "nodes": [[0.1, 0.0], [0.0, 0.1], [0.1, 0.1]], "rewards": [1.0, 2.0, 3.0],
    "agents": [{"start": 0, "end": 0, "budget": 1.0}, {"start": 0, "end": 0, "budget": 0.3}], "distances": None,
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


# ---------------------------------------------------------------------------------------------- executors
def _watch_parent(parent: int) -> None:
    """Exit this worker process when its parent ``parent`` is gone (the parent may die by ``kill -9``)."""
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(0.25)


def _init_worker(
    manual_specs: dict[str, registry.MethodSpec], log_level: int, parent: int | None = None,
    death_signal: bool = False,
) -> None:
    """Prepare a fresh worker process: see the methods registered programmatically in the parent, ignore
    SIGINT (the parent handles it and stops the workers), and exit when the parent ``parent`` dies
    (``prctl(PR_SET_PDEATHSIG)`` on Linux when ``death_signal``, and a thread watching ``os.getppid()``)."""
    for spec in manual_specs.values():
        registry.register(spec)
    logging.getLogger("mssbcr").setLevel(log_level)
    with contextlib.suppress(ValueError, OSError):
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    if parent is None:
        return
    if death_signal and sys.platform.startswith("linux"):
        with contextlib.suppress(Exception):  # best effort: the watcher thread below covers the rest
            import ctypes

            libc = ctypes.CDLL(None, use_errno=True)
            libc.prctl(1, int(signal.SIGKILL), 0, 0, 0)  # PR_SET_PDEATHSIG = 1
    if os.getppid() != parent:  # the parent died before the line above
        os._exit(1)
    threading.Thread(target=_watch_parent, args=(parent,), name="mssbcr-parent-watch", daemon=True).start()


def _in_worker(fn: Callable[[Task], dict], task: Task) -> dict:
    """Run ``fn(task)`` in a worker, ignoring SIGINT again afterwards (a backend such as OR-Tools resets its
    handler to the default, which would let the next Ctrl-C kill the worker mid-write)."""
    try:
        return fn(task)
    finally:
        with contextlib.suppress(ValueError, OSError):
            signal.signal(signal.SIGINT, signal.SIG_IGN)


@runtime_checkable
class Executor(Protocol):
    """Where a batch's runs happen: :class:`LocalExecutor` (this machine) and
    :class:`mssbcr.dask_executor.DaskExecutor` (a Dask cluster) both are one; so is anything with these
    methods. ``map_unordered`` yields ``fn(task)`` for every task in completion order (a task whose worker
    died comes back as a :func:`failure_record`); ``terminate`` stops the workers at once, dropping what they
    run (on an interrupt); ``close`` releases them after a batch."""

    def map_unordered(self, fn: Callable[[Task], dict], tasks: Iterable[Task]) -> Iterator[dict]: ...

    def terminate(self) -> None: ...

    def close(self) -> None: ...


@contextlib.contextmanager
def _sigint_ignored() -> Iterator[None]:
    """Ignore SIGINT in this process for the block (main thread only).

    A worker process spawned in the block inherits the ignored disposition (it survives ``exec``, and Python
    keeps an ignored SIGINT), so a Ctrl-C that lands while the worker is still importing cannot print a
    ``KeyboardInterrupt`` traceback from it; the worker's initializer then ignores SIGINT for good. The block
    only starts processes (milliseconds each); a Ctrl-C inside it is ignored, and the next one stops the batch.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)


class LocalExecutor:
    """Run tasks on this machine: in this process (``jobs=1``) or in ``jobs`` worker processes.

    Workers are started with ``spawn`` (safe with the threads numba, torch and tqdm start) and see the
    methods registered with :func:`mssbcr.registry.register` in the parent. Each worker runs one task at a
    time; set ``OMP_NUM_THREADS=1`` in the environment to keep ``jobs`` workers from oversubscribing cores.
    Workers ignore SIGINT and exit by themselves when the parent process dies (see the module docstring);
    :meth:`terminate` stops them at once. As always with ``spawn``, a script that uses ``jobs > 1`` needs
    the ``if __name__ == "__main__":`` guard (the workers import the main module); the ``mssbcr`` command
    and notebooks need nothing.
    """

    def __init__(self, jobs: int = 1) -> None:
        check_int("jobs", jobs, 1)
        self.jobs = jobs
        self._pool: cf.ProcessPoolExecutor | None = None

    def _get_pool(self) -> cf.ProcessPoolExecutor:
        if self._pool is None:
            # PR_SET_PDEATHSIG fires when the *thread* that started the worker ends: only from the main thread
            main = threading.current_thread() is threading.main_thread()
            self._pool = cf.ProcessPoolExecutor(
                max_workers=self.jobs,
                mp_context=multiprocessing.get_context("spawn"),
                initializer=_init_worker,
                initargs=(registry.manual_specs(), logging.getLogger("mssbcr").getEffectiveLevel(), os.getpid(),
                          main),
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
        with _sigint_ignored():  # the workers spawned by these submits start with SIGINT ignored
            pool = self._get_pool()
            futures = {pool.submit(_in_worker, fn, t): t for t in tasks}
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

    def terminate(self) -> None:
        """Stop the worker processes now (SIGTERM, then SIGKILL after 5 s), dropping the tasks they run."""
        pool, self._pool = self._pool, None
        if pool is None:
            return
        procs = list(getattr(pool, "_processes", {}).values())  # CPython's pid -> Process map
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        deadline = time.monotonic() + 5.0
        for proc in procs:
            with contextlib.suppress(Exception):
                proc.join(max(deadline - time.monotonic(), 0.0))
                if proc.is_alive():
                    proc.kill()
                    proc.join(1.0)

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


class _StopSignals:
    """While active (main thread only): the first SIGINT/SIGTERM sets ``signum`` and raises
    :class:`KeyboardInterrupt`; later ones only count. A wakeup pipe (:func:`signal.set_wakeup_fd`) also
    sees a signal that a backend caught with a handler of its own and swallowed; :meth:`check` reads it."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.signum: int | None = None
        self._held = self._deferred = False
        self._old: dict[int, Any] = {}
        self._pipe: tuple[int, int] | None = None
        self._old_fd = -1

    def __enter__(self) -> _StopSignals:
        if threading.current_thread() is not threading.main_thread():
            return self  # signal handlers can only be set in the main thread: default behaviour there
        r, w = os.pipe()
        os.set_blocking(r, False)
        os.set_blocking(w, False)
        try:
            self._old_fd = signal.set_wakeup_fd(w, warn_on_full_buffer=False)
        except ValueError:
            os.close(r)
            os.close(w)
        else:
            self._pipe = (r, w)
        self._old = {s: signal.getsignal(s) for s in self.SIGNALS}
        self.arm()
        return self

    def _handler(self, signum: int, frame: Any) -> None:
        if self.signum is None:
            self.signum = signum
            if self._held:
                self._deferred = True
                return
            raise KeyboardInterrupt

    @contextlib.contextmanager
    def held(self) -> Iterator[None]:
        """A block a stop signal does not cut: one arriving inside it is raised (as :class:`KeyboardInterrupt`)
        when the block ends, so a row is written *and* counted, or neither."""
        self._held, self._deferred = True, False
        try:
            yield
        finally:
            self._held = False
        if self._deferred:
            self._deferred = False
            raise KeyboardInterrupt

    def arm(self) -> None:
        """(Re)install the handlers: a backend such as OR-Tools resets SIGINT to the default after solving."""
        for s in self._old:
            with contextlib.suppress(ValueError, OSError):
                signal.signal(s, self._handler)

    def check(self) -> bool:
        """Whether a stop signal arrived (also one a backend swallowed)."""
        if self._pipe is not None:
            with contextlib.suppress(BlockingIOError, InterruptedError, OSError):
                while data := os.read(self._pipe[0], 512):
                    for b in data:
                        if b in self.SIGNALS and self.signum is None:
                            self.signum = b
        return self.signum is not None

    def __exit__(self, *exc: object) -> None:
        for s, old in self._old.items():
            with contextlib.suppress(ValueError, OSError, TypeError):
                signal.signal(s, old if old is not None else signal.SIG_DFL)
        if self._pipe is not None:
            with contextlib.suppress(ValueError):
                signal.set_wakeup_fd(self._old_fd)
            for fd in self._pipe:
                with contextlib.suppress(OSError):
                    os.close(fd)
            self._pipe = None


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
    shown = Path(out_csv)
    out = Path(os.path.realpath(out_csv))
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

        def summary() -> BatchSummary:
            return BatchSummary(out_csv=shown, total=len(unique), skipped=len(unique) - len(pending), ran=ran,
                                failed=len(failures) + kept_errors, failures=tuple(failures))

        stop = _StopSignals()
        try:
            from tqdm import tqdm

            with (
                stop,
                ResultsWriter(out, drop_keys=retried) as writer,
                tqdm(
                    total=len(pending), desc="solve", unit="run", file=sys.stderr, disable=not progress,
                    dynamic_ncols=True,
                ) as bar,
            ):
                try:
                    if pending:
                        for record in executor.map_unordered(run_task, pending):
                            if stop.check():  # arrived after the mark (maybe cut short by the signal)
                                raise KeyboardInterrupt
                            lines = record.get("warnings") or []
                            if isinstance(lines, list | tuple):
                                for line in lines:
                                    logger.warning("%s (%s, seed %s): %s", record.get("instance"),
                                                   record.get("method"), record.get("seed"), line)
                            with stop.held():  # written and counted together
                                writer.write(record)
                                ran += 1
                                if record.get("error"):
                                    failures.append((row_key(record), str(record["error"])))
                            if record.get("error"):
                                bar.set_postfix(failed=len(failures))
                            bar.update(1)
                            stop.arm()
                except KeyboardInterrupt:
                    stop.check()
                    signum = stop.signum if stop.signum is not None else signal.SIGINT
                    stop.signum = signum  # from here on, another signal only counts (cleanup goes on)
                    terminate = getattr(executor, "terminate", None)
                    if callable(terminate):
                        terminate()
                    raise BatchInterrupted(summary(), signum) from None
        finally:
            if own:
                executor.close()
    return summary()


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
