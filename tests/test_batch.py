"""The batch layer (mssbcr.batch) and the results CSV (mssbcr.csvio)."""

from __future__ import annotations

import contextlib
import dataclasses
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import mssbcr
from mssbcr import registry
from mssbcr.batch import (
    LocalExecutor,
    Task,
    find_instance_files,
    make_tasks,
    run_batch,
    run_task,
)
from mssbcr.csvio import (
    FIELDS,
    HEADER_LINE,
    LEGACY_FIELDS,
    ResultsFile,
    ResultsWriter,
    format_row,
    read_results,
    results_lock,
)
from mssbcr.exceptions import FormatError, InvalidParameterError, UnknownMethodError
from mssbcr.io import instance_to_dict, write_instance
from mssbcr.result import RECORD_FIELDS

#: A Chao-format TOP file: start (0, 0), three customers, end (4, 0); 2 vehicles, tmax 5.
TINY_TOP = "n 5\nm 2\ntmax 5\n0 0 0\n1 0 4\n2 1 6\n3 0 2\n4 0 0\n"


def _keys(rows):
    return Counter((r["instance"], r["method"], int(r["seed"])) for r in rows)


def _untimed_stats(text):
    """A ``stats`` cell without the entries that depend on the clock (``*_s``, ``time_*``: seconds)."""
    stats = json.loads(text) if text else {}
    return {k: v for k, v in stats.items() if not (k.endswith("_s") or k.startswith("time_"))}


def _without_time(rows):
    """The rows without what depends on the clock: ``time_s`` and the timings in ``stats``."""
    return sorted(
        ({**{k: v for k, v in r.items() if k != "time_s"}, "stats": _untimed_stats(r["stats"])} for r in rows),
        key=lambda r: (r["instance"], r["method"], r["seed"]),
    )


def _task(**changes) -> Task:
    inst = mssbcr.generators.uniform(2, 4, seed=0)
    fields = dict(
        instance="a.json",
        instance_json=json.dumps(instance_to_dict(inst)),
        read_error=None,
        method="bruteforce",
        seed=0,
        time_limit=None,
        refine=False,
        params={},
        solution_path=None,
    )
    fields.update(changes)
    return Task(**fields)


# ---------------------------------------------------------------------------------------------- executors
def test_jobs_two_equals_jobs_one_row_for_row(tiny_dir, tmp_path):
    (tiny_dir / "broken.json").write_text("{", encoding="utf-8")
    tasks = make_tasks([tiny_dir], "insertion", seeds=[0, 1])
    assert len(tasks) == 10
    one = run_batch(tasks, tmp_path / "one.csv", LocalExecutor(1), progress=False)
    with LocalExecutor(2) as ex:
        two = run_batch(tasks, tmp_path / "two.csv", ex, progress=False)
    assert (one.ran, one.failed) == (two.ran, two.failed) == (10, 2)
    rows1, rows2 = read_results(tmp_path / "one.csv"), read_results(tmp_path / "two.csv")
    assert _without_time(rows1) == _without_time(rows2)
    assert sorted(_keys(rows1).values()) == [1] * 10


CRASHY_METHOD = textwrap.dedent(
    """
    import os
    from mssbcr import Outcome, Solution, Status

    def run(instance, *, time_limit, seed):
        '''The empty solution (always feasible), except that it kills its process on instances named crash.'''
        if instance.name == "crash":
            os._exit(3)
        return Outcome(Solution.empty(instance.num_agents), Status.FEASIBLE, objective=0.0)
    """
)


@pytest.fixture
def crashy_method(tmp_path, monkeypatch):
    (tmp_path / "mssbcr_test_crashy.py").write_text(CRASHY_METHOD, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.register(
        mssbcr.MethodSpec(
            name="test_crashy",
            target="mssbcr_test_crashy:run",
            description="empty solution; kills its process on 'crash'",
        )
    )
    yield "test_crashy"
    registry.unregister("test_crashy")


def test_workers_see_registered_methods_and_a_dead_worker_is_a_row(crashy_method, tmp_path):
    folder = tmp_path / "inst"
    for k in range(3):
        write_instance(mssbcr.generators.uniform(2, 3, seed=k), folder / f"ok{k}.json")
    write_instance(mssbcr.generators.uniform(2, 3, seed=9, name="crash"), folder / "crash.json")
    tasks = make_tasks([folder], crashy_method)
    out = tmp_path / "res.csv"
    with LocalExecutor(2) as ex:
        summary = run_batch(tasks, out, ex, progress=False)
    rows = {r["instance"]: r for r in read_results(out)}
    assert len(rows) == 4 and summary.ran == 4
    assert "worker process died" in rows[str(folder / "crash.json")]["error"]
    for r in rows.values():  # a row is either the method's empty solution or a worker-death error
        assert (r["error"] == "" and r["reward"] == "0.0" and r["status"] == "feasible") or r["error"].startswith(
            "worker process died"
        )
    # the rows taken down with the crash are retried on the next run (here without the crashing file)
    ok_tasks = [t for t in tasks if "crash" not in t.instance]
    with LocalExecutor(2) as ex:
        run_batch(ok_tasks, out, ex, progress=False)
    rows = read_results(out)
    assert sorted(_keys(rows).values()) == [1] * 4
    assert all(r["error"] == "" for r in rows if "crash" not in r["instance"])


def test_local_executor_rejects_bad_jobs():
    with pytest.raises(InvalidParameterError, match="jobs must be an integer >= 1, got 0"):
        LocalExecutor(0)


# ---------------------------------------------------------------------------------------------- a real kill
def test_kill_9_mid_batch_then_resume(tmp_path):
    folder = tmp_path / "inst"
    for k in range(2):
        inst = mssbcr.generators.uniform(2, 9, seed=k, budget_range=(1.0, 2.0))
        write_instance(inst, folder / f"i{k}.json")
    out = tmp_path / "res.csv"
    seeds = [str(s) for s in range(25)]
    cmd = [
        sys.executable,
        "-m",
        "mssbcr",
        "solve",
        str(folder),
        "--method",
        "bruteforce",
        "--seed",
        *seeds,
        "--out",
        str(out),
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and proc.poll() is None:
            if out.exists() and out.read_bytes().count(b"\n") >= 4:
                break
            time.sleep(0.01)
        proc.send_signal(signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    before = read_results(out)  # whatever the kill left, cut last line included
    print(f"killed after {len(before)} of 50 rows (exit {proc.returncode})")
    assert len(before) >= 3
    summary = run_batch(make_tasks([folder], "bruteforce", seeds=range(25)), out, progress=False)
    rows = read_results(out)
    assert sorted(_keys(rows).values()) == [1] * 50
    assert summary.skipped == len(before) and summary.ran == 50 - len(before)
    assert rows[: len(before)] == before  # the finished rows are untouched
    assert out.read_text(encoding="utf-8").endswith("\n")


# ---------------------------------------------------------------------------------------------- tasks
def test_find_instance_files(tmp_path):
    root = tmp_path / "data"
    for rel in (
        "b.json",
        "a/x.json",
        "a/y.txt",
        "a/notes.md",
        ".hidden/z.json",
        "a/.ipynb_checkpoints/w.json",
        "sols/s.json",
    ):
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        (root / rel).write_text("{}", encoding="utf-8")
    found = find_instance_files([root, root / "b.json", str(root) + "/./a/x.json"], exclude=[root / "sols"])
    assert found == [str(root / "a/x.json"), str(root / "a/y.txt"), str(root / "b.json")]
    with pytest.raises(FormatError, match=r"nope\.json: no such file or directory"):
        find_instance_files([root / "nope.json"])
    (tmp_path / "empty").mkdir()
    with pytest.raises(FormatError, match=r"no instance files \(\*.json, \*.txt\)"):
        find_instance_files([tmp_path / "empty"])


def test_make_tasks_reads_each_file_once_and_keeps_read_errors(tiny_dir, tmp_path):
    (tiny_dir / "p.top.txt").write_text(TINY_TOP, encoding="utf-8")
    (tiny_dir / "bad.txt").write_text("n 5\nm x\n", encoding="utf-8")
    tasks = make_tasks(
        [tiny_dir], "bruteforce", seeds=[3, 1, 3], time_limit=2.5, params={"x": 1}, solutions_dir=tmp_path / "sols"
    )
    assert len(tasks) == 6 * 2  # seeds deduplicated, order kept
    assert [t.seed for t in tasks[:2]] == [3, 1]
    by_file = {t.instance: t for t in tasks}
    top = by_file[str(tiny_dir / "p.top.txt")]
    assert top.read_error is None and json.loads(top.instance_json)["name"] == "p.top"
    bad = by_file[str(tiny_dir / "bad.txt")]
    assert bad.instance_json is None and "bad.txt" in bad.read_error and "\n" not in bad.read_error
    assert all(t.time_limit == 2.5 and t.params == {"x": 1} for t in tasks)
    assert tasks[0].solution_path.startswith(str(tmp_path / "sols"))
    assert len({t.solution_path for t in tasks}) == len(tasks)


@pytest.mark.parametrize(
    ("kwargs", "error", "match"),
    [
        ({"method": "no_such_method"}, UnknownMethodError, "available methods"),
        ({"seeds": []}, InvalidParameterError, "at least one seed"),
        ({"seeds": [-1]}, InvalidParameterError, "seed must be an integer >= 0, got -1"),
        ({"seeds": [True]}, InvalidParameterError, "seed must be an integer >= 0, got True"),
        # a file where the solutions folder belongs: refused once, not a FileExistsError in every row
        ({"solutions_dir": "{file}"}, InvalidParameterError, "solutions_dir must be a folder, got the file"),
    ],
)
def test_make_tasks_rejects(tiny_dir, tmp_path, kwargs, error, match):
    (tmp_path / "a_file").write_text("x", encoding="utf-8")
    kwargs = {k: (str(tmp_path / "a_file") if v == "{file}" else v) for k, v in kwargs.items()}
    args = {"method": "bruteforce", "seeds": [0], **kwargs}
    with pytest.raises(error, match=match):
        make_tasks([tiny_dir], **args)


def test_a_second_batch_on_the_same_csv_is_refused_and_the_lock_goes_away(tiny_dir, tmp_path):
    # two batches on one CSV would both see the same keys as pending and write each row twice
    out = tmp_path / "r.csv"
    tasks = make_tasks([tiny_dir], "insertion", seeds=[0])
    with results_lock(out):  # another batch holds the file (flock: per open file, so this process counts)
        with pytest.raises(mssbcr.exceptions.ResultsBusyError, match="another batch is writing this results"):
            run_batch(tasks, out, progress=False)
    assert not out.exists() or read_results(out) == []
    summary = run_batch(tasks, out, progress=False)
    assert summary.ran == len(tasks) and len(read_results(out)) == len(tasks)
    assert not (tmp_path / "r.csv.lock").exists()


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"seed": -1}, "Task.seed must be an integer >= 0, got -1"),
        ({"time_limit": 0.0}, "Task.time_limit must be None or finite and > 0, got 0.0"),
        ({"time_limit": float("inf")}, "Task.time_limit"),
        ({"read_error": "boom"}, "exactly one of instance_json and read_error"),  # both set
        ({"instance_json": None}, "exactly one of instance_json and read_error"),  # neither set
        ({"instance": ""}, "Task.instance must be a non-empty string"),
        ({"params": {"seed": 1}}, "must not set 'seed'"),  # a solve() argument of its own
        ({"params": {"x": object()}}, "JSON-serialisable"),
        ({"params": {1: 2}}, "string keys"),
    ],
)
def test_task_validation(changes, match):
    with pytest.raises(InvalidParameterError, match=match):
        _task(**changes)


def test_task_key_names_refine_like_solve():
    assert _task().key == ("a.json", "bruteforce", 0, "none", "")
    assert _task(refine=True, seed=4).key == ("a.json", "bruteforce+refine", 4, "none", "")


# ---------------------------------------------------------------------------------------------- run_task
def test_run_task_records(tmp_path):
    sol = tmp_path / "s" / "a.json"
    rec = run_task(_task(solution_path=str(sol)))
    assert set(rec) <= set(FIELDS) and set(RECORD_FIELDS) <= set(rec)
    assert rec["error"] == "" and rec["status"] == "optimal" and rec["solution"] == str(sol)
    assert rec["instance"] == "a.json"  # the path, not the instance name
    assert mssbcr.read_solution(sol).num_agents == 2


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"read_error": "a.json: malformed JSON", "instance_json": None}, "a.json: malformed JSON"),
        ({"params": {"depth": 3}}, "depth"),  # the backend refuses an unknown parameter
        (
            {"instance_json": json.dumps(instance_to_dict(mssbcr.generators.uniform(2, 12, seed=0)))},
            "at most 9 nodes",
        ),  # the backend refuses the instance
        ({"instance_json": '{"format": "mssbcr.instance.v1"}'}, "a.json: missing field 'name'"),
    ],
)
def test_run_task_never_raises(changes, match):
    rec = run_task(_task(**changes))
    assert match in rec["error"]
    assert rec.get("reward", "") == "" and rec["status"] == ""
    assert rec["instance"] == "a.json" and rec["method"] == "bruteforce" and rec["seed"] == 0
    line = format_row(rec)
    assert line.count("\n") == 1


# ---------------------------------------------------------------------------------------------- run_batch
def test_run_batch_runs_each_key_once(tiny_dir, tmp_path):
    tasks = make_tasks([tiny_dir], "bruteforce", seeds=[0])
    summary = run_batch(tasks + tasks, tmp_path / "r.csv", progress=False)
    assert (summary.total, summary.ran, summary.skipped, summary.failed) == (4, 4, 0, 0) and summary.ok
    again = run_batch(tasks, tmp_path / "r.csv", progress=False)
    assert (again.ran, again.skipped) == (0, 4)
    assert "0 row(s) written" in again.summary()


# ---------------------------------------------------------------------------------------------- csvio
def _record(instance="a", seed=0, error="", reward=1.5):
    return {"instance": instance, "method": "m", "seed": seed, "reward": reward, "error": error}


def test_cut_last_line_is_ignored_and_repaired(tmp_path):
    path = tmp_path / "r.csv"
    with ResultsWriter(path) as w:
        w.write(_record("a"))
        w.write(_record("b"))
    full = path.read_text(encoding="utf-8")
    path.write_text(full[:-7], encoding="utf-8")  # a kill while writing row b
    got = ResultsFile.read(path)
    assert got.truncated_tail and [r["instance"] for r in got.rows] == ["a"]
    with ResultsWriter(path) as w:
        w.write(_record("c"))
    assert [r["instance"] for r in read_results(path)] == ["a", "c"]
    expected = HEADER_LINE + format_row(_record("a")) + format_row(_record("c"))
    assert path.read_text(encoding="utf-8") == expected


def test_cut_header_gives_a_fresh_file(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text(HEADER_LINE[:10], encoding="utf-8")
    assert ResultsFile.read(path).rows == ()
    with ResultsWriter(path) as w:
        w.write(_record())
    assert path.read_text(encoding="utf-8") == HEADER_LINE + format_row(_record())


def test_not_a_results_csv(tmp_path):
    path = tmp_path / "r.csv"
    path.write_text("a,b\n1,2\n", encoding="utf-8")
    with pytest.raises(FormatError, match="not a mssbcr results CSV: header must be 'instance,method"):
        ResultsFile.read(path)
    path.write_text(HEADER_LINE + "x,y\n", encoding="utf-8")
    with pytest.raises(FormatError, match=f"line 2 has 2 values, expected {len(FIELDS)}"):
        ResultsWriter(path)


def test_values_are_one_line_and_floats_round_trip(tmp_path):
    path = tmp_path / "r.csv"
    x = 0.1 + 0.2
    with ResultsWriter(path) as w:
        w.write(_record(error='line one\nline two\r\nthree, "quoted"', reward=np.float64(x)))
    text = path.read_text(encoding="utf-8")
    assert text.count("\n") == 2
    (row,) = read_results(path)
    assert row["error"] == 'line one line two three, "quoted"'
    assert float(row["reward"]) == x
    with pytest.raises(FormatError, match="outside the results CSV columns: bogus"):
        format_row({"bogus": 1})


def test_drop_keys_rewrites_without_them(tmp_path):
    path = tmp_path / "r.csv"
    with ResultsWriter(path) as w:
        for name in "abc":
            w.write(_record(name, error="boom" if name == "b" else ""))
    assert ResultsFile.read(path).error_keys() == {("b", "m", 0, "", "")}
    with ResultsWriter(path, drop_keys=[("b", "m", 0, "", "")]) as w:
        w.write(_record("b"))
    assert [r["instance"] for r in read_results(path)] == ["a", "c", "b"]
    assert ResultsFile.read(path).error_keys() == set()
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())


def test_reruns_drop_a_methods_rows_and_guard_the_settings(tmp_path):
    from mssbcr.csvio import check_settings, drop_method_rows, settings_path

    path = tmp_path / "r.csv"
    with ResultsWriter(path) as w:
        for name in "ab":
            w.write({**_record(name), "method": "m"})
            w.write({**_record(name), "method": "other"})
    assert drop_method_rows(path, ["other"]) == 2 and drop_method_rows(tmp_path / "none.csv", ["m"]) == 0
    assert [(r["instance"], r["method"]) for r in read_results(path)] == [("a", "m"), ("b", "m")]
    check_settings(path, {"weights[m]": "aa"})
    assert json.loads(settings_path(path).read_text()) == {"weights[m]": "aa"}
    with pytest.raises(InvalidParameterError, match=r"other settings \(weights\[m\]: 'aa' before, 'bb' now\)"):
        check_settings(path, {"weights[m]": "bb"})
    check_settings(path, {"weights[m]": "bb"}, forget=["m"])  # its rows were redone


def test_csv_io_is_reexported_from_io():
    import mssbcr.io

    assert mssbcr.io.ResultsWriter is ResultsWriter and mssbcr.io.read_results is read_results


def test_batch_reads_no_instance_warnings_to_stderr(tiny_dir, tmp_path, capfd):
    with warnings.catch_warnings():
        # an InstanceWarning escaping make_tasks/run_task would raise here (the tiny instances have some)
        warnings.simplefilter("error", mssbcr.InstanceWarning)
        tasks = make_tasks([tiny_dir], "bruteforce")
        run_batch(tasks, tmp_path / "r.csv", progress=False)
    assert capfd.readouterr().err == ""
    assert os.path.getsize(tmp_path / "r.csv") > 0


# ---------------------------------------------------------------------------------------------- interrupts
SLOW_METHOD = textwrap.dedent(
    """
    import os, signal, threading, time
    from pathlib import Path
    from mssbcr import Outcome, Solution, Status

    def run(instance, *, time_limit, seed):
        '''The empty solution. Instances named slow* first wait $SLOW_SECONDS, catching Ctrl-C itself and
        returning early as if the time limit was reached (what OR-Tools CP-SAT does).'''
        if instance.name.startswith("slow"):
            Path(os.environ["SLOW_STARTED"], instance.name).touch()
            stop = []
            main = threading.current_thread() is threading.main_thread()
            old = signal.signal(signal.SIGINT, lambda s, f: stop.append(s)) if main else None
            deadline = time.monotonic() + float(os.environ.get("SLOW_SECONDS", "0"))
            while not stop and time.monotonic() < deadline:
                time.sleep(0.01)
            if main:
                signal.signal(signal.SIGINT, old)
        return Outcome(Solution.empty(instance.num_agents), Status.FEASIBLE, objective=0.0)
    """
)

DRIVER = textwrap.dedent(
    """
    import sys
    from mssbcr import MethodSpec, registry
    from mssbcr.cli import main

    registry.register(MethodSpec(name="test_slow", target="mssbcr_test_slow:run", description="slow"))
    if __name__ == "__main__":
        raise SystemExit(main(sys.argv[1:]))
    """
)


@pytest.fixture
def slow_batch(tmp_path):
    """``start(jobs, seconds) -> Popen`` of ``mssbcr solve`` (own process group) on one fast and two slow
    instances with the ``test_slow`` method; ``tmp_path/started`` gets a file per slow run begun."""
    (tmp_path / "mssbcr_test_slow.py").write_text(SLOW_METHOD, encoding="utf-8")
    (tmp_path / "driver.py").write_text(DRIVER, encoding="utf-8")
    folder = tmp_path / "inst"
    for name in ("fast0", "slow1", "slow2"):
        write_instance(mssbcr.generators.uniform(2, 3, seed=0, name=name), folder / f"{name}.json")
    started = tmp_path / "started"
    started.mkdir()
    out = tmp_path / "res.csv"

    def start(jobs: int, seconds: float, *extra: str) -> subprocess.Popen:
        env = {
            **os.environ,
            "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")]),
            "SLOW_STARTED": str(started),
            "SLOW_SECONDS": str(seconds),
        }
        cmd = [
            sys.executable,
            str(tmp_path / "driver.py"),
            "solve",
            str(folder),
            "--method",
            "test_slow",
            "--jobs",
            str(jobs),
            "--out",
            str(out),
            "--no-progress",
            *extra,
        ]
        return subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env, start_new_session=True
        )

    return start, out, started


def _wait_for(predicate, proc, seconds=60.0):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if predicate():
            return
        if proc.poll() is not None:
            raise AssertionError(f"the batch ended early (exit {proc.returncode}): {proc.communicate()}")
        time.sleep(0.02)
    raise AssertionError("timed out waiting for the batch")


def _children(pid):
    psutil = pytest.importorskip("psutil")
    return psutil.Process(pid).children(recursive=True)


def _all_gone(procs, seconds=10.0):
    psutil = pytest.importorskip("psutil")
    _, alive = psutil.wait_procs(procs, timeout=seconds)
    return [p.pid for p in alive]


@pytest.mark.parametrize(
    ("jobs", "extra"), [(1, ()), (2, ()), (2, ("--executor", "dask"))], ids=["in-process", "workers", "dask"]
)
def test_ctrl_c_stops_the_batch_with_130_and_the_cut_run_gets_no_row(slow_batch, jobs, extra):
    if extra:
        pytest.importorskip("distributed")
    start, out, started = slow_batch
    proc = start(jobs, 30, *extra)
    try:
        _wait_for(lambda: any(started.iterdir()) and out.exists() and len(read_results(out)) == 1, proc)
        workers = _children(proc.pid) if jobs > 1 else []
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does: the whole process group
        _, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    lines = [ln for ln in err.splitlines() if ln.startswith("mssbcr")]  # (dask's workers log on their own)
    assert len(lines) == 1 and "interrupted (SIGINT): 1 row(s) written" in lines[0], err
    assert "rerun the same command to resume" in lines[0] and "Traceback" not in err
    rows = read_results(out)
    assert [Path(r["instance"]).stem for r in rows] == ["fast0"]  # the cut run is not recorded as done
    assert _all_gone(workers) == []
    # the rerun does the two slow runs, and only those
    proc = start(jobs, 0, *extra)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 0, err
    assert "2 row(s) written" in err and "1 of 3 already done" in err
    rows = read_results(out)
    assert sorted(Path(r["instance"]).stem for r in rows) == ["fast0", "slow1", "slow2"]
    assert all(r["error"] == "" and r["status"] == "feasible" for r in rows)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_workers_go_when_the_parent_is_killed(slow_batch, sig):
    start, out, started = slow_batch
    proc = start(2, 60)
    try:
        _wait_for(lambda: any(started.iterdir()), proc)
        workers = _children(proc.pid)
        assert len(workers) >= 2
        os.kill(proc.pid, sig)  # the parent only
        _, err = proc.communicate(timeout=20)
        assert _all_gone(workers, 10.0) == []
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)  # leave nothing behind if the test failed
    if sig == signal.SIGTERM:  # handled like Ctrl-C
        assert proc.returncode == 143, err
        assert "interrupted (SIGTERM)" in err and "Traceback" not in err
    assert all(not Path(r["instance"]).stem.startswith("slow") for r in read_results(out))


# ---------------------------------------------------------------------------------------------- settings in the key
def test_another_time_limit_or_params_runs_again_into_new_rows(tiny_dir, tmp_path):
    out = tmp_path / "r.csv"
    first = run_batch(make_tasks([tiny_dir], "insertion"), out, progress=False)
    again = run_batch(make_tasks([tiny_dir], "insertion", time_limit=5), out, progress=False)
    other = run_batch(make_tasks([tiny_dir], "insertion", time_limit=5, params={"improve": False}), out, progress=False)
    refined = run_batch(make_tasks([tiny_dir], "insertion", time_limit=5, refine=True), out, progress=False)
    same = run_batch(make_tasks([tiny_dir], "insertion", time_limit=5.0), out, progress=False)  # 5 == 5.0
    assert [s.ran for s in (first, again, other, refined, same)] == [4, 4, 4, 4, 0]
    rows = read_results(out)
    assert Counter((r["time_limit"], r["params"], r["method"]) for r in rows) == {
        ("none", "", "insertion"): 4,
        ("5.0", "", "insertion"): 4,
        ("5.0", '{"improve": false}', "insertion"): 4,
        ("5.0", "", "insertion+refine"): 4,
    }


def test_an_older_csv_without_time_limit_is_read_but_not_appended_to(tiny_dir, tmp_path):
    path = tmp_path / "old.csv"
    legacy = ",".join(LEGACY_FIELDS) + "\n" + ",".join(["a.json", "greedy", "0"] + [""] * (len(LEGACY_FIELDS) - 3))
    path.write_text(legacy + "\n", encoding="utf-8")
    got = ResultsFile.read(path)
    assert got.legacy and got.rows[0]["instance"] == "a.json" and got.rows[0]["time_limit"] == ""
    before = path.read_bytes()
    with pytest.raises(FormatError, match="older mssbcr without the time_limit column"):
        run_batch(make_tasks([tiny_dir], "insertion"), path, progress=False)
    assert path.read_bytes() == before


# ---------------------------------------------------------------------------------------------- the results file
def test_a_symlink_to_a_csv_in_use_is_refused_and_writes_go_to_the_real_file(tiny_dir, tmp_path):
    real, link = tmp_path / "real.csv", tmp_path / "link.csv"
    link.symlink_to(real)
    tasks = make_tasks([tiny_dir], "insertion")
    with results_lock(real), pytest.raises(mssbcr.exceptions.ResultsBusyError):
        run_batch(tasks, link, progress=False)
    assert run_batch(tasks, link, progress=False).ran == 4
    assert link.is_symlink() and len(read_results(real)) == 4
    assert run_batch(tasks, real, progress=False).ran == 0  # one file, one set of keys, whatever its name


@pytest.mark.parametrize("content", [b'{"a": 1}', b"hello,world", b"\x00\x01binary"])
def test_a_file_that_is_not_a_results_csv_is_refused_and_kept(tiny_dir, tmp_path, content):
    path = tmp_path / "x.json"
    path.write_bytes(content)
    with pytest.raises(FormatError, match="not a mssbcr results CSV"):
        run_batch(make_tasks([tiny_dir], "insertion"), path, progress=False)
    assert path.read_bytes() == content
    empty = tmp_path / "empty.csv"
    empty.write_bytes(b"")
    assert run_batch(make_tasks([tiny_dir], "insertion"), empty, progress=False).ran == 4


# ---------------------------------------------------------------------------------------------- solution files
def _solve_with_solutions(folder, names, tmp_path):
    for name in names:
        write_instance(mssbcr.generators.uniform(2, 4, seed=len(name), name=Path(name).stem), folder / name)
    sols = tmp_path / "sols"
    tasks = make_tasks([folder], "insertion", solutions_dir=sols)
    summary = run_batch(tasks, tmp_path / "r.csv", progress=False)
    return summary, sols, read_results(tmp_path / "r.csv")


@pytest.mark.parametrize(
    "names",
    [
        ["a/b.json", "a b.json", "a__b.json"],  # one flattened name before
        ["ä.json", "ö.json", "日本.json"],  # non-ASCII names collapsed to one
        [("x" * 120) + "/" + ("y" * 200) + ".json", ("x" * 120) + "/" + ("y" * 199) + "z.json"],  # too long
    ],
)
def test_every_run_writes_its_own_solution_file_inside_the_folder(tmp_path, names):
    summary, sols, rows = _solve_with_solutions(tmp_path / "d", names, tmp_path)
    assert summary.ran == len(names) and summary.failed == 0
    files = sorted(sols.iterdir())
    assert len(files) == len(names) and all(f.parent == sols for f in files)
    assert all(len(f.name.encode("utf-8")) <= 200 for f in files)
    for r in rows:  # each file holds the solution of its own row
        assert Path(r["solution"]) in files
        data = json.loads(Path(r["solution"]).read_text(encoding="utf-8"))
        assert data["instance"] == Path(r["instance"]).stem
    if "ä.json" in names:
        assert any(f.name.endswith(f"_d_ä.insertion.s0.{f.name.split('.')[-2]}.json") for f in files)  # readable


def test_a_symlink_planted_in_the_solutions_folder_is_not_followed(tmp_path):
    folder = tmp_path / "d"
    write_instance(mssbcr.generators.uniform(2, 4, seed=0, name="a"), folder / "a.json")
    outside = tmp_path / "outside.txt"
    outside.write_text("keep me", encoding="utf-8")
    (task,) = make_tasks([folder], "insertion", solutions_dir=tmp_path / "sols")
    Path(task.solution_path).symlink_to(outside)
    summary = run_batch([task], tmp_path / "r.csv", progress=False)
    assert summary.failed == 0 and outside.read_text(encoding="utf-8") == "keep me"
    assert not Path(task.solution_path).is_symlink()
    assert mssbcr.read_solution(task.solution_path).num_agents == 2
    assert [p.name for p in (tmp_path / "sols").iterdir()] == [Path(task.solution_path).name]  # no temp left


def test_a_solution_that_cannot_be_written_is_an_error_row_retried_on_resume(tmp_path):
    folder = tmp_path / "d"
    write_instance(mssbcr.generators.uniform(2, 4, seed=0, name="a"), folder / "a.json")
    (task,) = make_tasks([folder], "insertion", solutions_dir=tmp_path / "sols")
    Path(task.solution_path).mkdir()  # something in the way that no write can replace
    out = tmp_path / "r.csv"
    summary = run_batch([task], out, progress=False)
    (row,) = read_results(out)
    assert summary.failed == 1 and row["error"].startswith("could not write the solution file")
    assert row["solution"] == "" and "\n" not in row["error"]
    Path(task.solution_path).rmdir()
    again = run_batch([task], out, progress=False)
    assert again.ran == 1 and again.failed == 0 and read_results(out)[0]["solution"] == task.solution_path


def test_solution_file_names_differ_by_settings():
    from mssbcr.batch import solution_file_name

    names = {
        solution_file_name("d/a.json", "greedy", 0),
        solution_file_name("d/a.json", "greedy", 0, 5.0),
        solution_file_name("d/a.json", "greedy", 0, None, {"improve": False}),
        solution_file_name("d/a.json", "greedy", 1),
        solution_file_name("d/a.json", "greedy+refine", 0),
    }
    assert len(names) == 5 and all(n.startswith("d_a.greedy") for n in names)
    long = solution_file_name("/data/" + "x" * 300 + "/inst_7.json", "greedy", 0)
    assert len(long.encode()) <= 200 and "_inst_7.greedy.s0." in long  # the end of a long path is kept


# ---------------------------------------------------------------------------------------------- parameters
def test_check_params_refuses_a_misspelt_parameter_before_any_run():
    from mssbcr.batch import check_params

    with pytest.raises(InvalidParameterError, match=r"unknown parameter.*'greedy': dept"):
        check_params("greedy", {"dept": 3})
    with pytest.raises(InvalidParameterError, match="ratio must be one of"):
        check_params("insertion", {"ratio": "nope"})
    check_params("insertion", {"improve": False})
    check_params("bruteforce", {})


# ---------------------------------------------------------------------------------------------- warnings
WARNY_METHOD = textwrap.dedent(
    """
    import warnings
    from mssbcr import Outcome, Solution, Status

    def run(instance, *, time_limit, seed):
        '''The empty solution, with a two-line warning (twice: one row keeps it once).'''
        for _ in range(2):
            warnings.warn("first line\\nsecond line", UserWarning)
        return Outcome(Solution.empty(instance.num_agents), Status.FEASIBLE, objective=0.0)
    """
)


@pytest.fixture
def warny_method(tmp_path, monkeypatch):
    (tmp_path / "mssbcr_test_warny.py").write_text(WARNY_METHOD, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    registry.register(mssbcr.MethodSpec(name="test_warny", target="mssbcr_test_warny:run", description="warns"))
    yield "test_warny"
    registry.unregister("test_warny")


def test_warnings_of_worker_runs_are_one_line_each_with_the_run(warny_method, tiny_dir, tmp_path, capfd):
    from mssbcr.cli import main

    out = tmp_path / "r.csv"
    rc = main(["solve", str(tiny_dir), "--method", warny_method, "--jobs", "2", "--out", str(out), "--no-progress"])
    err = capfd.readouterr().err
    assert rc == 0, err
    lines = [ln for ln in err.splitlines() if "UserWarning" in ln]
    files = sorted(str(p) for p in tiny_dir.glob("*.json"))
    assert sorted(lines) == [
        f"mssbcr: warning: {f} (test_warny, seed 0): UserWarning: first line second line" for f in files
    ], err
    assert "first line\nsecond" not in err and "warnings.warn" not in err  # nothing raw from the workers
    assert all(r["warnings"] == "UserWarning: first line second line" for r in read_results(out))


# ---------------------------------------------------------------------------------------------- scanning folders
def test_solution_files_in_a_searched_folder_are_skipped_but_not_when_named(tiny_dir, tmp_path, caplog):
    sols = tiny_dir / "old_solutions"
    sols.mkdir()
    sol = sols / "x.json"
    mssbcr.write_solution(mssbcr.Solution.empty(2), sol, "x")
    with caplog.at_level("WARNING", logger="mssbcr"):
        tasks = make_tasks([tiny_dir], "insertion")
    assert len(tasks) == 4 and all(t.read_error is None for t in tasks)
    assert "skipped 1 JSON file(s) that are not instances (1 'mssbcr.solution.v1')" in caplog.text
    (named,) = make_tasks([sol], "insertion")
    assert "field 'format' must be 'mssbcr.instance.v1'" in named.read_error
    with pytest.raises(FormatError, match="no instance files to solve"):
        make_tasks([sols], "insertion")


def test_both_executors_are_executors_and_workers_see_manual_specs():
    from mssbcr import registry
    from mssbcr.batch import Executor, LocalExecutor

    assert isinstance(LocalExecutor(1), Executor)
    assert not isinstance(object(), Executor)
    dask_executor = pytest.importorskip("mssbcr.dask_executor")
    assert issubclass(dask_executor.DaskExecutor, Executor)
    spec = registry.get("greedy")
    registry.register(dataclasses.replace(spec, name="greedy_alias"))
    try:
        specs = registry.manual_specs()
        assert "greedy_alias" in specs
        specs.clear()  # a copy: the registry is not changed through it
        assert "greedy_alias" in registry.manual_specs()
    finally:
        registry.unregister("greedy_alias")
    assert "greedy_alias" not in registry.manual_specs()


@pytest.mark.parametrize(
    ("exc", "line"),
    [
        (InvalidParameterError("seed must be >= 0, got -1"), "seed must be >= 0, got -1"),  # names the thing itself
        (FormatError(""), "FormatError"),
        (PermissionError(13, "Permission denied", "out.csv"), "out.csv: Permission denied"),
        (OSError(28, "No space left on device"), "No space left on device"),
        (OSError("no errno"), "OSError: no errno"),
        (ZeroDivisionError("division by zero"), "ZeroDivisionError: division by zero"),
        (ValueError("a bug\n  over two lines"), "ValueError: a bug over two lines"),
        (KeyError(), "KeyError"),
    ],
)
def test_an_exception_is_one_line_by_one_rule(exc, line):
    from mssbcr.batch import error_message
    from mssbcr.exceptions import error_message as the_rule

    assert error_message is the_rule  # the batch, the CLI, the executors and the registry share it
    assert error_message(exc) == line


def test_a_stop_signal_inside_a_held_block_is_raised_when_the_block_ends():
    from mssbcr._signals import StopSignals

    done = []
    with StopSignals() as stop, pytest.raises(KeyboardInterrupt):
        with stop.held():
            os.kill(os.getpid(), signal.SIGINT)
            time.sleep(0.05)  # the handler runs here, inside the block: it must not cut it
            done.append("written")
            done.append("counted")
    assert done == ["written", "counted"] and stop.signum == signal.SIGINT


def _helper_state(_: int) -> tuple:
    import signal

    return signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM), signal.set_wakeup_fd(-1)


def test_a_forked_helper_inherits_no_stop_handler_and_no_wakeup_pipe():
    import multiprocessing
    import signal

    from mssbcr._signals import StopSignals, forked_helper

    with StopSignals() as stop:  # the handlers and the wakeup pipe of a CLI run
        assert signal.getsignal(signal.SIGTERM) == stop._handler
        with multiprocessing.get_context("fork").Pool(1, initializer=forked_helper) as pool:
            sigint, sigterm, wakeup = pool.map(_helper_state, [0])[0]
    assert sigint == signal.SIG_IGN and sigterm == signal.SIG_DFL  # terminate() ends it without a traceback
    assert wakeup == -1  # a signal to the helper is not written into the parent's pipe
    assert not stop.check()
