"""Instance: validation (one row per bad input, the message names field, index and value), warnings for
suspicious data, immutability, equality, and construction from a networkx graph."""

from __future__ import annotations

import dataclasses
import math
import re
import warnings
from pathlib import Path

import numpy as np
import pytest

import mssbcr
from mssbcr import Instance, InstanceWarning, InvalidInstanceError

DATA = Path(__file__).parent / "data"
NAN, INF = math.nan, math.inf


def _base(**changes):
    """Two agents on their own depots and four nodes: every field valid, nothing suspicious."""
    kw = dict(
        depots=[[0.0, 0.0], [4.0, 0.0]],
        nodes=[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [0.0, 1.0]],
        rewards=[1.0, 2.0, 3.0, 4.0],
        budgets=[4.5, 2.0],
        name="base",
    )
    kw.update(changes)
    return kw


def _matrix(**entries) -> list[list[float]]:
    """The base instance's Euclidean (6, 6) matrix with some entries replaced: ``_matrix(d_1_2=-1.0)``."""
    d = np.array(Instance(**_base()).dist)
    for key, v in entries.items():
        _, a, b = key.split("_")
        d[int(a), int(b)] = v
    return d.tolist()


def test_building_never_warns_even_with_an_unreachable_node():
    """Suspicious data is a diagnostic, reported where instances enter (solve, read), not while building."""
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        inst = Instance(**_base(budgets=[0.5, 0.5]))
    assert inst.diagnostics()


def test_base_instance_is_valid_and_quiet():
    inst = Instance(**_base())
    assert inst.diagnostics() == []  # nothing suspicious in clean data
    assert (inst.num_agents, inst.num_depots, inst.num_nodes, inst.num_locations) == (2, 2, 4, 6)
    assert inst.agents == (mssbcr.Agent(0, 0, 4.5), mssbcr.Agent(1, 1, 2.0))
    assert inst.dist.shape == (6, 6)
    assert inst.dist[0, 2] == pytest.approx(1.0)  # depot 0 -> node 0 (location 2)
    assert inst.node_location(3) == 5
    assert inst.diagnostics() == []


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        # NaN or inf anywhere
        (dict(rewards=[1.0, NAN, 3.0, 4.0]), "rewards[1] must be finite, got nan"),
        (dict(budgets=[4.5, INF]), "agents[1].budget must be finite, got inf"),
        (dict(depots=[[0.0, NAN], [4.0, 0.0]]), "depots[0][1] must be finite, got nan"),
        (
            dict(nodes=[[1.0, 0.0], [2.0, 0.0], [-INF, 0.0], [0.0, 1.0]]),
            "nodes[2][0] must be finite, got -inf",
        ),
        (dict(distances=_matrix(d_1_2=NAN)), "distances[1][2] must be finite, got nan"),
        # negative reward or budget
        (dict(rewards=[1.0, -0.5, 3.0, 4.0]), "rewards[1] must be >= 0, got -0.5"),
        (dict(budgets=[-1.0, 2.0]), "agents[0].budget must be finite and >= 0, got -1.0"),
        # wrong shapes or lengths
        (dict(nodes=[[1.0, 0.0, 0.0]] * 4), "nodes must have shape (n, 2), got (4, 3)"),
        (dict(depots=[0.0, 0.0]), "depots must be a 2-D array, got shape (2,)"),
        (dict(rewards=[1.0, 2.0, 3.0]), "rewards must have one entry per node (4), got 3"),
        (dict(rewards=[[1.0, 2.0, 3.0, 4.0]]), "rewards must be a 1-D array, got shape (1, 4)"),
        (dict(depots=[]), "depots must hold at least one depot, got none"),
        (dict(budgets=[]), "budgets must hold at least one agent, got none"),
        (dict(starts=[0, 1, 1]), "starts must have one entry per agent (2), got shape (3,)"),
        (dict(starts=[0, 1], ends=[0]), "ends must have one entry per agent (2), got shape (1,)"),
        (dict(rewards=["one", 2.0, 3.0, 4.0]), "rewards[0] must be a number, got 'one'"),
        # text that looks like a number, a bool or None is not a number (np.asarray would take them)
        (dict(rewards=["3", 2.0, 3.0, 4.0]), "rewards[0] must be a number, got '3'"),
        (dict(rewards=[1.0, True, 3.0, 4.0]), "rewards[1] must be a number, got True"),
        (dict(rewards=np.array([True, False, True, True])), "rewards[0] must be a number, got True"),
        (dict(budgets=[4.5, None]), "agents[1].budget must be a number, got None"),
        (dict(nodes=[[1.0, 0.0], [2.0, False], [3.0, 0.0], [0.0, 1.0]]), "nodes[1][1] must be a number, got False"),
        (dict(distances=[["0"] * 6] * 6), "distances[0][0] must be a number, got '0'"),
        # a ragged list: the first row whose length differs
        (
            dict(nodes=[[1.0, 0.0], [2.0], [3.0, 0.0], [0.0, 1.0]]),
            "nodes[1] has 1 entry but nodes[0] has 2 entries: every row must have the same length",
        ),
        (
            dict(depots=[[0.0, 0.0], 4.0]),
            "depots[1] has a single number but depots[0] has 2 entries: every row must have the same length",
        ),
        # depot index out of range, or not an index
        (dict(starts=[0, 2]), "agents[1].start must be a depot index in [0, 1], got 2"),
        (dict(ends=[-1, 1]), "agents[0].end must be a depot index in [0, 1], got -1"),
        (dict(starts=[0.5, 1]), "agents[0].start must be an integer depot index, got 0.5"),
        (dict(starts=[True, 1]), "agents[0].start must be an integer depot index, got True"),
        (dict(starts=[0, "1"]), "agents[1].start must be an integer depot index, got '1'"),
        (dict(ends=np.array([False, True])), "agents[0].end must be an integer depot index, got False"),
        # three depots, two agents: which depot is whose cannot be guessed
        (
            dict(depots=[[0.0, 0.0], [4.0, 0.0], [2.0, 2.0]]),
            "starts is required when the number of depots (3) differs from the number of agents (2)",
        ),
        # an explicit matrix that is not square, has the wrong size, a negative entry or a non-zero diagonal
        (dict(distances=np.zeros((6, 5))), "distances must be a square matrix, got shape (6, 5)"),
        (dict(distances=np.zeros((5, 5))), "distances must be (6, 6) for 2 depots + 4 nodes, got (5, 5)"),
        (dict(distances=_matrix(d_0_3=-1.0)), "distances[0][3] must be >= 0, got -1.0"),
        (dict(distances=_matrix(d_2_2=0.5)), "distances[2][2] must be 0 (diagonal), got 0.5"),
        (dict(distances=[1.0, 2.0]), "distances must be a 2-D array, got shape (2,)"),
        # the name is a label, not any object
        (dict(name=7), "name must be a string, got 7"),
    ],
)
def test_bad_input_names_field_index_and_value(changes, message):
    with pytest.raises(InvalidInstanceError, match=re.escape(message)):
        Instance(**_base(**changes))


def test_array_likes_other_than_lists_are_accepted():
    # a range, a tuple and a float32 array are numbers: the type check must not refuse them
    inst = Instance(**_base(rewards=range(1, 5), budgets=(4.5, 2.0), nodes=np.ones((4, 2), np.float32)))
    assert inst.rewards.tolist() == [1.0, 2.0, 3.0, 4.0] and inst.budgets.dtype == np.float64


def test_invalid_instance_error_is_a_value_error():
    with pytest.raises(ValueError, match=re.escape("agents[1].budget must be finite and >= 0, got -3.0")):
        Instance(**_base(budgets=[1.0, -3.0]))


def test_diagnoses_a_budget_that_cannot_reach_the_end_depot():
    # one agent from depot 0 to depot 1, 3 apart, with budget 1: it can only stay idle
    inst = Instance(
        depots=[[0.0, 0.0], [3.0, 0.0]], nodes=[], rewards=[], budgets=[1.0], starts=[0], ends=[1], name="x"
    )
    assert inst.num_nodes == 0
    (message,) = inst.diagnostics()
    assert "agents[0].budget 1 cannot reach its end depot 1 (distance 3)" in message
    with pytest.warns(InstanceWarning, match=re.escape(message)):  # reported where it enters a solve
        mssbcr.solve(inst, "greedy")


def test_diagnoses_an_unreachable_node(tmp_path):
    # node 3 at (0, 3) needs a round trip of 6 from depot 0 (budget 4.5) and 10 from depot 1 (budget 2)
    nodes = [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [0.0, 3.0]]
    inst = Instance(**_base(nodes=nodes, name="far"))
    want = "far: 1 node(s) cannot be reached by any agent within its budget (nodes 3)"
    assert inst.diagnostics() == [want]
    path = mssbcr.write_instance(inst, tmp_path / "far.json")
    with pytest.warns(InstanceWarning, match=re.escape(want)):  # and where it is read
        mssbcr.read_instance(path)


def test_a_node_exactly_on_the_budget_is_reachable():
    # round trip 2 * 2.25 = 4.5 = budget: legal, so no diagnostic
    assert Instance(**_base(nodes=[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [0.0, 2.25]])).diagnostics() == []


def test_arrays_are_read_only_copies():
    rewards = np.array([1.0, 2.0, 3.0, 4.0])
    inst = Instance(**_base(rewards=rewards))
    rewards[0] = 100.0  # the caller's array is not shared
    assert inst.rewards[0] == 1.0
    for arr in (inst.depots, inst.nodes, inst.rewards, inst.budgets, inst.starts, inst.ends, inst.dist):
        assert not arr.flags.writeable
    with pytest.raises(ValueError, match="read-only"):
        inst.rewards[0] = 5.0
    with pytest.raises(ValueError, match="read-only"):
        inst.dist[0, 1] = 5.0


def test_fields_cannot_be_reassigned():
    inst = Instance(**_base())
    with pytest.raises(dataclasses.FrozenInstanceError):
        inst.budgets = np.array([1.0, 1.0])  # type: ignore[misc]


def test_replace_makes_a_validated_copy():
    inst = Instance(**_base())
    other = inst.replace(budgets=[1.0, 1.0], name="tight")  # replace() validates
    assert any("tight: 4 node(s) cannot be reached" in m for m in other.diagnostics())
    assert other.name == "tight" and other.budgets.tolist() == [1.0, 1.0]
    assert inst.budgets.tolist() == [4.5, 2.0]  # the original is unchanged
    assert not other.budgets.flags.writeable
    with pytest.raises(InvalidInstanceError, match=re.escape("agents[1].budget must be finite and >= 0, got -2.0")):
        inst.replace(budgets=[1.0, -2.0])
    with pytest.raises(InvalidInstanceError, match=re.escape("rewards[0] must be >= 0, got -1.0")):
        inst.replace(rewards=[-1.0, 0.0, 0.0, 0.0])


def test_equality_compares_every_array_and_the_name():
    a, b = Instance(**_base()), Instance(**_base())
    assert a == b
    assert a != a.replace(name="other")
    assert a != a.replace(rewards=[1.0, 2.0, 3.0, 5.0])
    assert a != a.replace(distances=a.dist)  # explicit matrix vs Euclidean: different data
    assert a.replace(distances=a.dist) == b.replace(distances=b.dist)
    with pytest.raises(TypeError):
        hash(a)


def test_defaults_for_starts_and_ends():
    # D == M: agent j at depot j; D == 1: everyone at depot 0; ends default to starts (closed tours)
    own = Instance(**_base())
    assert own.starts.tolist() == [0, 1] and own.ends.tolist() == [0, 1]
    shared = Instance(**_base(depots=[[0.0, 0.0]], budgets=[6.0, 6.0, 6.0]))
    assert shared.starts.tolist() == [0, 0, 0] and shared.ends.tolist() == [0, 0, 0]


def test_explicit_asymmetric_matrix_is_used_as_given():
    inst = mssbcr.read_instance(DATA / "ExplicitAsymmetricMatrix.json")
    assert inst.distances is not None
    assert inst.dist[0, 1] == 1.0 and inst.dist[1, 0] == 2.0
    assert mssbcr.evaluate(inst, [[0, 1]]).length == 3.0  # 0 -> n0 -> n1 -> 0 = 1 + 1 + 1
    assert mssbcr.evaluate(inst, [[1, 0]]).length == 6.0  # the other direction = 2 + 2 + 2


# ------------------------------------------------------------------------------------- from_graph
def _street():
    """a-b-c-d with a long shortcut a-c (5) that is worse than a-b-c (2), and a far node e off d."""
    import networkx as nx

    g = nx.Graph()
    g.add_edge("a", "b", weight=1.0)
    g.add_edge("b", "c", weight=1.0)
    g.add_edge("a", "c", weight=5.0)
    g.add_edge("c", "d", weight=2.0)
    g.add_edge("d", "e", weight=10.0)
    for k, v in enumerate("abcde"):
        g.nodes[v]["pos"] = (float(k), 0.0)
        g.nodes[v]["calls"] = float(k + 1)
    return g


def test_from_graph_uses_shortest_paths():
    g = _street()
    inst = Instance.from_graph(g, depots=["a"], sites=["c", "d", "e"], rewards="calls", budgets=[8.0], name="g")
    assert any("nodes 2)" in m for m in inst.diagnostics())  # site e (node 2) is 14 away: out of reach
    assert inst.distances is not None
    assert inst.dist[0, 1] == 2.0  # a -> c through b, not the 5.0 edge
    assert inst.dist[0, 2] == 4.0  # a -> d
    assert inst.dist[1, 2] == 2.0 and inst.dist[2, 1] == 2.0
    assert inst.dist[0, 3] == 14.0
    assert inst.rewards.tolist() == [3.0, 4.0, 5.0]  # node attribute "calls"
    assert inst.nodes.tolist() == [[2.0, 0.0], [3.0, 0.0], [4.0, 0.0]]  # from "pos"
    ev = mssbcr.evaluate(inst, [[0, 1]])
    assert ev.length == 8.0 and ev.feasible and ev.reward == 7.0


def test_from_graph_rewards_as_mapping_and_without_positions():
    g = _street()
    inst = Instance.from_graph(
        g, depots=["a"], sites=["b", "c"], rewards={"b": 1.0, "c": 2.0}, budgets=[10.0], pos=None
    )
    assert inst.rewards.tolist() == [1.0, 2.0]
    assert inst.coords.shape == (3, 2) and np.isfinite(inst.coords).all()  # classical-MDS embedding


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        # a site that is not in the graph
        (
            dict(depots=["a"], sites=["z"], rewards=[1.0], budgets=[1.0]),
            "sites[0] = 'z' is not a node of the graph",
        ),
        # a site without the reward attribute
        (
            dict(depots=["a"], sites=["b"], rewards="missing", budgets=[1.0]),
            "site 'b' has no attribute 'missing'",
        ),
    ],
)
def test_from_graph_errors(kwargs, message):
    with pytest.raises(InvalidInstanceError, match=re.escape(message)):
        Instance.from_graph(_street(), **kwargs)


def test_from_graph_rejects_negative_weights_and_disconnected_sites():
    import networkx as nx

    g = _street()
    g.add_edge("d", "e", weight=-1.0)
    with pytest.raises(
        InvalidInstanceError, match=re.escape("edge ('d', 'e') weight must be finite and >= 0, got -1.0")
    ):
        Instance.from_graph(g, depots=["a"], sites=["e"], rewards=[1.0], budgets=[1.0])
    g = nx.Graph()
    g.add_edge("a", "b", weight=1.0)
    g.add_node("island")
    with pytest.raises(InvalidInstanceError, match="graph node 'island' cannot be reached from 'a'"):
        Instance.from_graph(g, depots=["a"], sites=["b", "island"], rewards=[1.0, 1.0], budgets=[1.0], pos=None)


def _nested(levels):
    """``[[[...[1.0]...]]]``, ``levels`` lists deep."""
    x = [1.0]
    for _ in range(levels - 1):
        x = [x]
    return x


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        # a Python int beyond the largest float: float(int) raised OverflowError
        (
            dict(rewards=[1.0, 10**400, 3.0, 4.0]),
            "rewards[1] must be finite, got an integer of about 401 digits, beyond the largest float",
        ),
        (dict(budgets=[5.0, -(10**400)]), "agents[1].budget must be finite, got an integer of about 401 digits"),
        (
            dict(nodes=[[1.0, 0.0], [2.0, 10**5000], [3.0, 0.0], [1.0, 1.0]]),
            "nodes[1][1] must be finite, got an integer of about 5001 digits",
        ),  # str() of it would raise too
        (dict(starts=[0, 10**400]), "agents[1].start must be a depot index in [0, 1], got an integer of about 401"),
        (dict(ends=[10**5000, 0]), "agents[0].end must be a depot index in [0, 1], got an integer of about 5001"),
        # a list nested far deeper than the array: one message where the number belongs, not a RecursionError
        (dict(rewards=[1.0, 2.0, 3.0, _nested(5000)]), "rewards[3] must be a number, got a list of 1 entry"),
        (
            dict(nodes=[[1.0, 0.0], [2.0, _nested(5000)], [3.0, 0.0], [1.0, 1.0]]),
            "nodes[1][1] must be a number, got a list of 1 entry",
        ),
        (dict(starts=[0, _nested(5000)]), "starts must be one depot index per agent (2), got a list of 2 entries"),
        # finite coordinates whose Euclidean distance (or total reward) is not
        (dict(depots=[[0.0, 0.0], [-2e150, 0.0]]), "depots[1][0] must be at most 1e+150 in absolute value"),
        (dict(rewards=[1e308, 1e308, 0.0, 0.0]), "rewards must add up to a finite total"),
    ],
)
def test_huge_and_deep_values_give_one_sentence(changes, message):
    with pytest.raises(InvalidInstanceError) as info:
        Instance(**_base(**changes))
    text = str(info.value)
    assert message in text and "\n" not in text and len(text) < 200


def test_coordinates_at_the_limit_keep_finite_distances():
    inst = Instance(**_base(depots=[[0.0, 0.0], [-1e150, 1e150]], nodes=[[1e150, -1e150]] * 4))
    assert any("cannot be reached" in m for m in inst.diagnostics())  # budgets of 4.5 and 2 reach nothing
    assert np.isfinite(inst.dist).all()
