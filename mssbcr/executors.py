"""Where a batch's runs happen: the :class:`Executor` interface and :class:`LocalExecutor` (this machine, in
this process or in worker processes); ``mssbcr.dask_executor.DaskExecutor`` is the other one.

Worker processes ignore SIGINT (the parent, :func:`mssbcr.batch.run_batch`, handles it and stops them with
:meth:`LocalExecutor.terminate`) and exit by themselves when the parent process dies, even by ``kill -9``
(``prctl(PR_SET_PDEATHSIG)`` on Linux, and a thread watching ``os.getppid()`` everywhere).
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import logging
import multiprocessing
import os
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from typing import Protocol, runtime_checkable

from . import registry
from ._signals import ignore_sigint, sigint_ignored
from .exceptions import error_message
from .params import check_int
from .task import Task, failure_record


# ---------------------------------------------------------------------------------------------- workers
def _watch_parent(parent: int) -> None:
    """Exit this worker process when its parent ``parent`` is gone (the parent may die by ``kill -9``)."""
    while True:
        if os.getppid() != parent:
            os._exit(1)
        time.sleep(0.25)


def _init_worker(
    manual_specs: dict[str, registry.MethodSpec],
    log_level: int,
    parent: int | None = None,
    death_signal: bool = False,
) -> None:
    """Prepare a fresh worker process: see the methods registered programmatically in the parent, ignore
    SIGINT (the parent handles it and stops the workers), and exit when the parent ``parent`` dies
    (``prctl(PR_SET_PDEATHSIG)`` on Linux when ``death_signal``, and a thread watching ``os.getppid()``)."""
    for spec in manual_specs.values():
        registry.register(spec)
    logging.getLogger("mssbcr").setLevel(log_level)
    ignore_sigint()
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
        ignore_sigint()


# ---------------------------------------------------------------------------------------------- executors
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
                initargs=(registry.manual_specs(), logging.getLogger("mssbcr").getEffectiveLevel(), os.getpid(), main),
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
        with sigint_ignored():  # the workers spawned by these submits start with SIGINT ignored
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


__all__ = ["Executor", "LocalExecutor"]
