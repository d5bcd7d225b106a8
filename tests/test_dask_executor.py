"""DaskExecutor: a real LocalCluster (2 worker processes, 1 thread each) gives the local results row for row,
survives a worker killed mid-batch with each instance once in the CSV, turns a task that keeps killing
workers into an error row that the next run retries, writes solution files on the client, loads GRIP's
weights once per worker, and says which extra to install when ``distributed`` is missing.

One cluster serves the module (starting one costs ~1 s); the tests that kill workers rely on the nanny
restarting them. A test that hangs stops the run after ``HANG_TIMEOUT`` seconds with a traceback.
"""

from __future__ import annotations

import faulthandler
import functools
import json
import os
import sys
import time
from pathlib import Path

import pytest

import mssbcr
from mssbcr import generators, registry
from mssbcr.batch import LocalExecutor, make_tasks, run_batch, run_task
from mssbcr.csvio import read_results, row_key, row_stats
from mssbcr.dask_executor import MISSING_MESSAGE, DaskExecutor

try:  # cloudpickle ships with distributed; without them only the missing-extra tests run
    import cloudpickle
except ImportError:
    cloudpickle = None
else:  # the helpers below that run on workers travel by value: workers cannot import this test module
    cloudpickle.register_pickle_by_value(sys.modules[__name__])

#: Seconds one test may take before the run is stopped with a traceback (normal: < 15 s, on 2 busy cores).
HANG_TIMEOUT = 120.0


@pytest.fixture(autouse=True)
def _no_hang():
    """A hung cluster stops the test run with every thread's traceback instead of stalling the suite."""
    faulthandler.dump_traceback_later(HANG_TIMEOUT, exit=True)
    yield
    faulthandler.cancel_dump_traceback_later()


@pytest.fixture(scope="module")
def executor():
    pytest.importorskip("distributed")
    with DaskExecutor(n_workers=2, threads_per_worker=1, retries=3) as ex:
        ex.client.wait_for_workers(2, timeout=HANG_TIMEOUT / 2)
        yield ex


@pytest.fixture(scope="module")
def instance_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Eight uniform instances (2-3 agents x 5-8 nodes, two of each size) and one file that is not one."""
    folder = tmp_path_factory.mktemp("dask") / "set"
    generators.write_set(folder, "uniform", [(2, 5), (2, 6), (3, 7), (2, 8)], count=2, seed=0)
    (folder / "broken.json").write_text('{"format": "mssbcr.instance.v1", "name": "x"', encoding="utf-8")
    return folder


def _tasks(folder: Path, method: str = "insertion", seeds=(0, 1), **kwargs):
    return make_tasks([folder], method, seeds=seeds, **kwargs)


def _untimed(row: dict) -> dict:
    """``row`` without what depends on the clock: ``time_s`` and the seconds in ``stats`` (``*_s``, ``time_*``)."""
    stats = {k: v for k, v in row_stats(row).items() if not (k.endswith("_s") or k.startswith("time_"))}
    return {**{f: v for f, v in row.items() if f != "time_s"}, "stats": stats}


def _rows_by_key(path: Path) -> dict:
    rows = read_results(path)
    keys = [row_key(r) for r in rows]
    assert len(keys) == len(set(keys)), f"a key occurs twice in {path}"
    return {k: _untimed(r) for k, r in zip(keys, rows, strict=True)}


def _wait_until(predicate, seconds: float = 20.0) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(0.1)
    return predicate()


# ---------------------------------------------------------------------------------- helpers run on workers
def _kill_worker_once(fn, marker: str, victim: tuple, task):
    """Kill this worker process the first time it runs ``victim`` (the marker file says it happened)."""
    if task.key == victim and not os.path.exists(marker):
        Path(marker).write_text(str(os.getpid()), encoding="utf-8")
        os._exit(1)
    return fn(task)


def _kill_worker_always(fn, victim: tuple, task):
    """Kill every worker process that runs ``victim``."""
    if task.key == victim:
        os._exit(1)
    return fn(task)


def _count_checkpoint_loads() -> int:
    """On a worker: count every GRIP checkpoint file read from now on, by torch or by the numpy forward (wraps
    the real readers, calls them)."""
    from solvers.grip import checkpoint, numpy_forward

    if not hasattr(checkpoint, "loads_seen_by_test"):
        original, original_numpy = checkpoint.load_checkpoint, numpy_forward.read_checkpoint

        def counting(path, device="cpu"):
            checkpoint.loads_seen_by_test.append(str(path))
            return original(path, device)

        def counting_numpy(path):
            checkpoint.loads_seen_by_test.append(str(path))
            return original_numpy(path)

        checkpoint.load_checkpoint = counting
        numpy_forward.read_checkpoint = counting_numpy
    checkpoint.loads_seen_by_test = []
    checkpoint.clear_cache()
    return os.getpid()


def _checkpoint_loads() -> list[str]:
    from solvers.grip import checkpoint

    return list(getattr(checkpoint, "loads_seen_by_test", []))


def _slow_after_first(fn, first: tuple, seconds: float, task):
    """``fn(task)``, after ``seconds`` of sleep for every task but ``first``."""
    if task.key != first:
        time.sleep(seconds)
    return fn(task)


class _Wrapped:
    """An executor that runs ``wrap(fn)`` instead of ``fn`` on ``inner`` (to inject worker deaths)."""

    def __init__(self, inner: DaskExecutor, wrap) -> None:
        self.inner, self.wrap = inner, wrap

    def map_unordered(self, fn, tasks):
        return self.inner.map_unordered(self.wrap(fn), tasks)

    def close(self) -> None:
        pass


# ------------------------------------------------------------------------------------------------ tests
@pytest.mark.parametrize("method", ["insertion", "bruteforce"])
def test_cluster_matches_local_row_for_row(executor, instance_dir, tmp_path, method):
    tasks = _tasks(instance_dir, method)
    local = run_batch(tasks, tmp_path / "local.csv", LocalExecutor(1), progress=False)
    remote = run_batch(tasks, tmp_path / "dask.csv", executor, progress=False)
    assert (remote.total, remote.ran, remote.failed) == (local.total, local.ran, local.failed) == (18, 18, 2)
    assert _rows_by_key(tmp_path / "dask.csv") == _rows_by_key(tmp_path / "local.csv")
    # the unreadable file gives error rows on both sides; the instances give results
    errors = {k[0] for k, _ in remote.failures}
    assert errors == {str(instance_dir / "broken.json")}


def test_worker_killed_mid_batch_each_instance_once(executor, instance_dir, tmp_path):
    tasks = _tasks(instance_dir)
    victim = next(t.key for t in tasks if "uniform_M3_N7_s0" in t.instance and t.seed == 1)
    marker = tmp_path / "killed.pid"
    wrapped = _Wrapped(executor, lambda fn: functools.partial(_kill_worker_once, fn, str(marker), victim))
    summary = run_batch(tasks, tmp_path / "dask.csv", wrapped, progress=False)
    assert marker.exists(), "the victim task never ran, so no worker was killed"
    killed_pid = int(marker.read_text(encoding="utf-8"))
    alive = executor.client.run(os.getpid)
    assert killed_pid not in alive.values()
    run_batch(tasks, tmp_path / "local.csv", LocalExecutor(1), progress=False)
    rows = _rows_by_key(tmp_path / "dask.csv")  # asserts each key once
    assert summary.ran == len(rows) == 18
    assert rows[victim]["error"] == ""  # rerun on the other worker, not given up
    assert rows == _rows_by_key(tmp_path / "local.csv")


def test_task_that_keeps_killing_workers_becomes_an_error_row_then_retried(instance_dir, tmp_path):
    pytest.importorskip("distributed")
    tasks = _tasks(instance_dir, seeds=(0,))
    victim = next(t.key for t in tasks if "uniform_M2_N6_s1" in t.instance)
    broken = next(t.key for t in tasks if t.read_error is not None)
    out = tmp_path / "dask.csv"
    with DaskExecutor(n_workers=2, retries=0) as ex:  # give up at the first death (one restart)
        wrapped = _Wrapped(ex, lambda fn: functools.partial(_kill_worker_always, fn, victim))
        first = run_batch(tasks, out, wrapped, progress=False)
        rows = _rows_by_key(out)
        assert first.ran == len(rows) == 9
        assert rows[victim]["error"].startswith("dask: gave up after 1 worker died running this task")
        # a task the scheduler had already placed on the dying worker may be given up with the victim
        # (worker-saturation 1.0 makes that rare); whatever failed is an error row, never a missing one
        gave_up = {k for k, r in rows.items() if r["error"].startswith("dask: gave up")}
        assert victim in gave_up and {k for k, r in rows.items() if r["error"]} == gave_up | {broken}
        second = run_batch(tasks, out, ex, progress=False)  # error rows are retried, now without the killer
    rows = _rows_by_key(out)
    assert second.ran == len(gave_up) + 1 and len(rows) == 9
    assert rows[victim]["error"] == "" and rows[victim]["status"] == "feasible"
    assert {k for k, r in rows.items() if r["error"]} == {broken}


def test_grip_loads_its_weights_once_per_worker(executor, instance_dir, tmp_path):
    torch = pytest.importorskip("torch")
    from solvers.grip.checkpoint import save_checkpoint
    from solvers.grip.policy import GripPolicy, ModelConfig

    torch.manual_seed(0)
    ckpt = save_checkpoint(tmp_path / "grip.pt", GripPolicy(ModelConfig()))  # untrained, but real weights
    tasks = _tasks(instance_dir, "grip", seeds=(0,), params={"checkpoint": str(ckpt)})
    executor.client.run(_count_checkpoint_loads)
    summary = run_batch(tasks, tmp_path / "dask.csv", executor, progress=False)
    # the warm-up also loads the shipped default weights once per worker: count the run's checkpoint only
    loads = {w: [f for f in files if f == str(ckpt)] for w, files in executor.client.run(_checkpoint_loads).items()}
    assert summary.ran == 9 and summary.failed == 1  # 8 GRIP runs, and broken.json
    assert all(files in ([], [str(ckpt)]) for files in loads.values()), loads  # at most once per worker
    assert 1 <= sum(map(len, loads.values())) <= 2 < 8
    run_batch(tasks, tmp_path / "local.csv", LocalExecutor(1), progress=False)
    assert _rows_by_key(tmp_path / "dask.csv") == _rows_by_key(tmp_path / "local.csv")


def _sigint_disposition() -> str:
    import signal

    handler = signal.getsignal(signal.SIGINT)
    return getattr(handler, "name", None) or getattr(handler, "__name__", repr(handler))


def test_workers_ignore_sigint_so_ctrl_c_prints_no_worker_traceback(executor):
    # Ctrl-C reaches the workers too (one process group); the client handles it and stops them. The
    # workers restarted by the kill tests above got the same preload.
    dispositions = executor.client.run(_sigint_disposition)
    assert len(dispositions) == 2 and set(dispositions.values()) == {"SIG_IGN"}, dispositions


def test_solution_files_are_written_on_the_client(executor, instance_dir, tmp_path):
    tasks = _tasks(instance_dir, seeds=(0,), solutions_dir=tmp_path / "dask_sol")
    local_tasks = _tasks(instance_dir, seeds=(0,), solutions_dir=tmp_path / "local_sol")
    run_batch(tasks, tmp_path / "dask.csv", executor, progress=False)
    run_batch(local_tasks, tmp_path / "local.csv", LocalExecutor(1), progress=False)
    dask_files = sorted(p.name for p in (tmp_path / "dask_sol").iterdir())
    local_files = sorted(p.name for p in (tmp_path / "local_sol").iterdir())
    assert len(dask_files) == 8 and dask_files == local_files  # broken.json has no solution
    for name in dask_files:
        assert (tmp_path / "dask_sol" / name).read_text() == (tmp_path / "local_sol" / name).read_text()
    # each worker wrote into a private temporary folder, not next to the client's path
    assert all(not t.solution_path or Path(t.solution_path).parent == tmp_path / "dask_sol" for t in tasks)


def test_client_writes_solutions_safely_and_names_them_in_the_csv(executor, instance_dir, tmp_path):
    tasks = [t for t in _tasks(instance_dir, seeds=(0,), solutions_dir=tmp_path / "sol") if t.read_error is None]
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me", encoding="utf-8")
    Path(tasks[0].solution_path).symlink_to(outside)  # planted: replaced, never followed
    Path(tasks[1].solution_path).mkdir()  # in the way: that run is an error row, not done
    summary = run_batch(tasks, tmp_path / "dask.csv", executor, progress=False)
    rows = {r["instance"]: r for r in read_results(tmp_path / "dask.csv")}
    assert summary.ran == len(tasks) and summary.failed == 1
    assert outside.read_text(encoding="utf-8") == "keep me" and not Path(tasks[0].solution_path).is_symlink()
    assert rows[tasks[1].instance]["error"].startswith("could not write the solution file")
    for t in tasks[:1] + tasks[2:]:
        assert rows[t.instance]["solution"] == t.solution_path
        assert mssbcr.read_solution(t.solution_path).num_agents >= 2


def test_duplicate_keys_are_solved_and_yielded_once(executor, instance_dir):
    tasks = _tasks(instance_dir, seeds=(0,))
    records = list(executor.map_unordered(run_task, tasks + tasks[:3]))
    keys = [row_key(r) for r in records]
    assert sorted(keys) == sorted(t.key for t in tasks)


def test_programmatically_registered_method_reaches_the_workers(executor, instance_dir):
    spec = registry.MethodSpec(
        name="insertion_alias_for_dask_test",
        target="solvers.heuristics.insertion:run",
        description="the insertion heuristic under another name",
    )
    registry.register(spec)
    try:
        tasks = _tasks(instance_dir, spec.name, seeds=(0,))
        records = list(executor.map_unordered(run_task, tasks))
    finally:
        registry.unregister(spec.name)
    errors = {r["instance"]: r["error"] for r in records if r["error"]}
    assert list(errors) == [str(instance_dir / "broken.json")]
    assert all(r["method"] == spec.name for r in records)


def test_stopping_early_cancels_the_rest(executor, instance_dir):
    tasks = _tasks(instance_dir, "bruteforce")
    gen = executor.map_unordered(run_task, tasks)
    first = next(gen)
    assert first["method"] == "bruteforce"
    gen.close()
    assert _wait_until(lambda: not executor.client.futures), executor.client.futures


def _warm_insertion() -> bool:
    """In a worker: the tasks' method compiled and warmed up, so that its first task is fast whatever tier
    (interpreted or compiled) earlier tests left the worker in."""
    import mssbcr
    from solvers.routing import jit

    jit.compile_all()
    return mssbcr.solve(mssbcr.generators.uniform(2, 5, seed=0), "insertion").feasible


def test_tasks_cancelled_on_the_cluster_raise_connection_error(executor, instance_dir):
    tasks = _tasks(instance_dir, seeds=(0,))
    assert all(executor.client.run(_warm_insertion).values())
    # the others wait 20 s (they are cancelled before): on a clean checkout the first task may spend many
    # seconds compiling (cold numba caches, in a worker that earlier tests switched to the compiled kernels)
    fn = functools.partial(_slow_after_first, run_task, tasks[0].key, 20.0)
    gen = executor.map_unordered(fn, tasks)
    assert row_key(next(gen)) == tasks[0].key  # the only fast task
    distributed = pytest.importorskip("distributed")
    held = [distributed.Future(key, executor.client) for key in executor.client.futures]
    executor.client.cancel(held)  # as a scheduler restart would
    with pytest.raises(ConnectionError, match=r"was cancelled .* rerun the batch to resume"):
        next(gen)
    assert _wait_until(lambda: not executor.client.futures), executor.client.futures


def test_connects_by_address_and_by_scheduler_file(executor, instance_dir, tmp_path):
    tasks = _tasks(instance_dir, seeds=(0,))[:3]
    sched_file = tmp_path / "scheduler.json"
    # what `dask scheduler --scheduler-file` writes (Client.write_scheduler_file chokes on tuple keys here)
    sched_file.write_text(json.dumps({"address": executor.client.scheduler.address}), encoding="utf-8")
    for target in (executor.client.scheduler.address, sched_file):
        with DaskExecutor(target) as ex:
            assert len(list(ex.map_unordered(run_task, tasks))) == 3
    assert executor.client.status == "running"  # closing those clients left the shared cluster alone
    with DaskExecutor(client=executor.client) as ex:
        assert len(list(ex.map_unordered(run_task, tasks))) == 3
    assert executor.client.status == "running"  # a client passed in is not closed


def test_unreachable_scheduler_names_the_address():
    dask = pytest.importorskip("dask")

    with dask.config.set({"distributed.comm.timeouts.connect": "1s"}):
        with pytest.raises(ConnectionError, match=r"could not connect to the Dask scheduler 'tcp://127\.0\.0\.1:9'"):
            DaskExecutor("tcp://127.0.0.1:9")


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"retries": -1}, "retries must be an integer >= 0, got -1"),  # negative
        ({"retries": True}, "retries must be an integer >= 0, got True"),  # a bool is not a count
        ({"n_workers": 0}, "n_workers must be an integer >= 1, got 0"),
        ({"threads_per_worker": 1.5}, "threads_per_worker must be an integer >= 1, got 1.5"),
        ({"max_pending": 0}, "max_pending must be an integer >= 1, got 0"),
        ({"scheduler": "tcp://x:1", "client": object()}, "give either scheduler or client, not both"),
        # an existing cluster is not sized from here
        ({"scheduler": "tcp://x:1", "n_workers": 4}, "n_workers sizes the LocalCluster .*got n_workers=4"),
        ({"client": object(), "cluster_kwargs": {"memory_limit": "1GB"}}, "cluster_kwargs sizes the LocalCluster"),
    ],
)
def test_invalid_parameters_name_the_parameter(kwargs, message):
    with pytest.raises(mssbcr.InvalidParameterError, match=message):
        DaskExecutor(**kwargs)


def test_missing_distributed_names_the_extra(monkeypatch):
    monkeypatch.setitem(sys.modules, "distributed", None)  # makes `import distributed` raise ImportError
    with pytest.raises(mssbcr.MissingDependencyError) as info:
        DaskExecutor()
    assert (
        str(info.value)
        == ("--executor dask needs dask.distributed; install it with pip install 'mssbcr[dask]'")
        == MISSING_MESSAGE
    )
    assert isinstance(info.value, ImportError)


def test_cli_without_distributed_gives_one_line_error(monkeypatch, cli, instance_dir, tmp_path):
    monkeypatch.setitem(sys.modules, "distributed", None)
    rc, _out, err = cli(
        "solve",
        instance_dir,
        "--method",
        "insertion",
        "--out",
        tmp_path / "r.csv",
        "--executor",
        "dask",
        "--no-progress",
    )
    assert rc == 1
    assert err.strip().splitlines()[-1] == f"mssbcr: error: {MISSING_MESSAGE}"
