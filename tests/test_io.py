"""JSON instance and solution files: exact round trips, and malformed files that raise FormatError naming
the file and the field."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

import mssbcr
from mssbcr import FormatError, InvalidInstanceError
from mssbcr.io import INSTANCE_FORMAT, instance_from_dict, instance_to_dict

DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize("fixture", ["TinyTwoAgentsOwnDepots", "StartNotEndDepots", "ExplicitAsymmetricMatrix"])
def test_instance_round_trip_is_exact(fixture, tmp_path):
    inst = mssbcr.read_instance(DATA / f"{fixture}.json")
    assert inst.name == fixture
    back = mssbcr.read_instance(mssbcr.write_instance(inst, tmp_path / "deep" / "er" / "x.json"))
    assert back == inst
    assert (back.distances is None) == (inst.distances is None)


def test_round_trip_keeps_every_float_bit(tmp_path):
    # values that do not survive a short decimal repr unless written with repr precision
    inst = mssbcr.Instance(
        depots=[[0.1 + 0.2, 1 / 3]],
        nodes=[[np.nextafter(0.5, 1.0), 2.0 / 7.0]],
        rewards=[1e-300],
        budgets=[np.pi],
        name="bits",
    )
    back = mssbcr.read_instance(mssbcr.write_instance(inst, tmp_path / "bits.json"))
    assert back == inst
    assert back.depots[0, 0] == 0.1 + 0.2 and back.budgets[0] == np.pi


def test_files_are_deterministic(tmp_path):
    inst = mssbcr.read_instance(DATA / "TinyTwoAgentsOwnDepots.json")
    a = mssbcr.write_instance(inst, tmp_path / "a.json").read_bytes()
    b = mssbcr.write_instance(inst, tmp_path / "b.json").read_bytes()
    assert a == b
    assert json.loads(a)["format"] == INSTANCE_FORMAT


def test_dict_form_round_trip_and_agents():
    inst = mssbcr.read_instance(DATA / "StartNotEndDepots.json")
    d = instance_to_dict(inst)
    assert d["agents"] == [{"start": 0, "end": 1, "budget": 3.7}]
    assert d["distances"] is None
    assert instance_from_dict(d) == inst


def test_an_agent_without_end_is_a_closed_tour():
    d = instance_to_dict(mssbcr.read_instance(DATA / "TinyTwoAgentsOwnDepots.json"))
    for a in d["agents"]:
        del a["end"]
    inst = instance_from_dict(d)
    assert inst.ends.tolist() == inst.starts.tolist() == [0, 1]


def test_solution_round_trip(tmp_path):
    sol = mssbcr.read_solution(DATA / "SolutionTinyTwoAgents.json")
    assert sol.tours == ((0, 1), (2,))
    back = mssbcr.read_solution(mssbcr.write_solution(sol, tmp_path / "s.json", instance_name="tiny"))
    assert back == sol
    inst = mssbcr.read_instance(DATA / "TinyTwoAgentsOwnDepots.json")
    assert mssbcr.evaluate(inst, back).reward == 6.0


def test_txt_files_go_to_the_top_reader():
    inst = mssbcr.read_instance(DATA / "TinyChaoStartNotEnd.txt")
    assert inst.name == "TinyChaoStartNotEnd" and inst.num_depots == 2


@pytest.mark.parametrize(
    ("fixture", "error", "message"),
    [
        # truncated JSON: the line and column of the problem
        ("MalformedJson", FormatError, "malformed JSON at line 6, column 1"),
        # a file of another format or version
        (
            "WrongFormatTag",
            FormatError,
            "field 'format' must be 'mssbcr.instance.v1', got 'mssbcr.instance.v0'",
        ),
        # a required field missing
        ("MissingRewards", FormatError, "missing field 'rewards'"),
        # NaN and Infinity are not JSON numbers; the message names the field holding them
        ("NaNReward", FormatError, "field rewards[0] is NaN, which is not allowed"),
        ("InfinityBudget", FormatError, "field agents[0].budget is Infinity, which is not allowed"),
        # an agent without its budget
        ("AgentMissingBudget", FormatError, "agents[1] is missing field 'budget'"),
        # a field of the wrong JSON type
        ("RewardsNotAList", FormatError, "field 'rewards' must be list, got str"),
        ("AgentBudgetIsText", FormatError, "agents[0].budget must be a number, got '5'"),
        # not an object at all
        ("TopLevelList", FormatError, "expected a JSON object, got list"),
        # well-formed JSON with invalid data: the model's error, prefixed with the file
        ("NegativeBudget", InvalidInstanceError, "agents[0].budget must be finite and >= 0, got -1.0"),
        # a JSON true or a quoted number where a number belongs: numpy would read them as 1.0 and 3.0
        ("RewardIsTrue", InvalidInstanceError, "rewards[1] must be a number, got True"),
        ("NodeCoordIsText", InvalidInstanceError, "nodes[2][0] must be a number, got '3.0'"),
        ("DistancesAsText", InvalidInstanceError, "distances[0][1] must be a number, got '1.0'"),
        # rows of different lengths: the message names the row, not the whole array
        (
            "NodeWithThreeCoords",
            InvalidInstanceError,
            "nodes[1] has 2 entries but nodes[0] has 3 entries: every row must have the same length",
        ),
        (
            "DistancesRaggedRow",
            InvalidInstanceError,
            "distances[3] has 5 entries but distances[0] has 6 entries: every row must have the same length",
        ),
        # a misspelt optional field would silently fall back to its default (Euclidean, a closed tour)
        ("MisspeltDistancesField", FormatError, "unknown field 'distance' in the instance (known fields: "),
        ("AgentMisspeltEnd", FormatError, "unknown field 'ned' in agents[1] (known fields: start, end, budget)"),
    ],
)
def test_malformed_instance_files(fixture, error, message):
    path = DATA / f"{fixture}.json"
    with pytest.raises(error, match=re.escape(f"{path}: {message}")):
        mssbcr.read_instance(path)


@pytest.mark.parametrize(
    ("fixture", "message"),
    [
        # an instance tag where a solution is expected
        ("SolutionWrongFormatTag", "field 'format' must be 'mssbcr.solution.v1', got 'mssbcr.instance.v1'"),
        # a node index that is not an integer
        ("SolutionFloatNode", "tours[0][0] must be an integer node index, got 0.5"),
        # no tours at all
        ("SolutionMissingTours", "missing field 'tours'"),
        # a field the format does not have (a claimed reward is never read back, so it is refused)
        ("SolutionExtraField", "unknown field 'reward' in the solution (known fields: format, instance, tours)"),
    ],
)
def test_malformed_solution_files(fixture, message):
    path = DATA / f"{fixture}.json"
    with pytest.raises(FormatError, match=re.escape(f"{path}: {message}")):
        mssbcr.read_solution(path)


def test_missing_file_directory_and_binary(tmp_path):
    with pytest.raises(FormatError, match=re.escape(f"{tmp_path / 'nope.json'}: no such file")):
        mssbcr.read_instance(tmp_path / "nope.json")
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(FormatError, match="is a directory"):
        mssbcr.read_instance(tmp_path / "dir.json")
    (tmp_path / "bin.json").write_bytes(b'{"format": "\xff\xfe"}')
    with pytest.raises(FormatError, match=re.escape(f"{tmp_path / 'bin.json'}: not UTF-8 text")):
        mssbcr.read_instance(tmp_path / "bin.json")


def test_a_byte_order_mark_is_ignored():
    # Windows editors save UTF-8 with a leading BOM; it is not part of the JSON
    assert (DATA / "TinyWithByteOrderMark.json").read_bytes()[:3] == b"\xef\xbb\xbf"
    inst = mssbcr.read_instance(DATA / "TinyWithByteOrderMark.json")
    assert inst.name == "TinyWithByteOrderMark" and inst.num_nodes == 4


def test_format_error_is_a_value_error():
    with pytest.raises(ValueError, match="missing field 'rewards'"):
        mssbcr.read_instance(DATA / "MissingRewards.json")


# ---------------------------------------------------------------------------------------------- hostile files
@pytest.mark.parametrize(
    ("fixture", "error", "message"),
    [
        # 5000 levels of [[[...]]]: json.loads raised RecursionError; the message names the field
        (
            "DeeplyNestedInstance.json",
            FormatError,
            "field nodes[0][0]... is nested too deeply (more than 100 levels of lists and objects)",
        ),
        # deep, but within the parser's reach: the walk stops at the level where a number belongs
        ("NodesNested900Deep.json", InvalidInstanceError, "nodes[0][0] must be a number, got a list of 1 entry"),
        # beyond Python's 4300-digit int limit: json.loads raised ValueError
        ("RewardWith5001Digits.json", FormatError, "field rewards[1] is an integer of 5001 digits, too large"),
        # beyond the largest float: float(int) raised OverflowError
        (
            "BudgetWith401Digits.json",
            InvalidInstanceError,
            "agents[0].budget must be finite, got an integer of about 401 digits, beyond the largest float",
        ),
        (
            "DistanceWith401Digits.json",
            InvalidInstanceError,
            "distances[1][2] must be finite, got an integer of about 401 digits",
        ),
        (
            "StartDepotWith401Digits.json",
            InvalidInstanceError,
            "agents[0].start must be a depot index in [0, 0], got an integer of about 401 digits",
        ),
        # finite coordinates whose distance is not (it was inf, and plot crashed on the axis limits)
        (
            "CoordinateTooLargeForDistances.json",
            InvalidInstanceError,
            "nodes[0][0] must be at most 1e+150 in absolute value (the distances would overflow), got 1e+200",
        ),
        ("RewardsSumOverflows.json", InvalidInstanceError, "rewards must add up to a finite total"),
        ("ChaoCoordinateTooLarge.txt", InvalidInstanceError, "nodes[0][0] must be at most 1e+150"),
    ],
)
def test_hostile_instance_files_give_one_sentence(fixture, error, message):
    path = DATA / fixture
    with pytest.raises(error) as info:
        mssbcr.read_instance(path)
    text = str(info.value)
    assert text.startswith(f"{path}: ") and message in text and "\n" not in text and len(text) < 300


@pytest.mark.parametrize(
    ("fixture", "message"),
    [
        ("DeeplyNestedSolution.json", "field tours[1][0]... is nested too deeply"),
        ("SolutionNodeWith5001Digits.json", "field tours[0][0] is an integer of 5001 digits, too large"),
    ],
)
def test_hostile_solution_files_give_one_sentence(fixture, message):
    path = DATA / fixture
    with pytest.raises(FormatError, match=re.escape(f"{path}: {message}")):
        mssbcr.read_solution(path)


def test_a_node_index_of_401_digits_is_named_not_printed():
    inst = mssbcr.read_instance(DATA / "TinyOneAgentTwoNodes.json")
    sol = mssbcr.read_solution(DATA / "SolutionNodeWith401Digits.json")
    with pytest.raises(
        mssbcr.InvalidSolutionError,
        match=re.escape("tours[0][0] = an integer of about 401 digits is not a node index in [0, 1]"),
    ):
        mssbcr.evaluate(inst, sol)
    # an index too long for str() (over 4300 digits) built in Python: the message is still made
    with pytest.raises(mssbcr.InvalidSolutionError, match="an integer of about 5001 digits"):
        mssbcr.evaluate(inst, [[10**5000]])


def test_unreadable_paths_are_format_errors(tmp_path):
    with pytest.raises(FormatError, match="not a usable file name"):
        mssbcr.read_instance(str(tmp_path / "a\0b.json"))  # open() raised ValueError: embedded null byte
    with pytest.raises(FormatError, match="path must be a file name"):
        mssbcr.read_instance(12)  # Path(12) raised TypeError
    with pytest.raises(FormatError, match="cannot be read"):
        mssbcr.read_instance(tmp_path / ("x" * 300 + ".json"))  # OSError: File name too long
    empty = tmp_path / "empty.json"
    empty.write_text("", encoding="utf-8")
    with pytest.raises(FormatError, match="malformed JSON at line 1, column 1"):
        mssbcr.read_solution(empty)


def test_nesting_path_names_objects_and_the_top_level():
    from mssbcr.io import _too_deep

    assert _too_deep('{"a": "[[[\\"[[", "b": {"c": ' + "[" * 200) == "b.c[0]..."
    assert _too_deep("[" * 200) == ""
    assert _too_deep('{"nodes": [[1, 2]]}') is None
