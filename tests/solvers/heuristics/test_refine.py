"""The ``refine`` local search, through ``mssbcr.solve`` (the checker verifies every solution)."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import mssbcr
from mssbcr import Instance, InvalidParameterError, InvalidSolutionError, Solution
from tests.timing import allowed


def random_feasible(inst: Instance, seed: int) -> Solution:
    """A random feasible solution: each agent takes random nodes while their out-and-back order fits."""
    rng = np.random.default_rng(seed)
    D, dist = inst.num_depots, inst.dist
    free = list(rng.permutation(inst.num_nodes))
    tours = []
    for j in range(inst.num_agents):
        s, e, b = int(inst.starts[j]), int(inst.ends[j]), float(inst.budgets[j])
        tour: list[int] = []
        for i in list(free):
            cand = [*tour, int(i)]
            path = [s, *(D + k for k in cand), e]
            if sum(dist[a, c] for a, c in itertools.pairwise(path)) <= b and rng.random() < 0.5:
                tour = cand
                free.remove(i)
        tours.append(tour)
    return Solution(tours)


# --------------------------------------------------------------------------- tiny named cases
def relocate_frees_budget() -> Instance:
    """Agent 0 at (0, 0), budget 18.5; agent 1 at (10, 0), budget 5. Node 0 at (9, 0) (reward 2) is far from
    agent 0, node 1 at (0, 3) (reward 1) is near it. Initial: agent 0 serves node 0 (length 18); node 1 does
    not fit beside it (21.5) and has a lower reward (no exchange). Relocating node 0 to agent 1 (length 2)
    frees agent 0 for node 1."""
    return Instance(depots=[[0, 0], [10, 0]], nodes=[[9, 0], [0, 3]], rewards=[2.0, 1.0], budgets=[18.5, 5.0])


def test_relocate_frees_budget_for_an_insertion():
    inst = relocate_frees_budget()
    initial = Solution([[0], []])
    res = mssbcr.solve(inst, "refine", initial=initial)
    assert res.solution.tours == ((1,), (0,))
    assert res.reward == 3.0
    stuck = mssbcr.solve(inst, "refine", initial=initial, inter=False)
    assert stuck.reward == 2.0


def exchange_for_higher_reward() -> Instance:
    """One agent at the origin, budget 2: node 0 at (1, 0) reward 0.5, node 1 at (0, 1) reward 0.9. Either
    fits alone (length 2), both do not (3.41)."""
    return Instance(depots=[[0, 0]], nodes=[[1, 0], [0, 1]], rewards=[0.5, 0.9], budgets=[2.0])


def test_exchange_swaps_in_the_higher_reward():
    inst = exchange_for_higher_reward()
    res = mssbcr.solve(inst, "refine", initial=Solution([[0]]))
    assert res.solution.tours == ((1,),)
    assert res.stats["exchanges"] == 1
    off = mssbcr.solve(inst, "refine", initial=Solution([[0]]), exchange=False, eject=False)
    assert off.solution.tours == ((0,),)


def one_out_two_in() -> Instance:
    """One agent at the origin, budget 2: node 0 at (1, 0) reward 1 (length 2 alone); nodes 1 at (0, 0.5) and
    2 at (0, 0.9), reward 0.6 each (length 1.8 together). Neither fits beside node 0 and neither alone beats
    it, so only eject-and-refill finds the 1.2 solution."""
    return Instance(depots=[[0, 0]], nodes=[[1, 0], [0, 0.5], [0, 0.9]], rewards=[1.0, 0.6, 0.6], budgets=[2.0])


def test_eject_and_refill_trades_one_node_for_two():
    inst = one_out_two_in()
    res = mssbcr.solve(inst, "refine", initial=Solution([[0]]))
    assert sorted(res.solution.tours[0]) == [1, 2]
    assert res.reward == pytest.approx(1.2)
    assert res.stats["ejections"] == 1
    off = mssbcr.solve(inst, "refine", initial=Solution([[0]]), eject=False)
    assert off.solution.tours == ((0,),)


def test_intra_tour_moves_shorten_a_crossing_tour():
    # four corners of a square visited in a crossing order
    inst = Instance(depots=[[0, 0]], nodes=[[1, 0], [0, 1], [1, 1]], rewards=[1, 1, 1], budgets=[10.0])
    res = mssbcr.solve(inst, "refine", initial=Solution([[0, 1, 2]]))
    assert res.evaluation.length == pytest.approx(4.0)


def test_from_nothing_builds_a_solution():
    inst = mssbcr.generators.uniform(3, 30, seed=2)
    res = mssbcr.solve(inst, "refine")
    assert res.feasible
    assert res.reward >= mssbcr.solve(inst, "insertion").reward - 1e-9


# --------------------------------------------------------------------------- properties
@settings(max_examples=25, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), M=st.integers(1, 3), N=st.integers(0, 25))
def test_never_worse_than_a_random_feasible_initial(seed, M, N):
    inst = mssbcr.generators.uniform(M, N, seed=seed)
    initial = random_feasible(inst, seed)
    before = mssbcr.evaluate(inst, initial)
    assert before.feasible
    res = mssbcr.solve(inst, "refine", initial=initial)
    assert res.reward >= before.reward - 1e-12
    if res.reward == pytest.approx(before.reward, abs=1e-12):
        assert res.evaluation.length <= before.length + 1e-9


@settings(max_examples=15, deadline=None, derandomize=True)
@given(seed=st.integers(0, 10_000), N=st.integers(1, 20))
def test_asymmetric_matrix_with_distinct_depots(seed, N):
    rng = np.random.default_rng(seed)
    depots, nodes = rng.random((3, 2)), rng.random((N, 2))
    c = np.vstack([depots, nodes])
    d = np.sqrt(((c[:, None] - c[None]) ** 2).sum(-1)) + rng.random((N + 3, N + 3)) * 0.4
    np.fill_diagonal(d, 0.0)
    inst = Instance(
        depots=depots,
        nodes=nodes,
        rewards=rng.random(N),
        budgets=rng.uniform(0.5, 2.5, 2),
        starts=[0, 1],
        ends=[2, 0],
        distances=d,
    )
    base = mssbcr.solve(inst, "insertion")
    res = mssbcr.solve(inst, "insertion", refine=True)  # solve() checks feasibility and claimed reward
    assert res.reward >= base.reward - 1e-12


@pytest.mark.parametrize("seed", range(12))
def test_never_above_the_brute_force_optimum_and_often_on_it(seed):
    inst = mssbcr.generators.uniform(2, 6, seed=seed, budget_range=(0.5, 2.0))
    opt = mssbcr.solve(inst, "bruteforce").reward
    res = mssbcr.solve(inst, "insertion", refine=True)
    assert res.reward <= opt + 1e-9
    # the local search is not exact, but on these tiny instances it is within 25% of the optimum
    assert res.reward >= 0.75 * opt


def test_deterministic():
    inst = mssbcr.generators.uniform(5, 80, seed=4)
    a = mssbcr.solve(inst, "insertion", refine=True, seed=0)
    b = mssbcr.solve(inst, "insertion", refine=True, seed=3)
    assert a.solution == b.solution


def test_refine_improves_the_greedy_on_average():
    gains = []
    for seed in range(5):
        inst = mssbcr.generators.uniform(5, 100, seed=seed)
        base = mssbcr.solve(inst, "insertion").reward
        gains.append(mssbcr.solve(inst, "insertion", refine=True).reward - base)
    assert min(gains) >= -1e-9  # never worse on any instance (it starts from the greedy)
    assert sum(gains) > 0


def test_time_limit_is_honoured():
    mssbcr.solve(mssbcr.generators.uniform(2, 10, seed=0), "refine")  # compile / load the cache first
    inst = mssbcr.generators.uniform(20, 1000, seed=1)
    inst.dist  # noqa: B018  (distance matrix outside the timing)
    t = time.perf_counter()
    res = mssbcr.solve(inst, "refine", time_limit=0.05)
    elapsed = time.perf_counter() - t
    assert res.feasible
    assert not res.stats["local_optimum"]
    # one compiled step may overrun the limit a little, more on shared CI cores: 10% + 0.5 s (that the limit
    # cut the search short is the `local_optimum` check above)
    assert elapsed < allowed(0.05)


def test_max_rounds():
    inst = mssbcr.generators.uniform(5, 100, seed=1)
    res = mssbcr.solve(inst, "refine", max_rounds=1)
    assert res.stats["rounds"] == 1


# --------------------------------------------------------------------------- bad input
def test_infeasible_initial_is_refused_naming_the_agent():
    inst = exchange_for_higher_reward()
    msg = r"agents\[0\] tour length 3\.414213562 exceeds its budget 2"
    with pytest.raises(InvalidParameterError, match=msg):
        mssbcr.solve(inst, "refine", initial=Solution([[0, 1]]))


def test_structurally_wrong_initial_is_refused():
    inst = exchange_for_higher_reward()
    with pytest.raises(InvalidSolutionError, match="one tour per agent"):
        mssbcr.solve(inst, "refine", initial=Solution([[0], []]))
    with pytest.raises(InvalidParameterError, match=r"initial must be a mssbcr\.Solution or None, got list"):
        mssbcr.solve(inst, "refine", initial=[[0]])


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"swap": True}, "unknown parameter\\(s\\) for method 'refine': swap"),
        ({"max_rounds": 0}, "max_rounds must be None or an integer >= 1, got 0"),
        ({"inter": "yes"}, "inter must be True or False, got 'yes'"),
        ({"eject": None}, "eject must be True or False, got None"),
        ({"ratio": "x"}, "ratio must be one of 'reward_per_length', 'reward', got 'x'"),
        # an unhashable value (--param ratio={}) must not reach the dict lookup
        ({"ratio": {}}, "ratio must be one of 'reward_per_length', 'reward', got {}"),
    ],
)
def test_bad_parameters_raise_naming_them(params, message):
    with pytest.raises(InvalidParameterError, match=message):
        mssbcr.solve(exchange_for_higher_reward(), "refine", **params)
