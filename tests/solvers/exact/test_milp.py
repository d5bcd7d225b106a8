"""``milp`` against the brute-force oracle, the exact-backend contract, and ``cpsat`` on N <= 12."""

from __future__ import annotations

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
