"""Imitation warm start: teacher labels, the label file, and supervised steps in the trainer."""

from __future__ import annotations

import gzip
import json
import math

import numpy as np
import pytest
from test_training import TINY  # the tiny training configuration (same folder)

import mssbcr
from mssbcr.exceptions import InvalidParameterError
from mssbcr.generators import uniform
from mssbcr.solution import Solution
from solvers.compose.grip import teacher
from solvers.grip.imitation import load_labels, make_labels, teacher_assignment
from solvers.grip.policy import ModelConfig
from solvers.grip.trainer import TrainConfig, train

torch = pytest.importorskip("torch")

SIZES = (2, 3, 3, 16)  # TINY's training distribution: M in [2, 3], N in [3M, 16]


def test_teacher_assignment_rules():
    inst = uniform(3, 12, seed=4)
    sol = Solution([[0, 1], [2], []])
    a = teacher_assignment(inst, sol, "unassigned")
    assert a[:3].tolist() == [0, 0, 1] and (a[3:] == -1).all()
    b = teacher_assignment(inst, sol, "nearest_start")
    assert b[:3].tolist() == [0, 0, 1]
    D = inst.num_depots
    d = inst.dist[np.asarray(inst.starts)][:, D + 3 :]
    assert b[3:].tolist() == d.argmin(axis=0).tolist()
    c = teacher_assignment(inst, sol, "nearest_tour")
    assert c[:3].tolist() == [0, 0, 1] and (c >= 0).all()
    with pytest.raises(InvalidParameterError, match="rule"):
        teacher_assignment(inst, sol, "closest")


def test_label_file_round_trip_and_resume(tmp_path):
    out = tmp_path / "labels.jsonl"
    make_labels(out, 3, seed=1, teacher=teacher("insertion", None), sizes=SIZES, progress=False)
    make_labels(out, 5, seed=1, teacher=teacher("insertion", None), sizes=SIZES, progress=False)
    once = tmp_path / "once.jsonl"
    make_labels(once, 5, seed=1, teacher=teacher("insertion", None), sizes=SIZES, progress=False)
    assert out.read_text() == once.read_text()
    insts, labels, rewards = load_labels([out])
    assert len(insts) == 5
    for inst, lab, r in zip(insts, labels, rewards, strict=True):
        assert lab.shape == (inst.num_nodes,) and (lab >= 0).all() and lab.max() < inst.num_agents
        assert r == pytest.approx(mssbcr.solve(inst, "insertion").evaluation.reward)
    gz = tmp_path / "labels.jsonl.gz"
    gz.write_bytes(gzip.compress(out.read_bytes()))
    insts_gz, labels_gz, _ = load_labels([gz])
    assert [i.name for i in insts_gz] == [i.name for i in insts]
    assert all((a == b).all() for a, b in zip(labels_gz, labels, strict=True))
    # a truncated last line (interrupted run) is dropped and rewritten
    out.write_text(out.read_text()[:-10])
    make_labels(out, 5, seed=1, teacher=teacher("insertion", None), sizes=SIZES, progress=False)
    assert out.read_text() == once.read_text()


def test_load_labels_names_bad_rows(tmp_path):
    bad = tmp_path / "bad.jsonl"
    bad.write_text(json.dumps({"M": 2, "N": 3, "seed": 0, "assign": [0, 1, 5]}) + "\n")
    with pytest.raises(InvalidParameterError, match="line 1"):
        load_labels([bad])
    bad.write_text("not json\n")
    with pytest.raises(InvalidParameterError, match="line 1"):
        load_labels([bad])
    with pytest.raises(InvalidParameterError, match="does not exist"):
        load_labels([tmp_path / "missing.jsonl"])
    bad.write_bytes(b"\xff\xfe\x00garbage")
    with pytest.raises(InvalidParameterError, match="not a UTF-8 label file"):
        load_labels([bad])
    bad.write_text("[" * 100000 + "]" * 100000 + "\n")
    with pytest.raises(InvalidParameterError, match="line 1 is nested too deeply"):
        load_labels([bad])
    gz = tmp_path / "bad.jsonl.gz"
    gz.write_bytes(b"not gzip at all")
    with pytest.raises(InvalidParameterError, match="not a UTF-8 label file"):
        load_labels([gz])


def test_imitation_steps_fit_the_labels(tmp_path):
    out = tmp_path / "labels.jsonl"
    make_labels(out, 8, seed=2, teacher=teacher("insertion", None), sizes=SIZES, progress=False)
    cfg = TrainConfig(
        **{
            **TINY,
            "steps": 40,
            "batch_size": 8,
            "imitation_lr": 1e-2,
            "imitation_data": (str(out),),
            "imitation_steps": 36,
            "val_size": 4,
            "val_every": 4,
        }
    )
    res = train(cfg, tmp_path / "run", progress=False)
    rows = res["curve"]
    losses = [r["loss"] for r in rows[1:]]
    assert all(math.isfinite(v) for v in losses)
    assert losses[8] < 0.7 * losses[0]  # the supervised phase fits the teacher's partitions
    assert rows[1]["lr"] == 1e-2 and math.isnan(rows[1]["train_reward"])
    assert math.isfinite(rows[-1]["train_reward"])  # the REINFORCE phase ran
    args = json.loads((tmp_path / "run" / "args.json").read_text())
    assert args["imitation_data"] == [str(out)] and args["imitation_steps"] == 36


def test_imitation_config_errors():
    with pytest.raises(InvalidParameterError, match="imitation_data"):
        TrainConfig(imitation_steps=5)
    with pytest.raises(InvalidParameterError, match="imitation_data"):
        TrainConfig(imitation_data="labels.jsonl")
    with pytest.raises(InvalidParameterError, match="imitation_lr"):
        TrainConfig(imitation_lr=0.0)


def test_self_imitation_objective_trains_and_moves_validation(tmp_path):
    model = ModelConfig(embed_dim=16, heads=2, layers=1, edge_bias=True).to_dict()
    cfg = TrainConfig(**{**TINY, "samples": 6, "objective": "self_imitation", "model": model})
    res = train(cfg, tmp_path / "run", progress=False)
    rows = res["curve"]
    # the loss is the per-node NLL of the best candidate: positive and finite
    assert all(math.isfinite(r["loss"]) and r["loss"] > 0 for r in rows[1:])
    assert len({round(r["val_reward"], 9) for r in rows}) > 1
    with pytest.raises(InvalidParameterError, match="objective"):
        TrainConfig(objective="ppo")


def test_visited_only_labels(tmp_path):
    out = tmp_path / "labels.jsonl"
    # a tight budget so that the teacher leaves nodes out
    make_labels(out, 6, seed=3, teacher=teacher("insertion", None), sizes=SIZES, progress=False)
    insts, full, _ = load_labels([out])
    _, vis_only, _ = load_labels([out], visited_only=True)
    left_out = 0
    for inst, a, v in zip(insts, full, vis_only, strict=True):
        sol = mssbcr.solve(inst, "insertion").solution
        visited = np.zeros(inst.num_nodes, dtype=bool)
        for tour in sol.tours:
            visited[list(tour)] = True
        assert (v[visited] == a[visited]).all() and (v[~visited] == -1).all()
        left_out += int((~visited).sum())
    assert left_out > 0
    old = tmp_path / "old.jsonl"
    old.write_text(json.dumps({"M": 2, "N": 3, "seed": 0, "assign": [0, 1, 1]}) + "\n")
    assert len(load_labels([old])[0]) == 1
    with pytest.raises(InvalidParameterError, match="no 'visited' field"):
        load_labels([old], visited_only=True)
