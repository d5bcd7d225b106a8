"""``pyvrp``: PyVRP's iterated local search on the prize-collecting model (optional extra 'references')."""

from __future__ import annotations

import itertools
import time

import pytest

import mssbcr
from mssbcr import Instance, InvalidParameterError
from mssbcr.generators import uniform
from tests.timing import allowed

pytest.importorskip("pyvrp", reason="pyvrp is the 'references' extra: pip install 'mssbcr[references]'")


def nothing_reachable() -> Instance:
    """One agent with budget 0.1 and every node farther than 0.05: the empty solution is the only one."""
    return Instance(
        depots=[[0.0, 0.0]],
        nodes=[[0.5, 0.5], [0.9, 0.1]],
        rewards=[1.0, 2.0],
        budgets=[0.1],
        name="NothingReachable",
    )


def test_nothing_reachable_gives_the_empty_solution():
    res = mssbcr.solve(nothing_reachable(), "pyvrp", time_limit=0.3)
    assert res.reward == 0.0 and res.solution.tours == ((),)


def test_same_seed_same_answer_with_an_iteration_limit():
    inst = uniform(3, 25, seed=4)
    a = mssbcr.solve(inst, "pyvrp", seed=2, time_limit=10.0, max_iterations=300)
    b = mssbcr.solve(inst, "pyvrp", seed=2, time_limit=10.0, max_iterations=300)
    assert a.solution == b.solution and a.stats["iterations"] == 300


def test_time_limit_covers_model_building():
    mssbcr.solve(uniform(2, 6, seed=0), "pyvrp", time_limit=0.1)  # import PyVRP outside the timing
    start = time.perf_counter()
    res = mssbcr.solve(uniform(5, 200, seed=0), "pyvrp", time_limit=0.5)
    assert time.perf_counter() - start <= allowed(0.5)  # the whole call
    # the search stops on the call's clock, model building included (a wall-clock bound tight enough to see
    # the building's few tens of milliseconds would fail on a loaded machine)
    assert res.stats["build_s"] < res.stats["stop_at_s"] <= 0.5
    assert res.feasible and res.incumbents
    assert res.incumbents[-1][1] == pytest.approx(res.reward)


def test_beats_greedy_at_5x200():
    inst = uniform(5, 200, seed=1)
    ref = mssbcr.solve(inst, "pyvrp", time_limit=2.0)
    greedy = mssbcr.solve(inst, "greedy")
    assert ref.reward > 1.03 * greedy.reward


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"prize_weight": -1.0}, "prize_weight must be a finite number > 0, got -1.0"),
        ({"penalty_factor": float("inf")}, "penalty_factor must be a finite number > 0, got inf"),
        ({"max_iterations": 0}, "max_iterations must be None or an integer >= 1, got 0"),
        # integer prizes beyond 2**53 lose exactness and wrap around in int64 (the search then visits nothing)
        ({"prize_weight": 1e30}, "prize_weight is too large for this instance, got 1e+30"),
        ({"population": 25}, "unknown parameter(s) for method 'pyvrp': population"),
    ],
)
def test_bad_parameters_are_named(params, message):
    with pytest.raises(InvalidParameterError) as err:
        mssbcr.solve(uniform(2, 5, seed=0), "pyvrp", time_limit=0.1, **params)
    assert message in str(err.value)


def test_routes_read_back_are_the_routes_pyvrp_measured():
    # PyVRP's integer distance of its routes must be our float length, scaled and rounded up per arc: a wrong
    # client -> node mapping would give unrelated numbers
    inst = uniform(3, 30, seed=2)
    res = mssbcr.solve(inst, "pyvrp", time_limit=0.5)
    scaled = sum(res.evaluation.lengths) * res.stats["scale"]
    arcs = sum(len(t) + 1 for t in res.solution.tours if t)
    assert scaled <= res.stats["pyvrp_distance"] <= scaled + arcs


def test_anytime_incumbents_are_recorded_during_the_search():
    inst = uniform(5, 100, seed=0)
    res = mssbcr.solve(inst, "pyvrp", time_limit=1.0)
    times = [t for t, _ in res.incumbents]
    values = [v for _, v in res.incumbents]
    assert len(res.incumbents) >= 3
    assert all(a < b for a, b in itertools.pairwise(times))
    assert all(a < b for a, b in itertools.pairwise(values))
    assert values[-1] == res.reward  # the final solution, as the checker measures it
    assert times[0] < 0.5  # the first incumbent comes early, not at the end of the search


def test_a_best_initial_solution_is_an_incumbent_from_the_start():
    # on a tiny instance PyVRP's initial solution is already its best: it must still show on the curve
    res = mssbcr.solve(uniform(2, 10, seed=0), "pyvrp", time_limit=0.5)
    assert res.incumbents and res.incumbents[0][0] < 0.25
    assert res.incumbents[-1][1] == res.reward


# ---------------------------------------------------------------------------------------------- warm start
def test_spec_accepts_an_initial_solution():
    assert mssbcr.registry.get("pyvrp").accepts_initial


def test_warm_start_is_mapped_to_pyvrps_clients():
    # small budgets leave many nodes unreachable, so PyVRP's client k is not node k: a wrong mapping would
    # make PyVRP measure another route than ours (its integer length is our float length, scaled, rounded up)
    inst = uniform(3, 40, seed=5, budget_range=(0.4, 0.9))
    start = mssbcr.solve(inst, "insertion")
    res = mssbcr.solve(inst, "pyvrp", time_limit=5.0, max_iterations=1, initial=start.solution)
    s = res.stats
    assert s["model_nodes"] < inst.num_nodes and s["initial_dropped"] == 0
    scaled = sum(start.evaluation.lengths) * s["scale"]
    arcs = sum(len(t) + 1 for t in start.solution.tours if t)
    assert scaled <= s["initial_pyvrp_distance"] <= scaled + arcs
    assert res.incumbents[0][1] == pytest.approx(start.reward)  # the warm start is the first incumbent
    assert res.reward >= start.reward


def test_warm_start_is_never_lost():
    # a long run's answer as the start of a one-iteration run with another seed: the answer cannot drop
    inst = uniform(4, 60, seed=3)
    good = mssbcr.solve(inst, "pyvrp", time_limit=1.0)
    again = mssbcr.solve(inst, "pyvrp", seed=7, time_limit=5.0, max_iterations=1, initial=good.solution)
    cold = mssbcr.solve(inst, "pyvrp", seed=7, time_limit=5.0, max_iterations=1)
    assert again.reward >= good.reward > cold.reward


def test_warm_start_skips_pyvrps_own_construction():
    # from a start PyVRP need not build and exhaustively improve a random solution: at N = 1000 that is most
    # of a short limit, so a warm start gets its first incumbent (the start) at once
    inst = uniform(20, 1000, seed=0)
    start = mssbcr.solve(inst, "insertion")
    mssbcr.solve(uniform(2, 6, seed=0), "pyvrp", time_limit=0.1)  # import PyVRP outside the timing
    warm = mssbcr.solve(inst, "pyvrp", time_limit=0.5, initial=start.solution)
    assert warm.incumbents[0][0] < 0.25 and warm.reward >= start.reward


@pytest.mark.parametrize(
    ("initial", "message"),
    [
        ([[0]], "initial must be a mssbcr.Solution or None, got list"),
        (mssbcr.Solution([[0]]), "initial is not a solution of this instance"),
        (mssbcr.Solution([[0, 1, 2, 3, 4], []]), "initial must be feasible, got agents[0] over budget"),
    ],
)
def test_bad_initial_is_named(initial, message):
    inst = Instance(
        depots=[[0.0, 0.0]],
        nodes=[[1.0, 0.0], [0.0, 1.0], [1.0, 1.0], [2.0, 2.0], [0.5, 0.5]],
        rewards=[1.0] * 5,
        budgets=[1.0, 1.0],
        starts=[0, 0],
        ends=[0, 0],
    )
    with pytest.raises(InvalidParameterError) as err:
        mssbcr.solve(inst, "pyvrp", time_limit=0.2, initial=initial)
    assert message in str(err.value)
