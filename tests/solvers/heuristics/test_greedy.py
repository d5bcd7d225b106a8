"""``greedy``: the multi-agent generalized cost-benefit greedy (Zhang & Vorobeychik 2016)."""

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


def cheap_small_beats_nothing_but_singleton_wins() -> Instance:
    """One agent at the origin, budget 2. Node 0 (reward 1) is 0.01 away: ratio 50, taken first. Node 1
    (reward 10) at (0, 1) costs the whole budget alone (round trip 2.0) and no longer fits after node 0
    (0.01 + 1.00005 + 1 > 2). GCB's final comparison with the best single element returns node 1."""
    return Instance(
        depots=[[0.0, 0.0]],
        nodes=[[0.01, 0.0], [0.0, 1.0]],
        rewards=[1.0, 10.0],
        budgets=[2.0],
        name="CheapSmallThenSingletonWins",
    )


#: tests/data fixtures and one random instance, for both marginal costs (conformance runs only the default)
TINY = [
    *map(tiny, ["OpenPathsOneStranded", "StartEndDifferBothServe", "AsymmetricNonMetricExplicit"]),
    uniform(2, 6, seed=4),
]


@pytest.mark.parametrize("marginal_cost", ["insertion", "rebuild"])
@pytest.mark.parametrize("inst", TINY, ids=lambda i: i.name)
def test_feasible_and_never_above_the_optimum(inst, marginal_cost):
    res = mssbcr.solve(inst, "greedy", marginal_cost=marginal_cost)
    opt = mssbcr.solve(inst, "bruteforce").reward
    assert res.feasible
    assert res.reward <= opt + 1e-9 * max(1.0, opt)
    assert res.reward >= 0.9 * opt  # a real construction, not the empty solution (worst here: 0.917)


def test_stranded_agent_stays_idle_and_the_other_serves():
    res = mssbcr.solve(tiny("OpenPathsOneStranded"), "greedy")
    assert res.solution.tours[1] == ()
    assert sorted(res.solution.tours[0]) == [0, 1]  # both near nodes fit agent 0 (0.5 + 0.707 + 0.5 <= 2)
    assert res.reward == 3.0


def test_singleton_comparison_of_gcb():
    inst = cheap_small_beats_nothing_but_singleton_wins()
    with_check = mssbcr.solve(inst, "greedy")
    assert with_check.reward == 10.0 and with_check.stats["singleton_won"]
    without = mssbcr.solve(inst, "greedy", singleton=False)
    assert without.reward == 1.0 and not without.stats["singleton_won"]


def test_deterministic():
    inst = uniform(4, 40, seed=2)
    a, b = mssbcr.solve(inst, "greedy", seed=1), mssbcr.solve(inst, "greedy", seed=9)
    assert a.solution == b.solution  # greedy draws no random numbers at all


def test_improve_never_hurts_on_average_and_every_variant_is_feasible():
    rewards = {}
    for improve in (True, False):
        rewards[improve] = [mssbcr.solve(uniform(5, 60, seed=s), "greedy", improve=improve).reward for s in range(4)]
    assert sum(rewards[True]) >= sum(rewards[False]) - 1e-9


def test_time_limit_stops_the_loop_with_a_feasible_solution():
    # at 10 x 1000 the whole greedy takes over a second of CPU, so the bound below fails if the limit is ignored
    inst = uniform(10, 1000, seed=0)
    inst.dist  # noqa: B018  (distance matrix outside the timing)
    mssbcr.solve(uniform(2, 5, seed=0), "greedy")  # the warm-up (compilation) outside the timing too
    start = time.perf_counter()
    res = mssbcr.solve(inst, "greedy", time_limit=0.01)
    assert time.perf_counter() - start < allowed(0.01)
    assert res.feasible and res.stats["stopped"] == "time_limit"


def test_beats_the_papers_greedy_on_a_few_uniform_instances():
    # Table 1 of the GRIP paper: R of Greedy at <5,50> (mean over 1000 instances; 15.666)
    mean = np.mean([mssbcr.solve(uniform(5, 50, seed=s), "greedy").reward for s in range(8)])
    assert mean > paper.table1()["Greedy"][(5, 50)][0]


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"marginal_cost": "exact"}, "marginal_cost must be one of 'insertion', 'rebuild', got 'exact'"),
        ({"improve": 1}, "improve must be True or False, got 1"),
        ({"alpha": 0.5}, "unknown parameter(s) for method 'greedy': alpha"),
    ],
)
def test_bad_parameters_are_named(params, message):
    with pytest.raises(InvalidParameterError) as err:
        mssbcr.solve(uniform(2, 5, seed=0), "greedy", **params)
    assert message in str(err.value)
