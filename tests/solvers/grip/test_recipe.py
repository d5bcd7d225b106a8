"""The reproduction recipe's commands are valid label and training configurations."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from solvers.grip import recipe
from solvers.grip.cli import config_from_args, register
from solvers.grip.imitation import KINDS, build_parser, draw_sizes

pytest.importorskip("torch")


def _train_config(args: list[str]):
    top = argparse.ArgumentParser()
    register(top.add_subparsers())
    return config_from_args(top.parse_args(["train", *args]))


def test_label_commands_parse_and_their_size_ranges_are_drawable():
    import numpy as np

    for row in recipe.LABELS:
        cmd = recipe._label_cmd(Path("x"), row)
        a = build_parser().parse_args(cmd[3:])
        assert a.kind in KINDS and a.count == row[2] and tuple(a.sizes) == row[4]
        M, N, _ = draw_sizes(np.random.default_rng(0), *a.sizes)
        assert a.sizes[0] <= M <= a.sizes[1] and a.sizes[2] * M <= N <= a.sizes[3]


def test_training_steps_are_valid_configs():
    faithful = _train_config([*recipe.FAITHFUL, "--imitation-data", "a", "b"])
    assert not faithful.model.feedback and faithful.imitation_lr_final == 3e-5
    v2 = _train_config([*recipe.V2, "--imitation-data", "a", "--init-weights", "f.pt"])
    assert v2.model.feedback and v2.model.unassigned and v2.imitation_tokens == 3200
    assert v2.imitation_steps == v2.steps and v2.init_weights == "f.pt" and v2.imitation_commit == "mixed"


def test_the_fine_tuning_step_is_round_based_reinforce_from_the_supervised_v2():
    rl = _train_config([*recipe.RL, "--imitation-data", "a", "--init-weights", "v2.pt"])
    assert rl.model.feedback and rl.model.rounds == 12 and rl.imitation_steps == 0 and rl.objective == "reinforce"
    assert rl.rl_instances == "labels" and rl.imitation_mix == 0.5 and rl.reoptimize and rl.init_weights == "v2.pt"
