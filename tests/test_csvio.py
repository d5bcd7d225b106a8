"""The results CSV reader and writer (mssbcr.csvio): the ``stats`` column round trip, malformed rows refused in
one sentence naming the line, the field and the value, and CSVs from before the ``stats`` column resumed.

``tests/data/ResultsCsvBeforeStatsColumn.csv`` was written by the batch of the version before the ``stats``
column (greedy on ``ConformanceUniformM2N6.json`` and ``MalformedJson.json``, seeds 0 and 1: two results and
two error rows, instance paths relative to the repository root).
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

import mssbcr
from mssbcr.batch import make_tasks, run_batch
from mssbcr.csvio import (
    FIELDS,
    HEADER_LINE,
    LEGACY_FIELDS,
    PRE_STATS_FIELDS,
    ResultsFile,
    ResultsWriter,
    drop_method_rows,
    format_row,
    read_results,
    row_key,
    row_stats,
    upgrade_legacy,
)
from mssbcr.exceptions import FormatError
from mssbcr.result import json_safe, stats_text

REPO = Path(__file__).resolve().parents[1]
OLD_CSV = REPO / "tests" / "data" / "ResultsCsvBeforeStatsColumn.csv"
INSTANCE = "tests/data/ConformanceUniformM2N6.json"
BROKEN = "tests/data/MalformedJson.json"


def _record(**changes) -> dict:
    """A complete record of a run that found a solution (all columns, texts as the writer makes them)."""
    rec = {
        "instance": "a.json",
        "method": "greedy",
        "seed": 0,
        "status": "feasible",
        "reward": 2.5,
        "length": 3.0,
        "rpcb": 0.8,
        "vlp": 1.0,
        "feasible": True,
        "bound": "",
        "gap": "",
        "time_s": 0.01,
        "num_nodes": 6,
        "num_agents": 2,
        "num_visited": 4,
        "error": "",
        "params": "",
        "stats": "",
        "time_limit": "none",
        "solution": "",
        "warnings": "",
    }
    rec.update(changes)
    return rec


@pytest.fixture
def in_repo(monkeypatch):
    """Run from the repository root, where the old CSV's relative instance paths point."""
    monkeypatch.chdir(REPO)


# ---------------------------------------------------------------------------------------------- stats
def test_a_solve_s_stats_come_back_from_the_csv(tmp_path):
    inst = mssbcr.generators.uniform(2, 6, seed=0)
    result = mssbcr.solve(inst, "greedy", seed=0)
    assert result.stats["iterations"] > 0  # greedy reports its work: something to round-trip
    path = tmp_path / "r.csv"
    with ResultsWriter(path) as w:
        w.write({**result.to_record(), "time_limit": "none"})
    (row,) = read_results(path)
    assert row_stats(row) == json.loads(json.dumps(result.stats))
    assert row["stats"] == stats_text(result.stats) and "\n" not in row["stats"]


def test_numpy_scalars_and_non_finite_floats_are_written_as_json(tmp_path):
    stats = {
        "int": np.int64(7),
        "float": np.float32(0.5),
        "flag": np.bool_(True),
        "inf": math.inf,
        "minus_inf": -np.inf,
        "nan": np.float64("nan"),
        "array": np.array([[1, 2], [3, 4]]),
        "nested": {"status": mssbcr.Status.OPTIMAL, 3: (1.0, None)},
        "names": {"b", "a"},
    }
    path = tmp_path / "r.csv"
    with ResultsWriter(path) as w:
        w.write(_record(stats=stats))  # a record built by hand may carry the dict itself
    (row,) = read_results(path)
    assert row_stats(row) == {
        "int": 7,
        "float": 0.5,
        "flag": True,
        "inf": "inf",
        "minus_inf": "-inf",
        "nan": "nan",
        "array": [[1, 2], [3, 4]],
        "nested": {"status": "optimal", "3": [1.0, None]},
        "names": ["a", "b"],
    }
    assert "NaN" not in row["stats"] and "Infinity" not in row["stats"]  # strict JSON, readable anywhere


def test_stats_text_is_canonical_and_empty_for_none():
    assert stats_text({}) == stats_text(None) == ""
    assert stats_text({"b": 1, "a": [1.5]}) == '{"a":[1.5],"b":1}'
    assert json_safe(np.float64(0.1)) == 0.1 and type(json_safe(np.int32(3))) is int


def test_a_run_task_record_carries_the_methods_stats_into_the_batch_csv(tmp_path, in_repo):
    out = tmp_path / "r.csv"
    run_batch(make_tasks([INSTANCE], "greedy", seeds=[0]), out, progress=False)
    (row,) = read_results(out)
    assert row_stats(row)["stopped"] == "exhausted" and row_stats(row)["iterations"] == 6


# ---------------------------------------------------------------------------------------------- malformed rows
@pytest.mark.parametrize(
    ("field", "value", "must"),
    [
        ("seed", "x", "an integer"),  # the key would not parse
        ("seed", "", "an integer"),
        ("reward", "lots", "a number or empty"),
        ("time_s", "1,5", "a number or empty"),  # a decimal comma
        ("num_nodes", "6.5", "an integer or empty"),
        ("feasible", "yes", "True, False or empty"),
        ("time_limit", "-1.0", "none or a number of seconds > 0"),
        ("time_limit", "forever", "none or a number of seconds > 0"),
        ("params", "[1, 2]", "a JSON object or empty"),  # JSON, but not an object
        ("stats", "{not json", "a JSON object or empty"),
        ("stats", "42", "a JSON object or empty"),
        ("stats", "[" * 5000, "a JSON object or empty"),  # nested too deeply to parse
    ],
)
def test_a_malformed_row_is_one_sentence_naming_line_field_and_value(tmp_path, field, value, must):
    path = tmp_path / "bad.csv"
    path.write_text(HEADER_LINE + format_row(_record()) + format_row(_record(**{"seed": 1, field: value})))
    with pytest.raises(FormatError) as info:
        ResultsFile.read(path)
    shown = repr(value) if len(repr(value)) <= 60 else repr(value)[:57] + "..."
    assert str(info.value) == f"{path}: line 3: field {field!r} must be {must}, got {shown}"
    before = path.read_bytes()
    with pytest.raises(FormatError, match=f"line 3: field '{field}'"):
        ResultsWriter(path)  # a batch refuses it the same way and leaves it as it is
    assert path.read_bytes() == before


def test_a_row_with_a_value_too_many_names_its_line(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text(HEADER_LINE + format_row(_record()) + format_row(_record()).rstrip("\n") + ",extra\n")
    with pytest.raises(FormatError, match=rf"line 3 has {len(FIELDS) + 1} values, expected {len(FIELDS)}$"):
        ResultsFile.read(path)


def test_row_stats_refuses_a_cell_that_is_not_an_object():
    assert row_stats({"stats": ""}) == {} and row_stats({}) == {}
    with pytest.raises(FormatError, match=r"^field 'stats' must be a JSON object or empty, got '\[1\]'$"):
        row_stats({"stats": "[1]"})


def test_a_row_written_by_hand_with_canonical_texts_is_accepted(tmp_path):
    path = tmp_path / "r.csv"
    hand = _record(seed="3", time_limit="20", params='{"b": 1, "a": 2}', feasible="False", reward="inf")
    path.write_text(HEADER_LINE + format_row(hand))
    (row,) = ResultsFile.read(path).rows
    assert row_key(row) == ("a.json", "greedy", 3, "20.0", '{"a": 2, "b": 1}')


# ---------------------------------------------------------------------------------------------- older files
def test_an_old_csv_without_stats_reads_with_empty_stats():
    old = ResultsFile.read(OLD_CSV)
    assert old.header == PRE_STATS_FIELDS and not old.legacy and len(old.rows) == 4
    assert all(r["stats"] == "" and row_stats(r) == {} for r in old.rows)
    assert all(tuple(r) == FIELDS for r in old.rows)


def test_an_old_csv_without_stats_resumes_and_gets_the_column(tmp_path, in_repo):
    out = tmp_path / "old.csv"
    out.write_bytes(OLD_CSV.read_bytes())
    before = {row_key(r): r for r in read_results(OLD_CSV)}
    tasks = make_tasks([INSTANCE, BROKEN], "greedy", seeds=[0, 1, 2])
    summary = run_batch(tasks, out, progress=False)
    # seed 2 is new (2 rows); the two error rows of the old file are retried (still errors); results are kept
    assert (summary.total, summary.skipped, summary.ran, summary.failed) == (6, 2, 4, 3)
    assert out.read_text(encoding="utf-8").startswith(HEADER_LINE)
    rows = {row_key(r): r for r in read_results(out)}
    assert len(rows) == 6
    for seed in (0, 1):  # the old results, as they were, with an empty stats cell
        key = (INSTANCE, "greedy", seed, "none", "")
        assert rows[key] == before[key] and rows[key]["stats"] == ""
    assert row_stats(rows[(INSTANCE, "greedy", 2, "none", "")])["iterations"] == 6
    assert run_batch(tasks, out, progress=False, retry_errors=False).ran == 0  # and it resumes from there
    assert not list(tmp_path.glob(".*.tmp"))


def test_an_old_csv_with_only_its_header_is_started_again_with_the_current_one(tmp_path):
    path = tmp_path / "old.csv"
    path.write_text(",".join(PRE_STATS_FIELDS) + "\n")
    with ResultsWriter(path) as w:
        w.write(_record(stats={"x": 1}))
    assert path.read_text() == HEADER_LINE + format_row(_record(stats='{"x":1}'))


def test_an_old_header_cut_by_a_kill_is_still_a_results_csv(tmp_path):
    path = tmp_path / "cut.csv"
    path.write_text(",".join(PRE_STATS_FIELDS)[:-12])  # the old header, cut inside "solution,warnings"
    assert ResultsFile.read(path).rows == ()
    with ResultsWriter(path) as w:
        w.write(_record())
    assert path.read_text() == HEADER_LINE + format_row(_record())


def test_redo_on_an_old_csv_upgrades_it_less_those_rows(tmp_path):
    path = tmp_path / "old.csv"
    kept = {k: v for k, v in _record(method="insertion").items() if k != "stats"}
    path.write_text(OLD_CSV.read_text() + format_row(kept, PRE_STATS_FIELDS))
    assert drop_method_rows(path, ["greedy"]) == 4
    assert path.read_text() == HEADER_LINE + format_row(_record(method="insertion"))


def test_the_oldest_csv_upgraded_gets_the_current_header(tmp_path):
    path = tmp_path / "oldest.csv"
    old = [{k: r[k] for k in LEGACY_FIELDS} for r in read_results(OLD_CSV)]
    path.write_text(",".join(LEGACY_FIELDS) + "\n" + "".join(format_row(r, LEGACY_FIELDS) for r in old))
    assert ResultsFile.read(path).legacy
    tasks = make_tasks([REPO / INSTANCE], "greedy", seeds=[0, 1])  # their keys name the file as given
    fixed = [(INSTANCE, *t.key[1:]) for t in tasks] + [(BROKEN, *t.key[1:]) for t in tasks]

    class _Run:  # anything with a key: the runs that made the file
        def __init__(self, key):
            self.key = key

    assert upgrade_legacy(path, [_Run(k) for k in fixed]) == 4
    got = ResultsFile.read(path)
    assert got.header == FIELDS and [r["time_limit"] for r in got.rows] == ["none"] * 4
