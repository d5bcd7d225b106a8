"""The TOP readers: tiny named files, malformed files (file, line and what was expected), the shipped Chao
(1996) and multi-source benchmark files, and best_known.csv checked against the instances it describes."""

from __future__ import annotations

import csv
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

import mssbcr
from mssbcr import FormatError
from mssbcr.top import BestKnown, read_top, read_top_best_known

DATA = Path(__file__).parent / "data"
ROOT = Path(__file__).resolve().parent.parent
TOP = ROOT / "instances" / "top"
CHAO = sorted((TOP / "chao1996").glob("*.txt"))
MSTOP = sorted((TOP / "mstop_multisource").glob("*.txt"))

# From instances/top/README.md: instances, customers and total customer reward per Chao set.
SETS = {
    "1": (54, 30, 285),
    "2": (33, 19, 450),
    "3": (60, 31, 800),
    "4": (60, 98, 1306),
    "5": (78, 64, 1680),
    "6": (42, 62, 1344),
    "7": (60, 100, 1458),
}


def _reachable(inst: mssbcr.Instance) -> np.ndarray:
    """Nodes some agent can serve alone: start -> node -> end within its budget."""
    d, D = inst.dist, inst.num_depots
    trip = d[inst.starts][:, D:] + d[D:, :][:, inst.ends].T
    return (trip <= inst.budgets[:, None] + 1e-9).any(axis=0)


# ----------------------------------------------------------------------------------- tiny files
def test_chao_with_distinct_start_and_end():
    inst = mssbcr.read_instance(DATA / "TinyChaoStartNotEnd.txt")  # CRLF line endings, tabs
    assert inst.name == "TinyChaoStartNotEnd"
    assert inst.depots.tolist() == [[0.0, 0.0], [4.0, 0.0]]
    assert inst.nodes.tolist() == [[1.0, 0.0], [2.0, 0.0], [3.0, 1.0], [1.0, 5.0]]
    assert inst.rewards.tolist() == [10.0, 20.0, 30.0, 40.0]
    assert inst.starts.tolist() == [0, 0] and inst.ends.tolist() == [1, 1]
    assert inst.budgets.tolist() == [7.5, 7.5]
    assert inst.distances is None  # Euclidean on the coordinates, not rounded
    ev = mssbcr.evaluate(inst, [[0, 1, 2], []])  # 1 + 1 + sqrt(2) + sqrt(2)
    assert ev.length == pytest.approx(2 + 2 * np.sqrt(2))
    assert mssbcr.evaluate(inst, [[], []]).length == 0.0


def test_chao_with_a_shared_depot_has_one_depot():
    inst = read_top(DATA / "TinyChaoSharedDepot.txt")
    assert inst.num_depots == 1 and inst.num_agents == 3 and inst.num_nodes == 2
    assert inst.starts.tolist() == inst.ends.tolist() == [0, 0, 0]
    assert inst.rewards.tolist() == [7.0, 9.0]


def test_multi_source():
    inst = read_top(DATA / "TinyMultiSource.txt")
    # two sources (2 and 1 vehicles), then the destination; the zero-score point stays a node
    assert inst.depots.tolist() == [[0.0, 0.0], [10.0, 0.0], [5.0, 1.0]]
    assert inst.starts.tolist() == [0, 0, 1] and inst.ends.tolist() == [2, 2, 2]
    assert inst.nodes.tolist() == [[1.0, 1.0], [9.0, 1.0], [5.0, 0.0], [5.0, 3.0]]
    assert inst.rewards.tolist() == [5.0, 6.0, 0.0, 8.0]
    assert inst.budgets.tolist() == [9.0, 9.0, 9.0]


def test_multi_source_destination_at_a_source_reuses_its_depot(tmp_path):
    text = (DATA / "TinyMultiSource.txt").read_text().replace("5.0\t1.0\t0\t0\t0", "10.0\t0.0\t0\t0\t0")
    (tmp_path / "same.txt").write_text(text)
    inst = read_top(tmp_path / "same.txt")
    assert inst.num_depots == 2 and inst.ends.tolist() == [1, 1, 1]


CHAO_TEXT = "n 6\nm 2\ntmax 7.5\n0 0 0\n1 0 10\n2 0 20\n3 1 30\n1 5 40\n4 0 0\n"
MSTOP_TEXT = (DATA / "TinyMultiSource.txt").read_text()


@pytest.mark.parametrize(
    ("text", "message"),
    [
        # an empty file
        ("", "expected header line 1 'n <number of points>', but the file ends"),
        # the tmax line is missing: line 3 is a point row
        (CHAO_TEXT.replace("tmax 7.5\n", ""), "line 3: expected 'tmax <route-length budget>', got '0 0 0'"),
        # header keys in the wrong order
        (CHAO_TEXT.replace("n 6\nm 2", "m 2\nn 6"), "line 1: expected 'n <number of points>', got 'm 2'"),
        # n is not an integer
        (CHAO_TEXT.replace("n 6", "n 6.5"), "line 1: n must be a non-negative integer, got '6.5'"),
        (CHAO_TEXT.replace("n 6", "n six"), "line 1: n must be a number, got 'six'"),
        # no vehicles
        (CHAO_TEXT.replace("m 2", "m 0"), "line 2: m must be >= 1, got 0"),
        # a negative or non-finite budget
        (CHAO_TEXT.replace("tmax 7.5", "tmax -1"), "line 3: tmax must be a finite number >= 0, got '-1'"),
        (CHAO_TEXT.replace("tmax 7.5", "tmax nan"), "line 3: tmax must be a finite number >= 0, got 'nan'"),
        # header only
        ("n 2\nm 1\ntmax 3\n", "expected point rows after the header, but the file ends"),
        # a point row with a missing column
        (
            CHAO_TEXT.replace("2 0 20", "2 0"),
            "line 6: expected 3 columns 'x y score' like the first point row, got 2",
        ),
        # neither format
        (
            CHAO_TEXT.replace("0 0 0\n1 0", "0 0 0 0\n1 0", 1),
            "line 4: expected 3 columns 'x y score' (Chao TOP)",
        ),
        # a coordinate that is not a number, or not finite
        (CHAO_TEXT.replace("1 0 10", "one 0 10"), "line 5: x must be a number, got 'one'"),
        (CHAO_TEXT.replace("1 0 10", "1 inf 10"), "line 5: y must be finite, got 'inf'"),
        # a negative score
        (CHAO_TEXT.replace("3 1 30", "3 1 -30"), "line 7: score must be >= 0, got '-30'"),
        # n disagrees with the rows
        (CHAO_TEXT.replace("n 6", "n 7"), "header line 1 says n = 7 points, but 6 point rows follow"),
        # the start and end points carry no score
        (
            CHAO_TEXT.replace("0 0 0\n", "0 0 5\n", 1),
            "line 4: the start point (first point row) must have score 0",
        ),
        (
            CHAO_TEXT.replace("4 0 0", "4 0 1"),
            "line 9: the end point (last point row) must have score 0, got 1",
        ),
        # multi-source: vehicle counts that do not add up to m
        (MSTOP_TEXT.replace("m 3", "m 4"), "line 2: m = 4 vehicles, but the sources start 3 (sum of v)"),
        # multi-source: s must be 0 or 1, v an integer, v = 0 off the sources
        (
            MSTOP_TEXT.replace("1.0\t1.0\t5\t0\t0", "1.0\t1.0\t5\t2\t0"),
            "line 6: s must be 0 or 1 (1 = source), got 2",
        ),
        (MSTOP_TEXT.replace("0.0\t0.0\t0\t1\t2", "0.0\t0.0\t0\t1\t1.5"), "line 4: v must be a vehicle count"),
        (
            MSTOP_TEXT.replace("1.0\t1.0\t5\t0\t0", "1.0\t1.0\t5\t0\t1"),
            "line 6: v must be 0 for a point that is not",
        ),
        # multi-source: a source with no vehicle, with a score, or the destination as a source
        (
            MSTOP_TEXT.replace("10.0\t0.0\t0\t1\t1", "10.0\t0.0\t0\t1\t0"),
            "line 5: a source must start v >= 1",
        ),
        (
            MSTOP_TEXT.replace("10.0\t0.0\t0\t1\t1", "10.0\t0.0\t3\t1\t1"),
            "line 5: the source must have score 0",
        ),
        (
            MSTOP_TEXT.replace("5.0\t1.0\t0\t0\t0", "5.0\t1.0\t0\t1\t1"),
            "line 10: the last point is the destination",
        ),
        # multi-source: no source at all
        ("n 2\nm 1\ntmax 3\n0 0 0 0 0\n1 1 0 0 0\n", "no point row is a source (s = 1)"),
    ],
)
def test_malformed_files_name_file_line_and_expectation(text, message, tmp_path):
    path = tmp_path / "bad.txt"
    path.write_text(text)
    with pytest.raises(FormatError, match=re.escape(f"{path}") + r"(, |: ).*" + re.escape(message)):
        read_top(path)


def test_missing_file():
    with pytest.raises(FormatError, match="no such file"):
        read_top(DATA / "NoSuchFile.txt")


# ------------------------------------------------------------------------------- shipped benchmark
def test_chao_sets_counts_sizes_depots_and_total_reward():
    assert len(CHAO) == 387
    per_set: Counter[str] = Counter()
    for path in CHAO:
        inst = read_top(path)
        s, m, _ = path.stem[1:].split(".")
        per_set[s] += 1
        _, customers, total = SETS[s]
        assert inst.name == path.stem
        assert inst.num_nodes == customers and inst.num_agents == int(m)
        assert inst.rewards.sum() == total
        assert inst.num_depots == (1 if s == "7" else 2)
        assert inst.starts.tolist() == [0] * int(m)
        assert inst.ends.tolist() == [inst.num_depots - 1] * int(m)
        assert len(set(inst.budgets.tolist())) == 1
    assert per_set == {s: v[0] for s, v in SETS.items()}


def test_chao_file_spot_checks():
    inst = read_top(TOP / "chao1996" / "p1.2.a.txt")
    assert inst.depots.tolist() == [[10.5, 14.4], [11.2, 14.1]]
    assert inst.nodes[0].tolist() == [18.0, 15.9] and inst.rewards[0] == 10.0
    assert inst.budgets.tolist() == [2.5, 2.5]
    inst = read_top(TOP / "chao1996" / "p7.4.t.txt")
    assert inst.depots.tolist() == [[35.0, 35.0]] and inst.num_agents == 4 and inst.num_nodes == 100
    assert inst.nodes[0].tolist() == [15.0, 30.0] and inst.rewards[0] == 26.0


def test_multi_source_files():
    assert len(MSTOP) == 56
    for path in MSTOP:
        inst = read_top(path)
        groups = path.stem.split("_")[0][1:]  # g123 merges sets 1, 2 and 3: one source each
        assert inst.num_agents == int(path.stem.split("_")[1]) * len(groups)
        assert len(set(inst.starts.tolist())) == len(groups)
        assert len(set(inst.ends.tolist())) == 1
    inst = read_top(TOP / "mstop_multisource" / "g123_2_c.txt")
    assert (inst.num_depots, inst.num_nodes, inst.num_agents) == (4, 80, 6)
    assert inst.starts.tolist() == [0, 0, 1, 1, 2, 2] and inst.ends.tolist() == [3] * 6
    assert inst.depots[3].tolist() == [11.2, 14.1] and inst.budgets[0] == 12.5


# --------------------------------------------------------------------------------- best_known.csv
def _csv_rows() -> list[dict[str, str]]:
    with (TOP / "best_known.csv").open(newline="") as f:
        return list(csv.DictReader(f))


def test_best_known_covers_every_chao_instance():
    best = read_top_best_known()
    assert set(best) == {p.stem for p in CHAO}
    # the literature's best-known values (instances/top/README.md): p4.2.j is a set-4 branch-cut-and-price optimum
    assert best["p4.2.j"] == BestKnown(965.0, True)
    assert best["p1.2.a"] == BestKnown(0.0, True)
    assert sum(b.proven for b in best.values()) == 155
    # Chao's too-high values replaced by the literature's (p5.3.e 110, p6.4.k 546 before)
    assert (best["p5.3.e"].value, best["p6.4.k"].value) == (95.0, 528.0)
    # Chao's heuristic values above the optimum that exact backends prove with real-valued distances
    assert (best["p1.3.h"], best["p1.3.o"], best["p2.3.h"]) == (
        BestKnown(70.0, True),
        BestKnown(205.0, True),
        BestKnown(165.0, True),
    )
    assert read_top_best_known(TOP / "best_known.csv") == best


def test_best_known_agrees_with_reachability():
    """Optimum 0 'no customer reachable' and 'all reachable customers collected' follow from the data alone:
    they pin the reader's depots, budgets and distances to the ones the reference values were made with."""
    checked = Counter()
    for row in _csv_rows():
        inst = read_top(TOP / "chao1996" / f"{row['instance']}.txt")
        reach = _reachable(inst)
        value = float(row["best_known"])
        if value == 0.0:
            assert not reach.any(), row["instance"]
            checked["zero"] += 1
        else:
            assert reach.any(), row["instance"]
            assert value <= inst.rewards[reach].sum(), row["instance"]
        if "all reachable customers collected" in row["source"]:
            assert value == inst.rewards[reach].sum(), row["instance"]
            checked["all"] += 1
    assert checked == {"zero": 34, "all": 59}


@pytest.mark.parametrize("path", sorted((DATA / "top_solutions").glob("*.json")), ids=lambda p: p.stem)
def test_shipped_solutions_reach_best_known_and_are_feasible(path):
    inst = read_top(TOP / "chao1996" / f"{path.stem}.txt")
    ev = mssbcr.evaluate(inst, mssbcr.read_solution(path))
    assert ev.feasible
    assert ev.reward == read_top_best_known()[path.stem].value


def test_there_are_shipped_solutions():
    assert len(list((DATA / "top_solutions").glob("*.json"))) >= 4


@pytest.mark.parametrize(
    ("text", "message"),
    [
        # another header
        ("name,value\np1,3\n", "line 1: expected the header instance,best_known,source,proven_optimal"),
        # a value that is not a number
        ("instance,best_known,source,proven_optimal\np1,ten,x,yes\n", "line 2: best_known must be a number"),
        # a negative value
        (
            "instance,best_known,source,proven_optimal\np1,-1,x,yes\n",
            "line 2: best_known must be finite and >= 0",
        ),
        # an unknown proof flag
        (
            "instance,best_known,source,proven_optimal\np1,1,x,maybe\n",
            "line 2: proven_optimal must be yes, no or",
        ),
        # a missing column
        ("instance,best_known,source,proven_optimal\np1,1,x\n", "line 2: expected 4 columns, got 3"),
        # the same instance twice
        (
            "instance,best_known,source,proven_optimal\np1,1,x,no\np1,2,x,no\n",
            "line 3: instance 'p1' appears twice",
        ),
    ],
)
def test_malformed_best_known(text, message, tmp_path):
    path = tmp_path / "bk.csv"
    path.write_text(text)
    with pytest.raises(FormatError, match=re.escape(f"{path}, {message}")):
        read_top_best_known(path)


@pytest.mark.parametrize(
    ("fixture", "message"),
    [
        ("ChaoGarbageLine.txt", "line 5: x must be a number, got 'hello'"),
        ("ChaoMillionPointsDeclaredThreeGiven.txt", "header line 1 says n = 1000000 points, but 3 point rows follow"),
        ("ChaoNegativeVehicles.txt", "line 2: m must be a non-negative integer, got '-2'"),
        # [tmax] * 10**20 raised OverflowError: cannot fit 'int' into an index-sized integer
        ("ChaoVehicleCountBeyondIndex.txt", "line 2: m must be at most 9223372036854775807, got '100000000000000"),
        # the score is echoed cut short, not as 5001 digits
        ("ChaoScoreWith5001Digits.txt", "line 5: score must be finite, got '1000000000"),
        # [0] * int(1e30) raised OverflowError: the count is checked against m before the list grows
        ("MstopSourceWith1e30Vehicles.txt", "line 2: m = 1 vehicles, but the sources start more (sum of v, up to"),
    ],
)
def test_hostile_top_files_give_one_short_sentence(fixture, message):
    path = DATA / fixture
    with pytest.raises(FormatError) as info:
        read_top(path)
    text = str(info.value)
    assert text.startswith(f"{path}") and message in text and "\n" not in text and len(text) < 200
