"""``ortools``: OR-Tools routing with prize disjunctions, and the shared integer-scaling helpers."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

import mssbcr
from mssbcr import Instance, InvalidParameterError, Solution
from mssbcr.generators import uniform

pytest.importorskip("ortools", reason="ortools is the 'references' extra: pip install 'mssbcr[references]'")

from solvers.references._scaling import (
    distance_scale,
    repair_tours,
    scaled_budgets,
    scaled_distances,
)
from tests.timing import allowed


def tight_budget_on_the_rounding() -> Instance:
    """One agent, budget exactly the float length of the round trip to node 0 (2 * 0.3333...): rounding the
    distances up makes the integer trip longer than the rounded-down budget, so the model must leave it out
    rather than return a tour the float checker refuses."""
    x = 1.0 / 3.0
    return Instance(
        depots=[[0.0, 0.0]], nodes=[[x, 0.0]], rewards=[1.0], budgets=[2 * x], name="TightBudgetOnTheRounding"
    )


def test_rounding_never_returns_an_infeasible_tour():
    res = mssbcr.solve(tight_budget_on_the_rounding(), "ortools", time_limit=0.2)
    assert res.feasible  # solve() would raise SolverError otherwise
    assert res.stats["repair_dropped"] == 0


def test_reproducible_with_a_solution_limit():
    inst = uniform(3, 20, seed=4)
    a = mssbcr.solve(inst, "ortools", time_limit=5.0, solution_limit=40)
    b = mssbcr.solve(inst, "ortools", time_limit=5.0, solution_limit=40)
    assert a.solution == b.solution


def test_time_limit_covers_model_building():
    inst = uniform(5, 200, seed=0)
    mssbcr.solve(uniform(2, 6, seed=0), "ortools", time_limit=0.1)  # import OR-Tools outside the timing
    start = time.perf_counter()
    res = mssbcr.solve(inst, "ortools", time_limit=0.5)
    assert time.perf_counter() - start <= allowed(0.5)  # the whole call
    # the search got what model building left (a wall-clock bound tight enough to see the building's
    # few tens of milliseconds would fail on a loaded machine)
    assert res.stats["build_s"] + res.stats["search_s"] <= 0.5
    assert res.feasible and res.incumbents
    times = [t for t, _ in res.incumbents]
    assert times == sorted(times) and res.incumbents[-1][1] <= res.reward + 1e-9


def test_scaling_rounds_distances_up_and_budgets_down():
    d = np.array([[0.0, 1 / 3, 0.7], [1 / 3, 0.0, 0.2], [0.7, 0.2, 0.0]])
    s = distance_scale(d)
    D = scaled_distances(d, s)
    assert np.all(D >= d * s) and np.all(D - d * s < 1.0)
    B = scaled_budgets(np.array([1.0 / 3.0, 2.0]), s)
    assert np.all(B <= np.array([1 / 3, 2.0]) * s) and D.max() <= 1_000_000


def test_repair_drops_the_least_reward_per_saving():
    # one agent at (0,0), budget 2.1; nodes 0 (0.5,0) r=1, 1 (1,0) r=5, 2 (0,1) r=0.5. The tour 0,1,2 is
    # 0.5 + 0.5 + sqrt(2) + 1 = 3.41 > 2.1; dropping node 2 saves 1.41 for reward 0.5 (the least per saving).
    inst = Instance(
        depots=[[0.0, 0.0]],
        nodes=[[0.5, 0.0], [1.0, 0.0], [0.0, 1.0]],
        rewards=[1.0, 5.0, 0.5],
        budgets=[2.1],
        name="RepairDropsCheapest",
    )
    tours, dropped = repair_tours(inst, [[0, 1, 2]])
    assert tours == [[0, 1]] and dropped == 1
    assert mssbcr.evaluate(inst, Solution(tours)).feasible


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"prize_weight": 0}, "prize_weight must be a finite number > 0, got 0"),
        ({"first_solution": "MAGIC"}, "first_solution must be one of"),
        ({"metaheuristic": "ANNEAL"}, "metaheuristic must be one of"),
        ({"solution_limit": 0}, "solution_limit must be None or an integer in [1, 2**63 - 1], got 0"),
        # beyond int64: OR-Tools would raise "Value out of range"
        ({"solution_limit": 2**64}, f"solution_limit must be None or an integer in [1, 2**63 - 1], got {2**64}"),
        # integer prizes beyond 2**53 lose exactness and wrap around in int64 (the search then visits nothing)
        ({"prize_weight": 1e30}, "prize_weight is too large for this instance, got 1e+30"),
        ({"vehicles": 3}, "unknown parameter(s) for method 'ortools': vehicles"),
    ],
)
def test_bad_parameters_are_named(params, message):
    with pytest.raises(InvalidParameterError) as err:
        mssbcr.solve(uniform(2, 5, seed=0), "ortools", time_limit=0.1, **params)
    assert message in str(err.value)


def test_incumbents_rise_in_reward_and_end_at_the_checked_reward():
    res = mssbcr.solve(uniform(5, 100, seed=0), "ortools", time_limit=1.0)
    times = [t for t, _ in res.incumbents]
    values = [v for _, v in res.incumbents]
    assert len(values) >= 3
    assert all(a < b for a, b in itertools.pairwise(times))
    # OR-Tools' cost (length + dropped prizes) can fall while the reward falls too: those are no incumbents
    assert all(a < b for a, b in itertools.pairwise(values))
    assert values[-1] == res.reward  # summed as the checker sums it
