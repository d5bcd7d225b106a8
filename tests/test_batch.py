"""The batch layer (mssbcr.batch) and the results CSV (mssbcr.csvio)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from collections import Counter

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
from mssbcr.csvio import HEADER_LINE, ResultsFile, ResultsWriter, format_row, read_results, results_lock
from mssbcr.exceptions import FormatError, InvalidParameterError, UnknownMethodError
from mssbcr.io import instance_to_dict, write_instance
from mssbcr.result import RECORD_FIELDS

#: A Chao-format TOP file: start (0, 0), three customers, end (4, 0); 2 vehicles, tmax 5.
TINY_TOP = "n 5\nm 2\ntmax 5\n0 0 0\n1 0 4\n2 1 6\n3 0 2\n4 0 0\n"


def _keys(rows):
    return Counter((r["instance"], r["method"], int(r["seed"])) for r in rows)


def _without_time(rows):
    return sorted(({k: v for k, v in r.items() if k != "time_s"} for r in rows),
                  key=lambda r: (r["instance"], r["method"], r["seed"]))


def _task(**changes) -> Task:
    inst = mssbcr.generators.uniform(2, 4, seed=0)
    fields = dict(instance="a.json", instance_json=json.dumps(instance_to_dict(inst)), read_error=None,
                  method="bruteforce", seed=0, time_limit=None, refine=False, params={}, solution_path=None)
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
    registry.register(mssbcr.MethodSpec(name="test_crashy", target="mssbcr_test_crashy:run",
                                        description="empty solution; kills its process on 'crash'"))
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
        assert (r["error"] == "" and r["reward"] == "0.0" and r["status"] == "feasible") or \
            r["error"].startswith("worker process died")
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
    cmd = [sys.executable, "-m", "mssbcr", "solve", str(folder), "--method", "bruteforce", "--seed", *seeds,
           "--out", str(out), "--no-progress"]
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
    for rel in ("b.json", "a/x.json", "a/y.txt", "a/notes.md", ".hidden/z.json",
                "a/.ipynb_checkpoints/w.json", "sols/s.json"):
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
    tasks = make_tasks([tiny_dir], "bruteforce", seeds=[3, 1, 3], time_limit=2.5, params={"x": 1},
                       solutions_dir=tmp_path / "sols")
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
    assert _task().key == ("a.json", "bruteforce", 0)
    assert _task(refine=True, seed=4).key == ("a.json", "bruteforce+refine", 4)


# ---------------------------------------------------------------------------------------------- run_task
def test_run_task_records(tmp_path):
    sol = tmp_path / "s" / "a.json"
    rec = run_task(_task(solution_path=str(sol)))
    assert set(rec) == set(RECORD_FIELDS) and rec["error"] == "" and rec["status"] == "optimal"
    assert rec["instance"] == "a.json"  # the path, not the instance name
    assert mssbcr.read_solution(sol).num_agents == 2


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"read_error": "a.json: malformed JSON", "instance_json": None}, "a.json: malformed JSON"),
        ({"params": {"depth": 3}}, "depth"),  # the backend refuses an unknown parameter
        ({"instance_json": json.dumps(instance_to_dict(mssbcr.generators.uniform(2, 12, seed=0)))},
         "at most 9 nodes"),  # the backend refuses the instance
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
    with pytest.raises(FormatError, match=f"line 2 has 2 values, expected {len(RECORD_FIELDS)}"):
        ResultsWriter(path)


def test_values_are_one_line_and_floats_round_trip(tmp_path):
    path = tmp_path / "r.csv"
    x = 0.1 + 0.2
    with ResultsWriter(path) as w:
        w.write(_record(error="line one\nline two\r\nthree, \"quoted\"", reward=np.float64(x)))
    text = path.read_text(encoding="utf-8")
    assert text.count("\n") == 2
    (row,) = read_results(path)
    assert row["error"] == 'line one line two three, "quoted"'
    assert float(row["reward"]) == x
    with pytest.raises(FormatError, match="outside RECORD_FIELDS: bogus"):
        format_row({"bogus": 1})


def test_drop_keys_rewrites_without_them(tmp_path):
    path = tmp_path / "r.csv"
    with ResultsWriter(path) as w:
        for name in "abc":
            w.write(_record(name, error="boom" if name == "b" else ""))
    assert ResultsFile.read(path).error_keys() == {("b", "m", 0)}
    with ResultsWriter(path, drop_keys=[("b", "m", 0)]) as w:
        w.write(_record("b"))
    assert [r["instance"] for r in read_results(path)] == ["a", "c", "b"]
    assert ResultsFile.read(path).error_keys() == set()
    assert not any(p.name.endswith(".tmp") for p in tmp_path.iterdir())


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
