"""Stages III-IV: pruning (both scores), reinsertion, feasibility, against recomputed lengths."""

from __future__ import annotations

import numpy as np
import pytest

import mssbcr
from mssbcr.exceptions import InvalidParameterError
from mssbcr.generators import uniform
from solvers.grip.rollout import InstanceArrays, RolloutConfig, rollout_rewards, rollout_tours


def test_intended_pruning_removes_far_cheap_node(line_two_nodes):
    arr = InstanceArrays.of(line_two_nodes)
    tours, lengths, reward = rollout_tours(arr, np.array([0, 0]), RolloutConfig(reinsert=False))
    assert tours == [[0]] and reward == pytest.approx(1.0) and lengths[0] == pytest.approx(0.2)


def test_printed_pruning_removes_the_high_reward_node(line_two_nodes):
    arr = InstanceArrays.of(line_two_nodes)
    cfg = RolloutConfig(pruning="printed", reinsert=False)
    tours, _lengths, reward = rollout_tours(arr, np.array([0, 0]), cfg)
    # printed score: node 0: 0.7*(1-0.2/2)+0.3*1/1.2 = 0.88; node 1: 0.7*(1-1.8/2)+0.3*0.2/1.2 = 0.12
    # -> node 0 (reward 1) goes; the rest (node 1 alone, length 2) is still over budget and goes too
    assert tours == [[]] and reward == 0.0
    # reinsertion then recovers node 0 (gamma = 1 / 0.2)
    tours, _, reward = rollout_tours(arr, np.array([0, 0]), RolloutConfig(pruning="printed"))
    assert tours == [[0]] and reward == pytest.approx(1.0)


def test_reinsertion_takes_the_best_ratio_that_fits():
    # one agent at the origin, budget 1.05, both nodes unassigned: A at (0.5, 0) reward 0.5 (gamma 0.5/1.0),
    # B at (0, 0.1) reward 0.09 (gamma 0.09/0.2 = 0.45). A goes first; then B would add
    # d(O,B) + d(B,A) - d(O,A) = 0.1 + 0.5099 - 0.5 = 0.1099 and does not fit (1.0 + 0.11 > 1.05).
    inst = mssbcr.Instance(
        depots=np.array([[0.0, 0.0]]),
        nodes=np.array([[0.5, 0.0], [0.0, 0.1]]),
        rewards=np.array([0.5, 0.09]),
        budgets=np.array([1.05]),
    )
    arr = InstanceArrays.of(inst)
    tours, _lengths, reward = rollout_tours(arr, np.array([-1, -1]), RolloutConfig())
    assert tours == [[0]] and reward == pytest.approx(0.5)
    tours, _, reward = rollout_tours(arr, np.array([-1, -1]), RolloutConfig(reinsert=False))
    assert tours == [[]] and reward == 0.0


def test_ratio_pruning_removes_least_reward_per_saved_length(line_two_nodes):
    arr = InstanceArrays.of(line_two_nodes)
    # node 0: dL/r = 0.2/1 ; node 1: 1.8/0.2 = 9 -> node 1 goes
    tours, _, reward = rollout_tours(arr, np.array([0, 0]), RolloutConfig(pruning="ratio", reinsert=False))
    assert tours == [[0]] and reward == pytest.approx(1.0)


@pytest.mark.parametrize("pruning", ["intended", "printed", "ratio"])
@pytest.mark.parametrize("reoptimize", [False, True])
def test_every_rollout_is_feasible_and_matches_the_checker(pruning, reoptimize):
    rng = np.random.default_rng(0)
    cfg = RolloutConfig(pruning=pruning, reoptimize=reoptimize)
    for seed, (M, N) in enumerate([(2, 6), (3, 15), (5, 40), (1, 9)]):
        inst = uniform(M, N, seed=seed)
        arr = InstanceArrays.of(inst)
        assigns = rng.integers(-1, M, size=(6, N))
        scores = rollout_rewards(arr, assigns, cfg)
        for a, s in zip(assigns, scores, strict=True):
            tours, lengths, reward = rollout_tours(arr, a, cfg)
            ev = mssbcr.evaluate(inst, tours)
            assert ev.feasible
            assert ev.reward == pytest.approx(reward) == pytest.approx(s)
            np.testing.assert_allclose(ev.lengths, lengths, atol=1e-9)


def test_reinsertion_never_lowers_the_reward():
    rng = np.random.default_rng(1)
    inst = uniform(4, 30, seed=2)
    arr = InstanceArrays.of(inst)
    assigns = rng.integers(0, 4, size=(10, 30))
    with_iv = rollout_rewards(arr, assigns, RolloutConfig())
    without = rollout_rewards(arr, assigns, RolloutConfig(reinsert=False))
    assert (with_iv >= without - 1e-12).all() and (with_iv > without).any()


def test_asymmetric_matrix_and_open_tours():
    rng = np.random.default_rng(3)
    L = 2 + 6
    d = rng.uniform(0.1, 1.0, size=(L, L))
    np.fill_diagonal(d, 0.0)
    inst = mssbcr.Instance(
        depots=np.zeros((2, 2)),
        nodes=rng.random((6, 2)),
        rewards=rng.random(6),
        budgets=np.array([1.5, 2.0]),
        starts=[0, 1],
        ends=[1, 0],
        distances=d,
    )
    arr = InstanceArrays.of(inst)
    for a in rng.integers(-1, 2, size=(8, 6)):
        tours, _lengths, reward = rollout_tours(arr, a, RolloutConfig())
        ev = mssbcr.evaluate(inst, tours)
        assert ev.feasible and ev.reward == pytest.approx(reward)


def test_bad_assignment_is_an_error():
    arr = InstanceArrays.of(uniform(2, 4, seed=0))
    with pytest.raises(InvalidParameterError, match="one entry per node"):
        rollout_tours(arr, np.array([0, 1]), RolloutConfig())
    with pytest.raises(InvalidParameterError, match=r"agent indices in \[-1, 1\]"):
        rollout_tours(arr, np.array([0, 1, 2, 0]), RolloutConfig())


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"alpha": 1.5}, "alpha must be a number in [0, 1], got 1.5"),
        ({"pruning": "best"}, "pruning must be one of 'intended', 'printed', 'ratio', got 'best'"),
        ({"reinsert": 1}, "reinsert must be True or False, got 1"),
        ({"polish": -1}, "polish must be an integer in [0, 100000], got -1"),
        # an unhashable value must not reach the dict lookup
        ({"pruning": ["intended"]}, "pruning must be one of 'intended', 'printed', 'ratio', got ['intended']"),
    ],
)
def test_config_errors_name_the_field(kwargs, message):
    with pytest.raises(InvalidParameterError) as err:
        RolloutConfig(**kwargs)
    assert str(err.value) == message


def _asymmetric(inst, rng):
    """``inst`` with every distance scaled by its own factor in [0.8, 1.25]: asymmetric, possibly non-metric."""
    d = np.array(inst.dist) * rng.uniform(0.8, 1.25, size=inst.dist.shape)
    np.fill_diagonal(d, 0.0)
    return mssbcr.Instance(
        depots=inst.depots,
        nodes=inst.nodes,
        rewards=inst.rewards,
        budgets=inst.budgets,
        starts=inst.starts,
        ends=inst.ends,
        distances=d,
    )


@pytest.mark.parametrize("symmetric", [True, False])
def test_polished_rollouts_are_feasible_deterministic_and_keep_every_node_once(symmetric):
    """``polish``: kicks before and after pruning and after Stage IV, Stage IV again on the freed length."""
    rng = np.random.default_rng(7)
    inst = uniform(3, 60, seed=11)
    if not symmetric:
        inst = _asymmetric(inst, rng)
    arr = InstanceArrays.of(inst)
    cfg = RolloutConfig(pruning="ratio", reoptimize=True, polish=10)
    assigns = rng.integers(-1, 3, size=(6, 60))
    for a in assigns:
        tours, _lengths, reward = rollout_tours(arr, a, cfg)
        ev = mssbcr.evaluate(inst, tours)
        assert ev.feasible and ev.reward == pytest.approx(reward)
        again = rollout_tours(arr, a, cfg)
        assert again[0] == tours and again[2] == reward
    np.testing.assert_array_equal(rollout_rewards(arr, assigns, cfg), rollout_rewards(arr, assigns, cfg))


def test_polish_frees_length_that_stage_iv_fills():
    """Over many random assignments at 60 nodes per agent the polished pipeline collects more in total."""
    inst = uniform(2, 120, seed=3)
    arr = InstanceArrays.of(inst)
    rng = np.random.default_rng(0)
    assigns = rng.integers(0, 2, size=(20, 120))
    plain = rollout_rewards(arr, assigns, RolloutConfig(pruning="ratio", reoptimize=True))
    polished = rollout_rewards(arr, assigns, RolloutConfig(pruning="ratio", reoptimize=True, polish=10))
    assert polished.sum() > plain.sum()


@pytest.mark.parametrize("symmetric", [True, False])
def test_exchange_only_adds_reward_and_stays_feasible(symmetric):
    """Stage V swaps in more reward than it swaps out: after the same Stages III-IV, never less reward, and
    more over many random assignments; every tour fits its budget, on asymmetric matrices too."""
    rng = np.random.default_rng(5)
    inst = uniform(3, 50, seed=21)
    if not symmetric:
        inst = _asymmetric(inst, rng)
    arr = InstanceArrays.of(inst)
    assigns = rng.integers(-1, 3, size=(30, 50))
    for polish in (0, 10):
        base = RolloutConfig(pruning="ratio", reoptimize=True, polish=polish)
        cfg = RolloutConfig(pruning="ratio", reoptimize=True, polish=polish, exchange=True)
        without = rollout_rewards(arr, assigns, base)
        with_v = rollout_rewards(arr, assigns, cfg)
        assert np.all(with_v >= without - 1e-9) and with_v.sum() > without.sum()
        for a in assigns[:8]:
            tours, _lengths, reward = rollout_tours(arr, a, cfg)
            ev = mssbcr.evaluate(inst, tours)
            assert ev.feasible and ev.reward == pytest.approx(reward)
            assert sorted(v for t in tours for v in t) == sorted(set(v for t in tours for v in t))


def test_exchange_swaps_a_better_node_in():
    """One agent, budget for one node: Stage IV takes the best ratio, Stage V swaps in the larger reward."""
    inst = mssbcr.Instance(depots=[[0.0, 0.0]], nodes=[[0.1, 0.0], [-0.4, 0.0]], rewards=[1.0, 3.0], budgets=[0.85])
    arr = InstanceArrays.of(inst)
    tours, _, reward = rollout_tours(arr, np.array([-1, -1]), RolloutConfig())
    assert tours == [[0]] and reward == 1.0  # ratio 1/0.2 beats 3/0.8; both take 1.0 > 0.85
    tours, _, reward = rollout_tours(arr, np.array([-1, -1]), RolloutConfig(exchange=True))
    assert tours == [[1]] and reward == 3.0
