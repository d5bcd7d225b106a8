"""The brute-force oracle against hand-computed optima and an independent plain enumeration."""

from __future__ import annotations

import pytest
from exact_instances import (
    line_budget_short,
    line_single_agent,
    naive_optimum,
    random_instance,
    stranded_agent,
    uniform,
)

import mssbcr
from mssbcr import InvalidParameterError, Status


@pytest.mark.parametrize(
    ("make", "expected"),
    [
        (line_single_agent, 7.0),  # 0 -> 1 -> 2 -> 3 -> 0 has length 6 = budget
        (line_budget_short, 2.0),  # the node at 3 needs 6 > 5.9
        (stranded_agent, 3.0),  # agent 0 takes both near nodes; the far one is out of reach
    ],
)
def test_hand_computed_optima(make, expected):
    res = mssbcr.solve(make(), method="bruteforce")
    assert res.status is Status.OPTIMAL
    assert res.reward == pytest.approx(expected)
    assert res.bound == pytest.approx(expected)


def test_stranded_agent_stays_idle():
    res = mssbcr.solve(stranded_agent(), method="bruteforce")
    assert res.solution.tours[1] == ()
    assert sorted(res.solution.tours[0]) == [0, 1]


CASES = [
    random_instance(2, 6, 0),
    random_instance(3, 5, 1),
    random_instance(2, 6, 2, open_paths=True),
    random_instance(3, 5, 3, open_paths=True),
    random_instance(3, 6, 4, shared_depot=True),
    random_instance(2, 6, 5, non_metric=True),
    random_instance(2, 5, 6, open_paths=True, non_metric=True),
    random_instance(1, 6, 7),
    uniform(2, 6, 8),
]


@pytest.mark.parametrize("inst", CASES, ids=lambda i: i.name)
def test_equals_plain_enumeration(inst):
    res = mssbcr.solve(inst, method="bruteforce")
    assert res.status is Status.OPTIMAL
    assert res.feasible
    assert res.reward == pytest.approx(naive_optimum(inst), abs=1e-12)


def test_nine_nodes_is_fast_and_optimal():
    res = mssbcr.solve(uniform(3, 9, 11), method="bruteforce")
    assert res.status is Status.OPTIMAL
    assert res.runtime < 5.0


def test_ten_nodes_refused_with_the_count():
    with pytest.raises(InvalidParameterError, match="at most 9 nodes, got num_nodes=10"):
        mssbcr.solve(uniform(2, 10, 0), method="bruteforce")


def test_unknown_parameter_named():
    message = r"unknown parameter\(s\) for method 'bruteforce': workers; known: none"
    with pytest.raises(InvalidParameterError, match=message):
        mssbcr.solve(line_single_agent(), method="bruteforce", workers=2)


def test_no_nodes():
    inst = uniform(2, 0, 0)
    res = mssbcr.solve(inst, method="bruteforce")
    assert res.reward == 0.0 and res.status is Status.OPTIMAL
