"""Batch solving on a Dask cluster: the drop-in alternative to :class:`mssbcr.batch.LocalExecutor`.

:class:`DaskExecutor` has the executor interface :func:`mssbcr.batch.run_batch` expects
(``map_unordered(fn, tasks)`` yields one record per task as tasks complete, ``close()``) and sends one task
per instance to the workers of a ``dask.distributed`` cluster::

    from mssbcr.batch import run_batch
    from mssbcr.dask_executor import DaskExecutor

    with DaskExecutor("tcp://scheduler:8786") as ex:  # or DaskExecutor() for a LocalCluster
        run_batch(tasks, "results.csv", executor=ex)

What travels and what comes back:

- Each task travels with its instance as JSON (:attr:`mssbcr.batch.Task.instance_json`, read on the
  client by :func:`mssbcr.batch.make_tasks`), so workers need no access to the instance files.
- A task that asks for a solution file (``Task.solution_path``) writes it on the worker into a private
  temporary folder; the text comes back with the record and the *client* writes ``solution_path``
  (atomically, never through a symlink; a file it cannot write makes the row an error). Workers need no
  shared file system at all.
- Warnings a run raises on a worker come back in the record's ``warnings`` (see
  :func:`mssbcr.batch.run_task`); :func:`mssbcr.batch.run_batch` logs them one line each.
- The workers of the LocalCluster it starts ignore SIGINT (Ctrl-C reaches the whole process group; the
  client handles it and stops them), so no worker prints a ``KeyboardInterrupt`` traceback.
- On SIGINT/SIGTERM in the client, :func:`mssbcr.batch.run_batch` stops consuming, the tasks still in
  flight are cancelled on the cluster and their results are discarded (no row), so a rerun resumes them.
- Methods registered programmatically on the client (:func:`mssbcr.registry.register`) travel with each
  task and are registered on the worker before it runs, as :class:`~mssbcr.batch.LocalExecutor` does.
- Workers need ``mssbcr`` (and the extras of the methods in the batch) installed, the same version as the
  client: tasks are pickled by reference to :func:`mssbcr.batch.run_task`.

Failures:

- A worker that dies (killed, out of memory, node lost) has its tasks rescheduled on other workers by the
  scheduler. With the :class:`~distributed.LocalCluster` this executor starts itself, ``retries`` is the
  number of worker deaths one task may cause before it is given up (the scheduler's ``allowed_failures``);
  on an external cluster that number is the cluster's own ``distributed.scheduler.allowed-failures`` setting
  (default 3), and ``retries`` covers exceptions raised by the task itself. The LocalCluster's scheduler
  also runs with ``distributed.scheduler.worker-saturation: 1.0`` (a worker holds only the tasks it runs),
  so that a task merely queued on a dying worker is not counted as one of its suspects; set the same on an
  external scheduler (``DASK_DISTRIBUTED__SCHEDULER__WORKER_SATURATION=1.0``) for the same behaviour.
- A task given up (a :class:`~distributed.KilledWorker`, or an exception still raised after its retries)
  yields :func:`mssbcr.batch.failure_record` (the ``error`` column says why), so the CSV gets a row for
  every instance; :func:`mssbcr.batch.run_batch` retries error rows on the next run.
- A task yields at most once per :meth:`DaskExecutor.map_unordered` call, however often the scheduler ran it,
  and a key that occurs twice in the input is solved once.

``distributed`` is imported only when an executor is created; without it the error names the extra
(``pip install 'mssbcr[dask]'``).
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
import time
import uuid
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

from .exceptions import InvalidParameterError, MissingDependencyError, error_message
from .params import check_int

#: The message of the :class:`~mssbcr.exceptions.MissingDependencyError` raised without ``distributed``.
MISSING_MESSAGE = "--executor dask needs dask.distributed; install it with pip install 'mssbcr[dask]'"


def _import_distributed() -> Any:
    try:
        import distributed
    except ImportError as exc:
        raise MissingDependencyError(MISSING_MESSAGE) from exc
    return distributed


def _check_count(name: str, value: Any, lo: int) -> int:
    check_int(name, value, lo)
    return int(value)


def _call_on_worker(fn: Callable[[Any], dict[str, Any]], task: Any, specs: tuple[Any, ...] = ()) -> dict[str, Any]:
    """Run ``fn(task)`` on a worker and return ``{"record": record, "solution": text or None}``.

    ``specs`` (programmatically registered :class:`~mssbcr.registry.MethodSpec` objects of the client) are
    registered first. A solution file is written into a private temporary folder and its text returned, so
    the client writes ``task.solution_path`` itself.
    """
    if specs:
        from . import registry

        for spec in specs:
            registry.register(spec)
    path = getattr(task, "solution_path", None)
    if not path:
        return {"record": fn(task), "solution": None}
    with tempfile.TemporaryDirectory(prefix="mssbcr-sol-") as tmp:
        local = os.path.join(tmp, Path(path).name or "solution.json")
        record = fn(dataclasses.replace(task, solution_path=local))
        try:
            text = Path(local).read_text(encoding="utf-8")
        except FileNotFoundError:  # an error record, or no solution found: nothing to write
            text = None
    return {"record": record, "solution": text}


def _write_on_client(task: Any, record: dict[str, Any], text: str) -> dict[str, Any]:
    """Write the solution text a worker sent back to ``task.solution_path`` (atomically, as
    :func:`mssbcr.batch.write_solution_file` does) and return the record, whose ``solution`` column then
    names that path; a file that cannot be written makes the record an error row instead (not done)."""
    from .task import failure_record, write_solution_file

    out = Path(task.solution_path)
    try:
        out.parent.mkdir(parents=True, exist_ok=True)
        write_solution_file(text, out)
    except OSError as exc:
        failed = failure_record(
            task,
            f"could not write the solution file {task.solution_path}: {exc.strerror or exc}",
            elapsed=float(record.get("time_s") or 0.0),
            num_nodes=record.get("num_nodes", ""),
            num_agents=record.get("num_agents", ""),
        )
        if record.get("warnings"):
            failed["warnings"] = record["warnings"]
        return failed
    return {**record, "solution": str(task.solution_path)}


def _describe(exc: BaseException, retries: int) -> str:
    """The ``error`` column of a task the cluster gave up on."""
    name = type(exc).__name__
    if name == "KilledWorker":
        tries = getattr(exc, "allowed_failures", retries) + 1
        last = getattr(getattr(exc, "last_worker", None), "address", "?")
        return (
            f"dask: gave up after {tries} worker{'s' if tries != 1 else ''} died running this task "
            f"(the last was {last}; "
            "see its log: killed for memory? a crash in native code?)"
        )
    return f"dask: task failed after {retries} retries: {error_message(exc)}"


class DaskExecutor:
    """Run batch tasks on a ``dask.distributed`` cluster, one task per instance.

    Parameters
    ----------
    scheduler:
        Address of a running scheduler (``"tcp://host:8786"``), or the path of a scheduler file
        (``dask scheduler --scheduler-file``). ``None`` starts a :class:`~distributed.LocalCluster` of
        ``n_workers`` processes with ``threads_per_worker`` threads each, closed by :meth:`close`.
    client:
        An existing :class:`~distributed.Client` to use instead (not closed by :meth:`close`).
    retries:
        How often one task is tried again: after a worker died running it (own LocalCluster only, see the
        module docstring) and after it raised.
    n_workers, threads_per_worker:
        Size of the LocalCluster started when ``scheduler`` and ``client`` are ``None``
        (default: one single-threaded worker process per CPU core).
    max_pending:
        At most this many tasks are submitted and not yet yielded (default: 4 per worker thread, at
        least 16), so a batch of a million instances does not sit in the scheduler's memory at once.
    cluster_kwargs:
        Extra keyword arguments for the LocalCluster (``memory_limit``, ``dashboard_address=":8787"`` for
        the dashboard, which needs bokeh; without it there is none).
    """

    def __init__(
        self,
        scheduler: str | os.PathLike[str] | None = None,
        *,
        client: Any = None,
        retries: int = 3,
        n_workers: int | None = None,
        threads_per_worker: int = 1,
        max_pending: int | None = None,
        cluster_kwargs: dict[str, Any] | None = None,
    ) -> None:
        self.retries = _check_count("retries", retries, 0)
        threads_per_worker = _check_count("threads_per_worker", threads_per_worker, 1)
        if n_workers is not None:
            n_workers = _check_count("n_workers", n_workers, 1)
        if max_pending is not None:
            max_pending = _check_count("max_pending", max_pending, 1)
        if client is not None and scheduler is not None:
            raise InvalidParameterError(
                f"give either scheduler or client, not both (got scheduler={str(scheduler)!r} and a client)"
            )
        if client is not None or scheduler is not None:
            for name, value in (("n_workers", n_workers), ("cluster_kwargs", cluster_kwargs)):
                if value:
                    raise InvalidParameterError(
                        f"{name} sizes the LocalCluster started without scheduler and client; "
                        f"an existing cluster sizes itself (got {name}={value!r})"
                    )
        distributed = _import_distributed()
        self._distributed = distributed
        self.max_pending = max_pending
        self._cluster = None
        self._owns_client = client is None
        if client is not None:
            self.client = client
        elif scheduler is not None:
            target = os.fspath(scheduler)
            try:
                if "://" not in target and Path(target).is_file():
                    self.client = distributed.Client(scheduler_file=target)
                else:
                    self.client = distributed.Client(target)
            except OSError as exc:  # TimeoutError / connection refused: name the address
                raise ConnectionError(
                    f"could not connect to the Dask scheduler {target!r}: {' '.join(str(exc).split())}"
                ) from exc
        else:
            kwargs = dict(cluster_kwargs or {})
            scheduler_kwargs: dict[str, Any] = {"allowed_failures": self.retries}
            if "dashboard_address" not in kwargs:
                # no dashboard, and the scheduler's HTTP endpoint (health checks) on a free port rather
                # than 8787, which another cluster on this machine may hold
                kwargs["dashboard_address"] = None
                scheduler_kwargs["dashboard_address"] = ":0"
            kwargs["scheduler_kwargs"] = {**scheduler_kwargs, **kwargs.get("scheduler_kwargs", {})}
            import dask

            # worker-saturation 1.0: a worker holds only the tasks it is running, so a worker that dies
            # takes only those with it; with the default 1.1 it also holds a queued task, which the
            # scheduler then counts as a suspect too and may give up on (retries=0) although it never ran
            # the workers ignore SIGINT (Ctrl-C reaches the whole process group; the client handles it)
            preload = kwargs.get("preload") or []
            preload = [preload] if isinstance(preload, str) else list(preload)
            kwargs["preload"] = [*preload, "mssbcr._dask_worker_setup"]
            with dask.config.set({"distributed.scheduler.worker-saturation": 1.0}):
                self._cluster = distributed.LocalCluster(
                    n_workers=n_workers or os.cpu_count() or 1,
                    threads_per_worker=threads_per_worker,
                    processes=True,
                    **kwargs,
                )
            self.client = distributed.Client(self._cluster)

    # -- executor interface -------------------------------------------------------------------------------

    def _window(self) -> int:
        """How many tasks may be in flight: ``max_pending``, or 4 per worker thread now (at least 16)."""
        if self.max_pending is not None:
            return self.max_pending
        try:
            threads = sum(self.client.nthreads().values())
        except OSError:
            threads = 0
        return max(16, 4 * threads)

    def map_unordered(self, fn: Callable[[Any], dict[str, Any]], tasks: Iterable[Any]) -> Iterator[dict[str, Any]]:
        """Yield ``fn(task)`` for every task, in the order tasks complete; each task key at most once.

        ``fn`` must be importable on the workers (normally :func:`mssbcr.batch.run_task`) and ``tasks`` are
        :class:`mssbcr.batch.Task` objects. A task the cluster gives up on (see the module docstring) yields
        :func:`mssbcr.batch.failure_record`. Stopping the iteration early cancels the tasks still in flight.
        Raises :class:`ConnectionError` if the cluster cancels a task (scheduler restarted, client
        disconnected); rows already yielded are kept, and a rerun of the batch resumes.
        """
        from . import registry
        from .task import failure_record

        distributed = self._distributed
        token = uuid.uuid4().hex[:12]
        specs = tuple(registry.manual_specs().values())
        pending = iter(tasks)
        in_flight: dict[Any, Any] = {}  # future -> task, until that task's record is yielded
        seen: set[Any] = set()
        ac = distributed.as_completed(with_results=True, raise_errors=False)
        window, checked = self._window(), time.monotonic()

        def submit_more() -> None:
            nonlocal window, checked
            if time.monotonic() - checked > 2.0:  # workers join and leave (adaptive, job queues)
                window, checked = self._window(), time.monotonic()
            while len(in_flight) < window:
                task = next(pending, None)
                if task is None:
                    return
                if task.key in seen:  # the same key twice: solved (and yielded) once
                    continue
                seen.add(task.key)
                fut = self.client.submit(
                    _call_on_worker,
                    fn,
                    task,
                    specs,
                    key=f"mssbcr-{token}-{len(seen)}",
                    retries=self.retries,
                    pure=False,
                )
                in_flight[fut] = task
                ac.add(fut)

        try:
            submit_more()
            while in_flight:
                fut, result = next(ac)
                task = in_flight.pop(fut, None)
                if task is None:  # this task was yielded already: never twice
                    continue
                # the result says what happened, even if the future's status changed since it was queued:
                # a dict from _call_on_worker, (type, exception, traceback) of an error, or CancelledError
                if isinstance(result, dict):
                    record, solution_text = result["record"], result["solution"]
                    if solution_text is not None:
                        record = _write_on_client(task, record, solution_text)
                elif isinstance(result, tuple) and len(result) == 3 and isinstance(result[1], BaseException):
                    record = failure_record(task, _describe(result[1], self.retries))
                else:
                    raise ConnectionError(
                        f"dask: the task for {task.key} was cancelled (scheduler restarted, connection "
                        "lost, or cancelled by another client); the rows written so far are kept, rerun "
                        "the batch to resume"
                    )
                fut.release()
                submit_more()
                yield record
        finally:
            if in_flight:  # the consumer stopped early, or the loop failed: leave no work on the cluster
                try:
                    self.client.cancel(list(in_flight))
                except OSError:  # the scheduler is gone, and its tasks with it
                    pass

    def terminate(self) -> None:
        """Stop at once (on an interrupt): the tasks in flight are cancelled as :meth:`map_unordered` closes,
        and the client and LocalCluster this executor started are closed (a cluster it was given keeps
        running)."""
        self.close()

    def close(self) -> None:
        """Close the client (if this executor made it) and the LocalCluster (if it started one)."""
        if self._owns_client and self.client is not None:
            self.client.close()
        if self._cluster is not None:
            self._cluster.close()
            self._cluster = None

    def __enter__(self) -> DaskExecutor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        where = "LocalCluster" if self._cluster is not None else self.client.scheduler.address
        return f"DaskExecutor({where}, retries={self.retries})"


__all__ = ["MISSING_MESSAGE", "DaskExecutor"]
