"""``milp`` against the brute-force oracle, the exact-backend contract, and ``cpsat`` on N <= 12."""

from __future__ import annotations

import numpy as np
import pytest
from exact_contract import *  # noqa: F403  (the shared contract tests)
from exact_instances import random_instance, uniform

import mssbcr
from mssbcr import Status

pytest.importorskip("cvxpy")
pytest.importorskip("highspy")


@pytest.fixture
def method() -> str:
    return "milp"


AGREE = [uniform(2, 10, s) for s in range(3)] + [
    uniform(3, 12, 10),
    random_instance(3, 11, 50, open_paths=True),
    random_instance(2, 10, 51, shared_depot=True),
    random_instance(4, 12, 52),
    random_instance(3, 10, 53, non_metric=True),
]


@pytest.mark.parametrize("inst", AGREE, ids=lambda i: i.name)
def test_agrees_with_cpsat(inst):
    pytest.importorskip("ortools")
    a = mssbcr.solve(inst, method="milp", time_limit=30)
    b = mssbcr.solve(inst, method="cpsat", time_limit=30)
    assert a.status is Status.OPTIMAL and b.status is Status.OPTIMAL
    assert a.reward == pytest.approx(b.reward, rel=1e-6)


def test_warm_start_is_the_first_incumbent():
    # the warm start is insertion, then refine: at least insertion's value, recorded first
    inst = uniform(2, 10, 1)
    heur = mssbcr.solve(inst, method="insertion")
    res = mssbcr.solve(inst, method="milp", time_limit=30)
    assert res.stats["warm_start"] >= heur.reward - 1e-12
    assert res.incumbents[0][1] == pytest.approx(res.stats["warm_start"])
    off = mssbcr.solve(inst, method="milp", time_limit=30, warm_start=False)
    assert off.stats["warm_start"] is None
    assert off.reward == pytest.approx(res.reward)


def two_identical_open_agents_plus_one() -> mssbcr.Instance:
    """Agents 0 and 2 share start 0, end 1 and budget 1.6 (one class, aggregated); agent 1 is a closed tour
    at depot 2 with budget 1.1. Nine random nodes: small enough for the brute-force oracle."""
    rng = np.random.default_rng(7)

    return mssbcr.Instance(
        depots=[[0.0, 0.0], [1.0, 1.0], [0.5, 0.0]],
        nodes=rng.random((9, 2)),
        rewards=rng.integers(1, 9, 9),
        budgets=[1.6, 1.1, 1.6],
        starts=[0, 2, 0],
        ends=[1, 2, 1],
        name="TwoIdenticalOpenAgentsPlusOne",
    )


MIXED = [two_identical_open_agents_plus_one(), random_instance(3, 9, 60, shared_depot=True)]


@pytest.mark.parametrize("inst", MIXED, ids=lambda i: i.name)
@pytest.mark.parametrize("warm", [True, False], ids=["warm", "cold"])
def test_aggregated_classes_equal_bruteforce_and_per_agent_model(inst, warm):
    oracle = mssbcr.solve(inst, method="bruteforce")
    agg = mssbcr.solve(inst, method="milp", time_limit=30, warm_start=warm)
    per = mssbcr.solve(inst, method="milp", time_limit=30, warm_start=warm, aggregate=False)
    assert agg.status is Status.OPTIMAL and per.status is Status.OPTIMAL
    assert agg.reward == pytest.approx(oracle.reward, rel=1e-9)
    assert per.reward == pytest.approx(oracle.reward, rel=1e-9)
    # one graph per class of interchangeable agents, one per agent without aggregation
    assert agg.stats["graphs"] == len({(a.start, a.end, a.budget) for a in inst.agents})
    assert per.stats["graphs"] == inst.num_agents


@pytest.mark.parametrize("name", ["aggregate", "clique_cuts"])
def test_model_switches_are_validated(name):
    with pytest.raises(mssbcr.InvalidParameterError, match=f"{name} must be True or False, got 'yes'"):
        mssbcr.solve(uniform(2, 10, 0), method="milp", time_limit=5, **{name: "yes"})
