"""City scale: granular insertion, ``city``, the knapsack bound, and the refusal of dense-only methods."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest

import mssbcr
import mssbcr.instance
from mssbcr import InstanceTooLargeError
from mssbcr.bounds import knapsack_bound
from mssbcr.generators import uniform
from mssbcr.network import street_grid
from tests.timing import allowed, load_factor


@pytest.fixture
def small_limit(monkeypatch):
    """Instances above 300 locations count as city scale (no dense matrix)."""
    monkeypatch.setattr(mssbcr.instance, "DENSE_LIMIT", 300)


def test_above_the_limit_no_dense_matrix_is_built(small_limit):
    inst = uniform(5, 400, seed=2)
    assert not inst.dense
    res = mssbcr.solve(inst, "insertion")
    assert res.feasible and res.stats["granular"] is True
    assert "dist" not in inst.__dict__  # solve, the checker and the diagnostics never built it
    with pytest.raises(InstanceTooLargeError, match=r"405 locations, above DENSE_LIMIT = 300"):
        _ = inst.dist


@pytest.mark.parametrize("method", ["greedy", "pyvrp", "bnp", "refine"])
def test_dense_only_methods_refuse_at_once_by_name(small_limit, method):
    inst = uniform(5, 400, seed=2)
    start = time.perf_counter()
    with pytest.raises(
        InstanceTooLargeError,
        match=rf"method '{method}' needs the dense distance matrix.*"
        r"DENSE_LIMIT = 300.*methods that scale: city, grip, insertion",
    ):
        mssbcr.solve(inst, method)
    assert time.perf_counter() - start < 1.0


def test_refine_on_top_of_a_scalable_method_refuses_too(small_limit):
    with pytest.raises(InstanceTooLargeError, match="method 'refine'"):
        mssbcr.solve(uniform(5, 400, seed=2), "insertion", refine=True)


@pytest.mark.parametrize("seed", range(4))
def test_granular_insertion_is_close_to_the_dense_one_on_small_instances(seed):
    inst = uniform(5, 200, seed=seed)
    dense = mssbcr.solve(inst, "insertion")
    gran = mssbcr.solve(inst, "insertion", granular=True)
    assert gran.feasible
    assert gran.reward >= 0.95 * dense.reward  # 0.973-1.002 at 10,000 sites (benchmarks/results/city_scale.md)
    assert gran.bound >= dense.reward  # the knapsack bound holds for every solution


def test_city_improves_on_insertion_and_repeats_under_an_iteration_limit(small_limit):
    inst = uniform(10, 1000, seed=4)
    ins = mssbcr.solve(inst, "insertion")
    a = mssbcr.solve(inst, "city", seed=3, iterations=300)
    b = mssbcr.solve(inst, "city", seed=3, iterations=300)
    assert a.solution == b.solution and a.stats["iterations"] == 300
    assert a.reward > ins.reward
    assert a.bound is not None and a.bound >= a.reward


def test_insertion_polishes_its_construction_above_the_limit(small_limit):
    """Above the limit ``insertion`` runs N // 10 ruin-and-recreate iterations after the construction (the
    stand-in for the dense path's re-optimisation after every insertion); ``polish=0`` is the construction."""
    inst = uniform(5, 600, seed=4)
    plain = mssbcr.solve(inst, "insertion", polish=0)
    res = mssbcr.solve(inst, "insertion", seed=1)
    assert plain.stats["polish_iterations"] == 0 and res.stats["polish_iterations"] == 60
    assert res.stats["construct_reward"] == pytest.approx(plain.reward)
    assert res.reward > plain.reward  # 60 iterations find something on 600 sites
    assert mssbcr.solve(inst, "insertion", seed=1).solution == res.solution  # reproducible by seed
    with pytest.raises(mssbcr.InvalidParameterError, match="polish"):
        mssbcr.solve(inst, "insertion", polish=-1)


def test_threshold_acceptance_ends_at_the_best_state_met(small_limit):
    """With ``threshold`` > 0 worse states are accepted on the way, but the answer is the best one met: its
    reward is the last incumbent's, at least the hill climb's start, and a rerun repeats it."""
    inst = uniform(5, 600, seed=3)
    climb = mssbcr.solve(inst, "city", iterations=400, threshold=0)
    walk = mssbcr.solve(inst, "city", iterations=400, threshold=4.0)
    assert walk.incumbents[-1][1] == walk.reward and walk.reward >= walk.stats["construct_reward"]
    assert [v for _, v in walk.incumbents] == sorted({v for _, v in walk.incumbents})  # strictly rising
    assert mssbcr.solve(inst, "city", iterations=400, threshold=4.0).solution == walk.solution
    assert climb.solution != walk.solution  # the acceptance changed the path
    with pytest.raises(mssbcr.InvalidParameterError, match="threshold must be a finite number >= 0"):
        mssbcr.solve(inst, "city", threshold=-1.0)


def test_city_honours_its_time_limit(small_limit):
    inst = uniform(20, 3000, seed=1)
    mssbcr.solve(uniform(3, 400, seed=0), "city", iterations=5)  # warm-up in this process
    limit = 1.0 * load_factor()  # a second of this process's CPU, however loaded the machine is
    start = time.perf_counter()
    res = mssbcr.solve(inst, "city", time_limit=limit)
    wall = time.perf_counter() - start
    assert res.feasible and res.stats["iterations"] > 0
    assert wall <= allowed(limit)


def test_city_on_a_street_network_measures_shortest_paths(small_limit):
    graph = street_grid(25, 25, jitter=0.05, seed=1)
    rng = np.random.default_rng(0)
    chosen = rng.choice(625, size=404, replace=False)
    inst = mssbcr.Instance.from_graph(
        graph,
        depots=[int(v) for v in chosen[:4]],
        sites=[int(v) for v in chosen[4:]],
        rewards=rng.uniform(0, 1, 400),
        budgets=[12.0, 20.0, 30.0, 8.0],
    )
    assert inst.metric == "network"
    res = mssbcr.solve(inst, "city", iterations=100)
    assert res.feasible and res.reward > 0
    # every tour length, measured again on the all-pairs shortest paths of the graph
    full = inst.network.all_pairs()
    for j, tour in enumerate(res.solution.tours):
        if tour:
            locs = [int(inst.starts[j])] + [4 + i for i in tour] + [int(inst.ends[j])]
            length = sum(full[a, b] for a, b in itertools.pairwise(locs))
            assert res.evaluation.lengths[j] == pytest.approx(length, rel=1e-12)


def _small_cases():
    rng = np.random.default_rng(7)
    for k in range(12):
        n, m = int(rng.integers(3, 8)), int(rng.integers(1, 3))
        inst = uniform(m, n, seed=100 + k)
        if k % 3 == 1:  # a non-metric asymmetric matrix
            d = rng.uniform(0.05, 1.0, (m + n, m + n))
            np.fill_diagonal(d, 0.0)
            inst = inst.replace(distances=d, budgets=rng.uniform(0.5, 2.5, m))
        elif k % 3 == 2:  # open tours
            inst = mssbcr.Instance(
                depots=rng.uniform(0, 1, (2 * m, 2)),
                nodes=inst.nodes,
                rewards=inst.rewards,
                budgets=inst.budgets,
                starts=list(range(m)),
                ends=list(range(m, 2 * m)),
            )
        yield inst


@pytest.mark.parametrize("inst", list(_small_cases()), ids=lambda i: i.name)
def test_knapsack_bound_is_at_least_the_optimum(inst):
    opt = mssbcr.solve(inst, "bruteforce")
    assert knapsack_bound(inst) >= opt.reward - 1e-9


def test_knapsack_bound_is_zero_without_reachable_reward():
    inst = mssbcr.Instance(depots=[[0, 0]], nodes=[[5, 5]], rewards=[3.0], budgets=[1.0])
    assert knapsack_bound(inst) == 0.0


def test_a_street_network_instance_is_not_written_as_a_euclidean_one(small_limit, tmp_path):
    graph = street_grid(20, 20, seed=2)
    inst = mssbcr.Instance.from_graph(graph, depots=[0], sites=list(range(1, 400)), rewards=[1.0] * 399, budgets=[10.0])
    with pytest.raises(mssbcr.FormatError, match="street network"):
        mssbcr.write_instance(inst, tmp_path / "x.json")
    assert not (tmp_path / "x.json").exists()


def test_cli_refuses_a_dense_method_in_one_line_and_solves_with_city(small_limit, cli, tmp_path):
    path = tmp_path / "big.json"
    mssbcr.write_instance(uniform(5, 400, seed=9), path)
    rc, _, err = cli("solve", path, "--method", "greedy", "--out", tmp_path / "a.csv", "--no-progress")
    # the batch keeps the refusal as the instance's error row (no result is lost) and exits non-zero
    assert rc != 0 and "Traceback" not in err
    refusal = [ln for ln in err.splitlines() if "needs the dense distance matrix" in ln]
    assert len(refusal) == 1 and "method 'greedy'" in refusal[0] and "city, grip, insertion" in refusal[0]
    rc, _, err = cli(
        "solve", path, "--method", "city", "--param", "iterations=50", "--out", tmp_path / "b.csv", "--no-progress"
    )
    assert rc == 0, err
    rows = mssbcr.read_results(tmp_path / "b.csv")
    assert len(rows) == 1 and float(rows[0]["reward"]) > 0


def test_neighbours_of_a_matrix_break_ties_by_index():
    d = np.array([[0, 1, 1, 1, 1], [1, 0, 2, 2, 3], [1, 2, 0, 2, 2], [1, 2, 2, 0, 2], [1, 3, 2, 2, 0]], dtype=float)
    inst = mssbcr.Instance(depots=[[0, 0]], nodes=np.zeros((4, 2)), rewards=[1.0] * 4, budgets=[10.0], distances=d)
    idx, dd = inst.neighbours(2)
    assert idx.tolist() == [[1, 2], [0, 2], [0, 1], [1, 2]]
    assert dd.tolist() == [[2, 2], [2, 2], [2, 2], [2, 2]]
