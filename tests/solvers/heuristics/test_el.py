"""``el``: per-agent evolutionary subset search (EAMC, Bian et al. 2020; POMC, Qian et al. 2017)."""

from __future__ import annotations

import time

import numpy as np
import pytest
from fixtures import tiny

import mssbcr
from benchmarks import paper
from mssbcr import Instance, InvalidParameterError
from mssbcr.generators import uniform
from tests.timing import allowed

VARIANTS = ["eamc", "pomc"]


def line_single_agent() -> Instance:
    """One agent at 0 on a line, nodes at 1, 2, 3 (rewards 1, 1, 5), budget 6: the optimum takes all (7)."""
    return Instance(
        depots=[[0.0, 0.0]],
        nodes=[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]],
        rewards=[1, 1, 5],
        budgets=[6.0],
        name="LineSingleAgentTakesAll",
    )


#: tests/data fixtures (the conformance suite runs only the default variant, and not on these) and two random ones
TINY = [
    *map(tiny, ["OpenPathsOneStranded", "AsymmetricNonMetricExplicit", "StartEndDifferBothServe"]),
    uniform(2, 7, seed=1),
    uniform(3, 8, seed=2),
]


@pytest.mark.parametrize("variant", VARIANTS)
@pytest.mark.parametrize("inst", TINY, ids=lambda i: i.name)
def test_feasible_and_never_above_bruteforce(inst, variant):
    res = mssbcr.solve(inst, "el", variant=variant, iterations=300)
    opt = mssbcr.solve(inst, "bruteforce").reward
    assert res.feasible
    assert res.reward <= opt + 1e-9 * max(1.0, opt)
    assert res.reward >= 0.7 * opt  # a real search, not the empty solution (worst here: 0.75)


@pytest.mark.parametrize("variant", VARIANTS)
def test_finds_the_obvious_optimum(variant):
    res = mssbcr.solve(line_single_agent(), "el", variant=variant, iterations=200)
    assert res.reward == 7.0


def test_stranded_agent_stays_idle():
    res = mssbcr.solve(tiny("OpenPathsOneStranded"), "el", iterations=200)
    assert res.solution.tours[1] == ()
    assert res.reward == 3.0


@pytest.mark.parametrize("variant", VARIANTS)
def test_zero_budget_agent_serves_a_node_on_its_depot(variant):
    # node 0 sits on the depot: its tour has length 0 and fits budget 0; node 1 is out of reach
    inst = Instance(depots=[[0.0, 0.0]], nodes=[[0.0, 0.0], [1.0, 0.0]], rewards=[1.0, 2.0], budgets=[0.0])
    assert mssbcr.solve(inst, "bruteforce").reward == 1.0
    assert mssbcr.solve(inst, "el", variant=variant, iterations=200).reward == 1.0


@pytest.mark.parametrize("variant", VARIANTS)
def test_same_seed_same_answer_and_seeds_matter(variant):
    inst = uniform(3, 30, seed=5)
    a = mssbcr.solve(inst, "el", variant=variant, seed=3, iterations=400)
    b = mssbcr.solve(inst, "el", variant=variant, seed=3, iterations=400)
    assert a.solution == b.solution
    others = {mssbcr.solve(inst, "el", variant=variant, seed=s, iterations=400).solution for s in range(4, 8)}
    assert len(others | {a.solution}) > 1  # the search is random: different seeds reach different subsets


def test_later_agents_skip_nodes_taken_earlier():
    inst = uniform(4, 40, seed=8)
    res = mssbcr.solve(inst, "el", iterations=500)
    # a node twice would not even make a Solution: what can fail here is the later agents finding nothing left
    assert sum(1 for t in res.solution.tours if t) >= 2


@pytest.mark.parametrize("variant", VARIANTS)
def test_time_limit_is_split_over_agents_and_honoured(variant):
    mssbcr.solve(uniform(2, 6, seed=0), "el", iterations=50)  # warm the routing kernel
    inst = uniform(8, 300, seed=0)
    start = time.perf_counter()
    res = mssbcr.solve(inst, "el", variant=variant, time_limit=0.8, iterations=10**9)
    wall = time.perf_counter() - start
    assert wall <= allowed(0.8)  # without the limit 10**9 iterations would run for hours
    assert res.feasible and res.stats["stopped"] == "time_limit"
    searched = [a for a in res.stats["agents"] if a["candidates"]]
    assert len(searched) >= 2  # else the check below is over (nearly) nothing
    assert all(a["iterations"] > 0 for a in searched)  # no agent is starved by its predecessors


def test_beats_the_papers_el_on_a_few_uniform_instances():
    # Table 1 of the GRIP paper: R of EL at <5,50> (mean over 1000 instances; 15.229)
    mean = np.mean([mssbcr.solve(uniform(5, 50, seed=s), "el", seed=s).reward for s in range(6)])
    assert mean > paper.table1()["EL"][(5, 50)][0]


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"variant": "nsga"}, "variant must be one of 'eamc', 'pomc', got 'nsga'"),
        ({"iterations": -1}, "iterations must be None or an integer >= 0, got -1"),
        ({"iterations_per_node": 0}, "iterations_per_node must be a finite number > 0, got 0"),
        ({"tour_method": "random"}, "tour_method must be one of"),
        ({"population": 3}, "unknown parameter(s) for method 'el': population"),
    ],
)
def test_bad_parameters_are_named(params, message):
    with pytest.raises(InvalidParameterError) as err:
        mssbcr.solve(uniform(2, 5, seed=0), "el", **params)
    assert message in str(err.value)
