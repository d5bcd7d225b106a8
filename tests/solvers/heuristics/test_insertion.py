"""The ``insertion`` greedy, always through ``mssbcr.solve`` so the checker verifies every solution."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

import mssbcr
from mssbcr import Instance, InvalidParameterError
from solvers.heuristics._local_search import caps_for


def two_depots_asymmetric(seed: int) -> Instance:
    """Two agents with distinct start and end depots on a one-way-toll (asymmetric) matrix."""
    rng = np.random.default_rng(seed)
    depots, nodes = rng.random((2, 2)), rng.random((12, 2))
    c = np.vstack([depots, nodes])
    d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(-1)) + rng.random((14, 14)) * 0.3
    np.fill_diagonal(d, 0.0)
    return Instance(
        depots=depots,
        nodes=nodes,
        rewards=rng.random(12),
        budgets=[2.0, 1.5],
        starts=[0, 1],
        ends=[1, 0],
        distances=d,
        name=f"TwoDepotsAsymmetric_s{seed}",
    )


def reference_greedy(inst: Instance, ratio: str = "reward_per_length") -> list[list[int]]:
    """The same greedy without improvement, written plainly: every delta from recomputed tour lengths."""
    D, dist, rewards = inst.num_depots, inst.dist, inst.rewards
    caps = caps_for(inst)

    def length(j, tour):
        if not tour:
            return 0.0
        path = [int(inst.starts[j]), *(D + i for i in tour), int(inst.ends[j])]
        return sum(dist[a, b] for a, b in itertools.pairwise(path))

    tours: list[list[int]] = [[] for _ in range(inst.num_agents)]
    free = set(range(inst.num_nodes))
    while True:
        best = None
        for i in sorted(free):
            if rewards[i] <= 0:
                continue
            for j in range(inst.num_agents):
                base = length(j, tours[j])
                t = tours[j]
                deltas = [length(j, [*t[:p], i, *t[p:]]) - base for p in range(len(t) + 1)]
                p = int(np.argmin(deltas))
                c = deltas[p]
                if base + c > caps[j]:
                    continue
                key = (np.inf if c <= 0 else rewards[i] / c) if ratio == "reward_per_length" else rewards[i]
                cand = (key, rewards[i], -c)
                if best is None or cand > best[0]:
                    best = (cand, i, j, p)
        if best is None:
            return tours
        _, i, j, p = best
        tours[j].insert(p, i)
        free.discard(i)


# --------------------------------------------------------------------------- against the plain reference
@pytest.mark.parametrize("ratio", ["reward_per_length", "reward"])
@pytest.mark.parametrize("seed", range(4))
def test_incremental_rows_give_the_same_solution_as_the_plain_reference(ratio, seed):
    inst = mssbcr.generators.uniform(3, 25, seed=seed)
    res = mssbcr.solve(inst, "insertion", improve=False, ratio=ratio)
    assert [list(t) for t in res.solution.tours] == reference_greedy(inst, ratio)


def test_reference_agreement_on_an_asymmetric_instance_with_distinct_depots():
    inst = two_depots_asymmetric(3)
    res = mssbcr.solve(inst, "insertion", improve=False)
    assert [list(t) for t in res.solution.tours] == reference_greedy(inst)


# --------------------------------------------------------------------------- behaviour on tiny named cases
def ratio_versus_reward() -> Instance:
    """Depot at the origin, budget 2. Node 0 at (1, 0), reward 1 (out and back 2: ratio 0.5); node 1 at
    (0, 0.3), reward 0.4 (out and back 0.6: ratio 0.67). Both together need 2.34."""
    return Instance(depots=[[0, 0]], nodes=[[1, 0], [0, 0.3]], rewards=[1.0, 0.4], budgets=[2.0])


def test_reward_per_length_takes_the_efficient_node():
    res = mssbcr.solve(ratio_versus_reward(), "insertion")
    assert res.solution.tours == ((1,),)
    assert res.reward == pytest.approx(0.4)


def test_ratio_reward_takes_the_largest_reward_that_fits():
    res = mssbcr.solve(ratio_versus_reward(), "insertion", ratio="reward")
    assert res.solution.tours == ((0,),)
    assert res.reward == 1.0


def test_colocated_nodes_have_zero_added_length_and_are_all_taken_except_zero_reward():
    inst = Instance(depots=[[0, 0]], nodes=[[1, 0], [1, 0], [1, 0]], rewards=[1.0, 2.0, 0.0], budgets=[2.0])
    res = mssbcr.solve(inst, "insertion")
    assert sorted(res.solution.tours[0]) == [0, 1]
    assert res.reward == 3.0


def test_zero_budgets_give_the_empty_solution():
    # (no nodes at all is in the conformance suite)
    zero = mssbcr.generators.uniform(3, 10, seed=0).replace(budgets=[0.0, 0.0, 0.0])
    res = mssbcr.solve(zero, "insertion")
    assert res.solution == mssbcr.Solution.empty(3)
    assert res.stats["insertions"] == 0


def test_budget_is_used_up_to_the_edge():
    # points on a line: 0.4 out, 0.4 back fits budget 0.8 exactly (up to rounding)
    inst = Instance(
        depots=[[0, 0]], nodes=[[0.1, 0], [0.2, 0], [0.4, 0], [0.5, 0]], rewards=[1, 1, 1, 1], budgets=[0.8]
    )
    res = mssbcr.solve(inst, "insertion")
    assert sorted(res.solution.tours[0]) == [0, 1, 2]


# --------------------------------------------------------------------------- properties
@pytest.mark.parametrize("seed", range(3))
def test_feasible_deterministic_and_seed_independent(seed):
    inst = mssbcr.generators.uniform(5, 60, seed=seed)
    a = mssbcr.solve(inst, "insertion", seed=0)
    b = mssbcr.solve(inst, "insertion", seed=7)
    assert a.feasible
    assert a.solution == b.solution
    assert a.stats["insertions"] == a.evaluation.num_visited


def test_improvement_lets_more_fit():
    total_plain = total_improved = 0.0
    for seed in range(5):
        inst = mssbcr.generators.uniform(5, 100, seed=seed)
        total_plain += mssbcr.solve(inst, "insertion", improve=False).reward
        total_improved += mssbcr.solve(inst, "insertion").reward
    assert total_improved > total_plain


def test_asymmetric_instance_with_distinct_depots_is_feasible():
    res = mssbcr.solve(two_depots_asymmetric(1), "insertion")
    assert res.feasible
    assert res.reward > 0


def test_large_instance_is_fast():
    inst = mssbcr.generators.uniform(20, 1000, seed=0)
    mssbcr.solve(mssbcr.generators.uniform(2, 10, seed=0), "insertion")  # compile / load the cache first
    inst.dist  # noqa: B018  (distance matrix outside the timing)
    t = time.process_time()  # the algorithm's own cost: CPU seconds do not stretch on shared CI cores
    res = mssbcr.solve(inst, "insertion")
    elapsed = time.process_time() - t
    assert res.evaluation.num_visited > 300
    assert elapsed < 2.0  # about 0.2 s here


# --------------------------------------------------------------------------- parameters
@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"improv": True}, "unknown parameter\\(s\\) for method 'insertion': improv"),
        ({"ratio": "length"}, "ratio must be one of 'reward_per_length', 'reward', got 'length'"),
        ({"improve": 1}, "improve must be True or False, got 1"),
        # a JSON list from --param ratio=[1] is unhashable: it must not reach the dict lookup
        ({"ratio": [1]}, "ratio must be one of 'reward_per_length', 'reward', got \\[1\\]"),
    ],
)
def test_bad_parameters_raise_naming_them(params, message):
    with pytest.raises(InvalidParameterError, match=message):
        mssbcr.solve(ratio_versus_reward(), "insertion", **params)
