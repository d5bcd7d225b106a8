"""Training smoke test (seconds on CPU), checkpoint round trip, resume, and the ``train`` CLI subcommand."""

from __future__ import annotations

import argparse
import csv
import json
import math

import pytest

from mssbcr.exceptions import InvalidParameterError
from mssbcr.generators import uniform
from solvers.compose.grip import insertion_rewards
from solvers.grip import checkpoint as ckpt
from solvers.grip.baseline import SharedBaseline
from solvers.grip.cli import config_from_args, register
from solvers.grip.features import collate
from solvers.grip.policy import GripPolicy, ModelConfig
from solvers.grip.trainer import TrainConfig, train

torch = pytest.importorskip("torch")

TINY = dict(
    steps=6,
    batch_size=4,
    samples=4,
    lr=1e-2,
    min_agents=2,
    max_agents=3,
    min_nodes_per_agent=3,
    max_nodes=16,
    val_size=8,
    val_every=2,
    seed=0,
    device="cpu",
    model=ModelConfig(embed_dim=16, heads=2, layers=1).to_dict(),
)


def test_shared_baseline_advantage_and_loss():
    r = torch.tensor([[1.0, 3.0], [2.0, 2.0]])
    adv = SharedBaseline().advantage(r)
    assert torch.equal(adv, torch.tensor([[-1.0, 1.0], [0.0, 0.0]]))
    logp = torch.tensor([[-1.0, -2.0], [-3.0, -4.0]], requires_grad=True)
    loss = SharedBaseline().loss(r, logp)
    loss.backward()
    # d loss / d logp = -A / (B*S): raising the better sample's likelihood lowers the loss
    assert torch.allclose(logp.grad, torch.tensor([[0.25, -0.25], [0.0, 0.0]]))


def test_training_smoke_loss_finite_and_validation_moves(tmp_path):
    cfg = TrainConfig(**TINY)
    res = train(cfg, tmp_path / "run", progress=False, reference=insertion_rewards)
    rows = res["curve"]
    assert [r["step"] for r in rows] == [0, 2, 4, 6]
    assert all(math.isfinite(r["loss"]) for r in rows[1:])
    assert len({round(r["val_reward"], 9) for r in rows}) > 1  # the policy changed its greedy decisions
    assert all(r["val_ratio_insertion"] > 0 for r in rows)
    assert res["net_s"] > 0 and res["rollout_s"] > 0
    args = json.loads((tmp_path / "run" / "args.json").read_text())
    assert args["lr"] == 1e-2 and args["model"]["embed_dim"] == 16
    with (tmp_path / "run" / "curve.csv").open() as f:
        assert len(list(csv.DictReader(f))) == 4
    best = ckpt.load_checkpoint(tmp_path / "run" / "best.pt")
    assert best["metrics"]["val_reward"] == pytest.approx(max(r["val_reward"] for r in rows))


def test_stage_iii_reward_training_still_validates_the_full_pipeline(tmp_path):
    import torch

    cfg = TrainConfig(**{**TINY, "steps": 2, "reinsert": False, "threads": 1})
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    try:
        res = train(cfg, tmp_path / "s3", progress=False)
        assert torch.get_num_threads() == 2  # training ran on one thread and left the caller's setting alone
    finally:
        torch.set_num_threads(before)
    full = train(TrainConfig(**{**TINY, "steps": 2}), tmp_path / "full", progress=False)
    # same initial weights, same validation pipeline (stages III-IV): the same step-0 validation reward
    assert res["curve"][0]["val_reward"] == pytest.approx(full["curve"][0]["val_reward"])
    assert res["curve"][1]["train_reward"] < full["curve"][1]["train_reward"]  # Stage III alone earns less


def test_training_is_reproducible_and_resumes_where_it_stopped(tmp_path):
    full = train(TrainConfig(**TINY), tmp_path / "a", progress=False)
    half = TrainConfig(**{**TINY, "steps": 4})
    train(half, tmp_path / "b", progress=False)
    resumed = train(TrainConfig(**TINY), tmp_path / "b", resume=tmp_path / "b" / "last.pt", progress=False)
    assert resumed["steps"] == 6
    a = ckpt.load_checkpoint(tmp_path / "a" / "last.pt")["state_dict"]
    b = ckpt.load_checkpoint(tmp_path / "b" / "last.pt")["state_dict"]
    for k in a:
        assert torch.allclose(a[k], b[k], atol=1e-5), k
    assert full["curve"][-1]["val_reward"] == pytest.approx(resumed["curve"][-1]["val_reward"])


def test_checkpoint_round_trip(tmp_path):
    torch.manual_seed(1)
    model = GripPolicy(ModelConfig(embed_dim=16, heads=2, layers=2, unassigned=True))
    model.eval()
    path = ckpt.save_checkpoint(tmp_path / "m.pt", model, step=7, train_config={"lr": 1e-3})
    blob = ckpt.load_checkpoint(path)
    assert blob["step"] == 7 and blob["train_config"] == {"lr": 1e-3}
    loaded = ckpt.policy_from_checkpoint(blob)
    assert loaded.config == model.config
    batch = collate([uniform(2, 5, seed=0), uniform(3, 8, seed=1)])
    with torch.no_grad():
        assert torch.equal(model(batch), loaded(batch))


def test_cli_registers_train_and_builds_the_config(tmp_path):
    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    register(sub)
    cfg_file = tmp_path / "cfg.json"
    cfg_file.write_text(json.dumps({k: v for k, v in TINY.items() if k != "steps"}))
    args = parser.parse_args(
        [
            "train",
            "--config",
            str(cfg_file),
            "--steps",
            "2",
            "--lr",
            "0.005",
            "--embed-dim",
            "8",
            "--run-dir",
            str(tmp_path / "cli"),
            "--no-progress",
        ]
    )
    cfg = config_from_args(args)
    assert cfg.steps == 2 and cfg.lr == 0.005 and cfg.model.embed_dim == 8 and cfg.batch_size == 4
    assert cfg.reinsert is True
    assert config_from_args(parser.parse_args(["train", "--no-reinsert"])).reinsert is False
    assert args.func(args) == 0
    assert (tmp_path / "cli" / "best.pt").is_file() and (tmp_path / "cli" / "args.json").is_file()


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"samples": 1}, "samples must be >= 2 for the shared baseline, got 1"),
        ({"lr": 0.0}, "lr must be a finite number > 0, got 0.0"),
        ({"min_agents": 4, "max_agents": 3}, "min_agents must be <= max_agents (3), got 4"),
        ({"device": "tpu"}, "device must be 'auto', 'cpu' or 'cuda', got 'tpu'"),
        ({"pruning": "best"}, "pruning must be one of 'intended', 'printed', 'ratio', got 'best'"),
    ],
)
def test_train_config_errors_name_the_field(kwargs, message):
    with pytest.raises(InvalidParameterError) as err:
        TrainConfig(**kwargs)
    assert str(err.value) == message


def test_mssbcr_train_through_the_cli_entry_point(tmp_path, capsys):
    from mssbcr.cli import main

    cfg_file = tmp_path / "cfg.json"
    cfg_file.write_text(json.dumps({k: v for k, v in TINY.items() if k != "steps"}))
    code = main(["train", "--config", str(cfg_file), "--steps", "1", "--run-dir", str(tmp_path / "r"), "--no-progress"])
    assert code == 0
    assert "best validation reward" in capsys.readouterr().out
    assert ckpt.load_checkpoint(tmp_path / "r" / "last.pt")["step"] == 1
