"""``method="grip"`` through mssbcr.solve (so the checker verifies every solution): feasibility, determinism,
options, ablation stages, errors."""

from __future__ import annotations

import numpy as np
import pytest

import mssbcr
from mssbcr.generators import uniform
from solvers.grip import checkpoint as ckpt

INSTANCES = [(2, 6, 0), (3, 12, 1), (5, 30, 2), (1, 4, 3)]


@pytest.mark.parametrize(
    "params",
    [
        {},
        {"samples": 8},
        {"augment": True},
        {"reoptimize": True},
        {"pruning": "printed"},
        {"stages": "s1s2s3"},
        {"stages": "s3s4"},
        {"stages": "s3"},
        {"stages": "s3s4", "base_assignment": "nearest"},
        {"samples": 4, "augment": True, "refine": True},
        {"samples": 4, "rescore": 2},
        {"samples": 6, "refine_top": 3},
        {"rescore": 1, "pruning": "ratio"},
    ],
    ids=lambda p: ",".join(f"{k}={v}" for k, v in p.items()) or "faithful",
)
def test_feasible_and_deterministic(tiny_checkpoint, params):
    for M, N, seed in INSTANCES:
        inst = uniform(M, N, seed=seed)
        a = mssbcr.solve(inst, "grip", seed=1, checkpoint=tiny_checkpoint, **params)
        b = mssbcr.solve(inst, "grip", seed=1, checkpoint=tiny_checkpoint, **params)
        assert a.evaluation.feasible  # solve() has already refused anything infeasible
        assert a.solution == b.solution


def test_more_candidates_never_lower_the_reward(tiny_checkpoint):
    for M, N, seed in INSTANCES:
        inst = uniform(M, N, seed=seed)
        base = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint).evaluation.reward
        more = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint, samples=16, augment=True)
        assert more.evaluation.reward >= base - 1e-12
        assert more.stats["candidates"] == 8 + 16 + 1  # and the empty start
        again = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint, samples=16, augment=True, rescore=4)
        assert again.evaluation.reward >= more.evaluation.reward - 1e-12


def test_reinsertion_stage_never_lowers_the_reward(tiny_checkpoint):
    inst = uniform(4, 40, seed=5)
    full = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint).evaluation.reward
    s123 = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint, stages="s1s2s3").evaluation.reward
    assert full >= s123 - 1e-12


def test_explicit_asymmetric_distances_and_big_coordinates(tiny_checkpoint):
    rng = np.random.default_rng(0)
    d = rng.uniform(10, 200, size=(9, 9))
    np.fill_diagonal(d, 0.0)
    inst = mssbcr.Instance(
        depots=rng.random((2, 2)) * 1000,
        nodes=rng.random((7, 2)) * 1000,
        rewards=rng.random(7) * 30,
        budgets=[300.0, 500.0],
        distances=d,
    )
    res = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint, augment=True, samples=4)
    assert res.evaluation.feasible


def test_instance_without_nodes(tiny_checkpoint):
    inst = mssbcr.Instance(depots=np.zeros((1, 2)), nodes=np.zeros((0, 2)), rewards=[], budgets=[1.0])
    res = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint)
    assert res.solution.tours == ((),)


def test_weights_load_once_per_process(tiny_checkpoint):
    from pathlib import Path

    ckpt.clear_cache()
    m1 = ckpt.load_policy(tiny_checkpoint)
    m2 = ckpt.load_policy(Path(tiny_checkpoint))
    assert m1 is m2 and not m1.training
    inst = uniform(2, 6, seed=0)
    assert mssbcr.solve(inst, "grip", checkpoint=Path(tiny_checkpoint)).evaluation.feasible
    assert ckpt.load_policy(tiny_checkpoint) is m1  # solve() reused the cached policy


@pytest.mark.parametrize(
    "params, message",
    [
        ({"stages": "s4"}, "stages must be one of 'full', 's1s2s3', 's3s4', 's3', got 's4'"),
        ({"samples": -1}, "samples must be an integer in [0, 2**63 - 1], got -1"),
        ({"pruning": "x"}, "pruning must be one of 'intended', 'printed', 'ratio', got 'x'"),
        ({"temperature": 2}, "unknown parameter(s) for method 'grip': temperature"),
        ({"checkpoint": "/nonexistent/g.pt"}, "checkpoint must be an existing file, got '/nonexistent/g.pt'"),
        # unhashable values (from --param stages=[1]) must not reach the dict lookups
        ({"stages": [1]}, "stages must be one of 'full', 's1s2s3', 's3s4', 's3', got [1]"),
        ({"pruning": {}}, "pruning must be one of 'intended', 'printed', 'ratio', got {}"),
        # torch takes the count as int64
        ({"samples": 2**70}, f"samples must be an integer in [0, 2**63 - 1], got {2**70}"),
    ],
)
def test_parameter_errors_name_the_parameter(params, message):
    with pytest.raises(mssbcr.InvalidParameterError) as err:
        mssbcr.solve(uniform(2, 5, seed=0), "grip", **params)
    assert message in str(err.value)


def test_a_file_that_is_not_a_torch_file_is_one_short_format_error(tmp_path):
    # torch.load raises pickle.UnpicklingError with a paragraph about weights_only; the user gets one line
    notes = tmp_path / "notes.txt"
    notes.write_text("not weights\n", encoding="utf-8")
    with pytest.raises(mssbcr.FormatError) as err:
        mssbcr.solve(uniform(2, 5, seed=0), "grip", checkpoint=str(notes))
    assert str(err.value).startswith(f"checkpoint {str(notes)!r} is not a readable GRIP checkpoint (")
    assert "\n" not in str(err.value) and len(str(err.value)) < 300


def test_not_a_checkpoint_is_a_format_error(tmp_path):
    import torch

    bad = tmp_path / "bad.pt"
    torch.save({"weights": torch.zeros(2)}, bad)
    with pytest.raises(mssbcr.FormatError, match="must have format 'mssbcr-grip/1'"):
        mssbcr.solve(uniform(2, 5, seed=0), "grip", checkpoint=str(bad))


@pytest.mark.skipif(not ckpt.SHIPPED.is_file(), reason="no shipped weights in this checkout")
def test_shipped_weights_solve_out_of_the_box():
    inst = uniform(5, 50, seed=0)
    a = mssbcr.solve(inst, "grip")
    b = mssbcr.solve(inst, "grip")
    assert a.evaluation.feasible and a.solution == b.solution and a.evaluation.reward > 0


def test_shipped_weights_by_name():
    names = ckpt.shipped_names()
    if "grip_untrained" not in names:
        pytest.skip("the ablation checkpoints ship with the repository, not with a wheel")
    assert "grip" in names
    assert ckpt.resolve_checkpoint(None) == ckpt.SHIPPED
    assert ckpt.resolve_checkpoint("shipped:grip") == ckpt.SHIPPED
    assert ckpt.resolve_checkpoint("shipped:grip_untrained").parent.name == "ablation"
    inst = uniform(5, 50, seed=0)
    a = mssbcr.solve(inst, "grip", checkpoint="shipped:grip_untrained")
    assert a.evaluation.feasible
    with pytest.raises(mssbcr.InvalidParameterError, match="names no shipped weights; choose from shipped:"):
        mssbcr.solve(inst, "grip", checkpoint="shipped:nope")
    with pytest.raises(mssbcr.InvalidParameterError, match="names no shipped weights"):
        mssbcr.solve(inst, "grip", checkpoint="shipped:../grip")


def test_too_many_samples_is_one_clear_error(tiny_checkpoint):
    inst = uniform(3, 20, seed=0)
    with pytest.raises(mssbcr.InvalidParameterError, match=r"samples=1000000000000 is too many for 20 nodes"):
        mssbcr.solve(inst, "grip", checkpoint=str(tiny_checkpoint), samples=10**12)


def test_empty_start_keeps_the_better_of_the_policy_and_empty_tours(tiny_checkpoint, monkeypatch):
    from solvers.grip import options

    for M, N, seed in [*INSTANCES, (4, 40, 5)]:
        inst = uniform(M, N, seed=seed)
        both = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint)
        policy = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint, empty_start=False)
        empty = mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint, stages="s3s4", base_assignment="none")
        assert both.reward == pytest.approx(max(policy.reward, empty.reward))
        assert both.stats["candidates"] == 2 and policy.stats["candidates"] == 1
        assert both.stats["empty_start_won"] == (empty.reward > policy.reward + 1e-9)
    assert mssbcr.solve(inst, "grip", faithful=True).stats["candidates"] == 1  # the paper has no empty start
    monkeypatch.setattr(options, "EMPTY_START_MAX_NODES", 39)  # above the cap: the policy's candidate only
    assert mssbcr.solve(inst, "grip", checkpoint=tiny_checkpoint).stats["candidates"] == 1
