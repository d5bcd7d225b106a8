"""``cpsat`` against the brute-force oracle and the exact-backend contract (see ``exact_contract.py``)."""

from __future__ import annotations

import pytest
from exact_contract import *  # noqa: F403  (the shared contract tests)
from exact_instances import rounding_trap

import mssbcr
from mssbcr import InvalidParameterError, Status

pytest.importorskip("ortools")


@pytest.fixture
def method() -> str:
    return "cpsat"


def test_rounding_trap_refines_the_scale():
    # rounded down at 1e6 units the over-budget tour fits; the backend must notice and refine, not claim 2
    # (root cuts off: their float pair conflict would forbid the tour before the rounding is ever tested)
    res = mssbcr.solve(rounding_trap(), method="cpsat", time_limit=10, root_cuts=False)
    assert res.status is Status.OPTIMAL
    assert res.reward == 1.0 and res.bound == 1.0
    assert res.stats["tours_repaired"] >= 1
    assert res.stats["refined_distance_scale"] > res.stats["distance_scale"]


def test_symmetry_breaking_orders_interchangeable_agents():
    from exact_instances import random_instance

    inst = random_instance(3, 8, 24, shared_depot=True)
    res = mssbcr.solve(inst, method="cpsat", time_limit=10)
    per_agent = res.evaluation.rewards
    assert list(per_agent) == sorted(per_agent, reverse=True)


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"distance_resolution": 0}, "distance_resolution must be a finite number > 0, got 0"),
        ({"linearization_level": 3}, "linearization_level must be 0, 1 or 2, got 3"),
        ({"distance_resolution": 1e30}, "distance_resolution must be at most 1e12, got 1e"),  # int64 overflow
    ],
)
def test_cpsat_parameters(params, message):
    from exact_instances import line_single_agent

    with pytest.raises(InvalidParameterError, match=message):
        mssbcr.solve(line_single_agent(), method="cpsat", **params)
