"""Solution and the checker ``evaluate``: properties over random small instances (hypothesis, derandomised),
worked examples on the named fixtures, and the structural errors that raise."""

from __future__ import annotations

import itertools
import math
import re
import tempfile
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mssbcr
from mssbcr import FEASIBILITY_TOL, InvalidSolutionError, Solution, evaluate
from mssbcr.generators import uniform

DATA = Path(__file__).parent / "data"
PROPERTY = settings(derandomize=True, max_examples=60, deadline=None)


@st.composite
def instance_and_solution(draw):
    """A uniform instance with 1-3 agents and 0-9 nodes, and a structurally valid solution for it."""
    m = draw(st.integers(1, 3))
    n = draw(st.integers(0, 9))
    seed = draw(st.integers(0, 2**16))
    budget_hi = draw(st.sampled_from([0.5, 2.0, 4.0]))
    inst = uniform(m, n, seed, budget_range=(0.0, budget_hi))
    order = draw(st.permutations(list(range(n))))
    k = draw(st.integers(0, n))
    cuts = sorted(draw(st.lists(st.integers(0, k), min_size=m - 1, max_size=m - 1)))
    bounds = [0, *cuts, k]
    tours = [order[bounds[j] : bounds[j + 1]] for j in range(m)]
    return inst, Solution(tours)


def _length(inst: mssbcr.Instance, j: int, tour) -> float:
    """Tour length from the coordinates, independently of the checker's matrix."""
    if not tour:
        return 0.0
    pts = [inst.depots[inst.starts[j]], *(inst.nodes[i] for i in tour), inst.depots[inst.ends[j]]]
    return sum(math.dist(a, b) for a, b in itertools.pairwise(pts))


@PROPERTY
@given(instance_and_solution())
def test_reward_is_the_sum_of_visited_rewards(case):
    inst, sol = case
    ev = evaluate(inst, sol)
    assert ev.reward == pytest.approx(math.fsum(inst.rewards[i] for i in sol.visited), abs=1e-12)
    for j, tour in enumerate(sol.tours):
        assert ev.rewards[j] == pytest.approx(math.fsum(inst.rewards[i] for i in tour), abs=1e-12)
    assert ev.num_visited == len(sol.visited)
    assert ev.vlp == (len(sol.visited) / inst.num_nodes if inst.num_nodes else 0.0)


@PROPERTY
@given(instance_and_solution())
def test_feasible_iff_every_excess_is_zero(case):
    inst, sol = case
    ev = evaluate(inst, sol)
    assert ev.feasible == all(e == 0.0 for e in ev.excess)
    for j, tour in enumerate(sol.tours):
        b = float(inst.budgets[j])
        length = _length(inst, j, tour)
        assert ev.lengths[j] == pytest.approx(length, rel=1e-12, abs=1e-12)
        over = ev.lengths[j] - b
        if over > FEASIBILITY_TOL * max(1.0, b):
            assert ev.excess[j] == pytest.approx(over)
        else:
            assert ev.excess[j] == 0.0
    assert ev.length == pytest.approx(sum(ev.lengths))
    assert ev.rpcb == (ev.reward / ev.length if ev.length > 0 else 0.0)


@pytest.mark.filterwarnings("ignore::mssbcr.InstanceWarning")  # reading back re-runs the diagnostics
@PROPERTY
@given(instance_and_solution())
def test_json_round_trip_keeps_the_evaluation(case):
    inst, sol = case
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        inst2 = mssbcr.read_instance(mssbcr.write_instance(inst, folder / "i.json"))
        sol2 = mssbcr.read_solution(mssbcr.write_solution(sol, folder / "s.json", instance_name=inst.name))
    assert inst2 == inst and sol2 == sol
    assert evaluate(inst2, sol2) == evaluate(inst, sol)


@PROPERTY
@given(instance_and_solution(), st.data())
def test_a_node_twice_raises(case, data):
    inst, sol = case
    if not sol.visited:
        return
    i = data.draw(st.sampled_from(sol.visited))
    j = data.draw(st.integers(0, inst.num_agents - 1))
    tours = [list(t) for t in sol.tours]
    tours[j].append(i)
    with pytest.raises(InvalidSolutionError, match=rf"node {i} is visited twice"):
        evaluate(inst, tours)


@PROPERTY
@given(instance_and_solution(), st.data())
def test_a_node_out_of_range_raises(case, data):
    inst, sol = case
    n = inst.num_nodes
    bad = data.draw(st.sampled_from([n, n + 3, -1]))
    tours = [list(t) for t in sol.tours]
    tours[0].append(bad)
    k = len(tours[0]) - 1
    with pytest.raises(InvalidSolutionError, match=re.escape(f"tours[0][{k}] = {bad} is not a node index")):
        evaluate(inst, tours)


@PROPERTY
@given(instance_and_solution(), st.sampled_from([-1, 1]))
def test_a_wrong_number_of_tours_raises(case, delta):
    inst, sol = case
    m = inst.num_agents
    tours = [list(t) for t in sol.tours][: m + delta] if delta < 0 else [*sol.tours, ()]
    with pytest.raises(InvalidSolutionError, match=re.escape(f"one tour per agent ({m}), got {m + delta}")):
        evaluate(inst, tours)


# ----------------------------------------------------------------------------------- worked examples
@pytest.fixture
def tiny() -> mssbcr.Instance:
    return mssbcr.read_instance(DATA / "TinyTwoAgentsOwnDepots.json")


def test_worked_example_on_the_tiny_fixture(tiny):
    ev = evaluate(tiny, [[0, 1], [2]])  # agent 0: 0 -> 1 -> 2 -> 0 = 4; agent 1: 4 -> 3 -> 4 = 2
    assert ev.lengths == (4.0, 2.0) and ev.rewards == (3.0, 3.0)
    assert ev.reward == 6.0 and ev.length == 6.0 and ev.rpcb == 1.0 and ev.vlp == 0.75
    assert ev.feasible and ev.excess == (0.0, 0.0)
    assert "agent 1: length 2" in ev.summary()


def test_over_budget_is_measured_not_raised(tiny):
    ev = evaluate(tiny, [[3, 0, 1], []])  # 1 + sqrt(2) + 1 + 2 = 5.414 > 4.5
    assert not ev.feasible
    assert ev.excess[0] == pytest.approx(1.0 + math.sqrt(2.0) + 3.0 - 4.5)
    assert ev.excess[1] == 0.0
    assert "OVER BUDGET" in ev.summary() and "INFEASIBLE" in ev.summary()


def test_empty_solution_is_feasible_even_when_start_is_not_end():
    inst = mssbcr.read_instance(DATA / "StartNotEndDepots.json")
    ev = evaluate(inst, Solution.empty(1))
    assert ev.feasible and ev.reward == 0.0 and ev.length == 0.0 and ev.rpcb == 0.0
    ev = evaluate(inst, [[0, 1]])  # depot 0 -> (1,0) -> (2,0) -> depot 1 at (3,0)
    assert ev.length == 3.0 and ev.feasible and ev.reward == 2.0
    ev = evaluate(inst, [[2]])  # (0,0) -> (1.5,1) -> (3,0) = 2 * sqrt(3.25)
    assert ev.length == pytest.approx(2 * math.sqrt(3.25)) and ev.feasible and ev.reward == 5.0
    assert not evaluate(inst, [[0, 2]]).feasible


def test_within_the_tolerance_is_feasible():
    inst = mssbcr.Instance(depots=[[0.0, 0.0]], nodes=[[0.5, 0.0]], rewards=[1.0], budgets=[1.0])
    assert evaluate(inst, [[0]]).feasible  # length exactly 1.0 = budget
    tight = inst.replace(budgets=[1.0 - 0.5e-9])  # within the relative tolerance 1e-9
    assert evaluate(tight, [[0]]).feasible
    over = inst.replace(budgets=[1.0 - 1e-6])
    assert not evaluate(over, [[0]]).feasible


@pytest.mark.parametrize(
    ("tours", "message"),
    [
        # a float that is not an integer
        ([[0.5], []], "tours[0][0] must be an integer node index, got 0.5"),
        # a string
        ([[], ["1"]], "tours[1][0] must be an integer node index, got '1'"),
        # a bool is not a node index
        ([[True], []], "tours[0][0] must be an integer node index, got True"),
        # a string as the whole solution or as one tour would iterate character by character
        ("01", "tours must be a list of tours (lists of node indices), got '01'"),
        ([[0], "12"], "tours[1] must be a list of node indices, got '12'"),
        # None, or a bare index where a tour belongs
        (None, "tours must be a list of tours (lists of node indices), got None"),
        ([[0], 3], "tours[1] must be a list of node indices, got 3"),
    ],
)
def test_solution_entries_must_be_integers(tours, message):
    with pytest.raises(InvalidSolutionError, match=re.escape(message)):
        Solution(tours)


def test_integral_floats_and_numpy_integers_are_accepted():
    sol = Solution([[np.int64(2), 1.0], []])
    assert sol.tours == ((2, 1), ()) and all(type(i) is int for i in sol.visited)


def test_node_twice_within_one_tour_names_both_places(tiny):
    with pytest.raises(InvalidSolutionError, match=re.escape("node 1 is visited twice (tours[0][0] and tours[0][2])")):
        evaluate(tiny, [[1, 0, 1], []])
    with pytest.raises(InvalidSolutionError, match=re.escape("node 2 is visited twice (tours[0][0] and tours[1][0])")):
        evaluate(tiny, [[2], [2]])


def _deep_list(levels):
    x = [0]
    for _ in range(levels - 1):
        x = [x]
    return x


@pytest.mark.parametrize(
    ("instance", "tours", "error", "message"),
    [
        # str() of an int of over 4300 digits raises ValueError: the message names its size instead
        (
            "tiny",
            [[10**5000], []],
            InvalidSolutionError,
            "tours[0][0] = an integer of about 5001 digits is not a node index in [0, 3]",
        ),
        ("tiny", [[-(10**400)], []], InvalidSolutionError, "tours[0][0] = an integer of about 401 digits"),
        # a nested list is named, not printed (its repr may be huge, or nested too deeply to print)
        (
            "tiny",
            [[0], [_deep_list(5000)]],
            InvalidSolutionError,
            "tours[1][0] must be an integer node index, got a list of 1 entry",
        ),
        # not an instance: an AttributeError before
        (None, [[0], []], mssbcr.InvalidInstanceError, "instance must be an Instance, got None"),
    ],
)
def test_odd_values_give_one_short_sentence(request, instance, tours, error, message):
    inst = request.getfixturevalue(instance) if instance else instance
    with pytest.raises(error) as info:
        evaluate(inst, tours)
    assert str(info.value) == message or str(info.value).startswith(message)
    assert len(str(info.value)) < 120


def test_one_budget_rule_for_the_checker_and_everyone_else():
    from mssbcr import Instance, budget_limit, within_budget

    assert within_budget(2.0 + 0.9 * FEASIBILITY_TOL * 2.0, 2.0)
    assert not within_budget(2.0 + 1.1 * FEASIBILITY_TOL * 2.0, 2.0)
    assert within_budget(0.5 * FEASIBILITY_TOL, 0.0) and not within_budget(2 * FEASIBILITY_TOL, 0.0)  # floor 1
    arr = budget_limit(np.array([0.0, 3.0]), share=0.5)
    assert arr.tolist() == [0.5 * FEASIBILITY_TOL, 3.0 + 1.5 * FEASIBILITY_TOL]
    # the checker applies exactly this rule: a tour at the limit is feasible, a hair beyond it is not
    inst = Instance(depots=[[0.0, 0.0]], nodes=[[1.0, 0.0]], rewards=[1.0], budgets=[2.0])
    assert evaluate(inst, Solution([[0]])).feasible
    tight = Instance(depots=[[0.0, 0.0]], nodes=[[1.0, 0.0]], rewards=[1.0], budgets=[2.0 - 3 * FEASIBILITY_TOL])
    ev = evaluate(tight, Solution([[0]]))
    assert not ev.feasible and not within_budget(ev.lengths[0], float(tight.budgets[0]))
