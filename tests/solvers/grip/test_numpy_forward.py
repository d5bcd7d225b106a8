"""The numpy forward (solvers/grip/numpy_forward.py) against the torch policy it replaces at run time: the same
weights, logits to float32 precision, the same greedy assignments and so the same GRIP answers."""

from __future__ import annotations

import pickle
import subprocess
import sys
import zipfile

import numpy as np
import pytest

import mssbcr
from mssbcr.exceptions import FormatError
from mssbcr.generators import uniform
from solvers.grip import inference
from solvers.grip import numpy_forward as nf
from solvers.grip.checkpoint import NUMPY, load_policy

torch = pytest.importorskip("torch")

CHECKPOINTS = [None, "shipped:grip_faithful", "shipped:grip_edge"]


def shared_depot(num_agents: int, num_nodes: int, seed: int) -> mssbcr.Instance:
    """Agents alike (one depot, one budget), as in the TOP sets: the feedback decoding seeds the twins."""
    rng = np.random.default_rng(seed)
    return mssbcr.Instance(
        depots=[[0.5, 0.5]],
        nodes=rng.random((num_nodes, 2)),
        rewards=rng.random(num_nodes),
        budgets=[1.2] * num_agents,
        starts=[0] * num_agents,
        ends=[0] * num_agents,
    )


INSTANCES = {
    "u2x10": uniform(2, 10, seed=4),
    "u3x20": uniform(3, 20, seed=2),
    "u5x50a": uniform(5, 50, seed=0),
    "u5x50b": uniform(5, 50, seed=1),
    "u10x100": uniform(10, 100, seed=3),
    "twins3x40": shared_depot(3, 40, 5),
}


@pytest.mark.parametrize("checkpoint", CHECKPOINTS)
def test_the_reader_gives_torchs_weights_without_torch(checkpoint):
    torch_sd = load_policy(checkpoint, "cpu").state_dict()
    weights = load_policy(checkpoint, NUMPY).weights
    assert weights.keys() == torch_sd.keys()
    for k, v in torch_sd.items():
        assert weights[k].dtype == np.float32 and np.array_equal(weights[k], v.numpy()), k


@pytest.mark.parametrize("checkpoint", CHECKPOINTS)
@pytest.mark.parametrize("name", sorted(INSTANCES))
def test_greedy_assignments_equal_torchs(checkpoint, name):
    inst = INSTANCES[name]
    model, policy = load_policy(checkpoint, "cpu"), load_policy(checkpoint, NUMPY)
    for syms, bias, rounds in (([0], -1.0, None), ([3, 6], 0.0, None), ([0, 5], -1.0, 3)):
        want = inference.greedy_assignments(
            model, [inst] * len(syms), symmetries=syms, rounds=rounds, unassigned_bias=bias
        )
        got = nf.greedy_assignments(policy, [inst] * len(syms), symmetries=syms, rounds=rounds, unassigned_bias=bias)
        for sym, a, b in zip(syms, want, got, strict=True):
            assert b.dtype == np.int64
            if model.config.feedback or name != "twins3x40":
                assert np.array_equal(a, b), (syms, bias, rounds)
            else:  # alike agents tie exactly; torch's vectorised products break ties by rounding noise
                _assert_ties(policy, inst, sym, a, b)


def _assert_ties(policy, inst, sym, a, b):
    """Where two faithful decodings differ, the numpy logits of both choices are equal to float precision."""
    from solvers.grip.features import instance_features

    nodes, agents = instance_features(inst, policy.config.beta, sym)
    u = nf.independent_logits(policy, nodes[None], agents[None])[0]
    M = inst.num_agents
    for i in np.nonzero(a != b)[0]:
        ia, ib = (M if a[i] < 0 else a[i]), (M if b[i] < 0 else b[i])
        assert abs(u[i, ia] - u[i, ib]) <= 1e-5, (i, u[i])


def test_logits_match_torchs_to_float32_precision():
    from solvers.grip.features import collate
    from solvers.grip.policy import Geometry

    inst = INSTANCES["u5x50a"]
    for checkpoint in CHECKPOINTS:
        model, policy = load_policy(checkpoint, "cpu"), load_policy(checkpoint, NUMPY)
        batch = collate([inst], model.config.beta)
        nodes, agents = batch.nodes.numpy(), batch.agents.numpy()
        with torch.inference_mode():
            if model.config.feedback:
                h, f = model.encoder(batch.nodes, batch.agents, batch.node_mask, batch.agent_mask)
                committed = torch.full((1, inst.num_nodes), -1, dtype=torch.long)
                committed[0, :7] = torch.tensor([0, 1, 2, 3, 4, 0, 1])
                want = model.head(batch, Geometry.of(batch), h, f, committed).numpy()
                got = nf._Decoding(policy, nodes, agents).head(committed.numpy())
            else:
                want = model.logits(batch).numpy()
                got = nf.independent_logits(policy, nodes, agents)
        assert got.shape == want.shape and np.allclose(got, want, atol=2e-4, rtol=0), checkpoint


def test_a_wider_fc_and_an_untrained_checkpoint_decode_alike(tmp_path):
    from solvers.grip.checkpoint import save_checkpoint
    from solvers.grip.policy import GripPolicy, ModelConfig

    torch.manual_seed(3)
    for k, cfg in enumerate(
        (
            ModelConfig(embed_dim=16, heads=2, layers=2, ff_hidden=24, unassigned=True),
            ModelConfig(embed_dim=16, heads=4, layers=1, unassigned=True, feedback=True),
        )
    ):
        path = save_checkpoint(tmp_path / f"m{k}.pt", GripPolicy(cfg).eval())
        model, policy = load_policy(str(path), "cpu"), load_policy(str(path), NUMPY)
        for inst in (INSTANCES["u5x50b"], INSTANCES["twins3x40"]):
            want = inference.greedy_assignments(model, [inst], unassigned_bias=-1.0)[0]
            got = nf.greedy_assignments(policy, [inst], unassigned_bias=-1.0)[0]
            if cfg.feedback or inst is not INSTANCES["twins3x40"]:
                assert np.array_equal(got, want), (k, inst.name)
            else:  # alike agents tie exactly; which wins depends on the rounding of torch's thread count
                _assert_ties(policy, inst, 0, want, got)


def test_grip_answers_are_the_torch_paths(monkeypatch):
    inst = INSTANCES["u5x50a"]
    fast = [mssbcr.solve(inst, "grip", **kw) for kw in ({}, {"augment": True}, {"faithful": True})]
    monkeypatch.setattr(nf, "serves", lambda *a: False)  # every decoding through torch
    slow = [mssbcr.solve(inst, "grip", **kw) for kw in ({}, {"augment": True}, {"faithful": True})]
    for a, b in zip(fast, slow, strict=True):
        assert a.solution == b.solution and a.reward == b.reward


def test_which_calls_the_numpy_forward_serves(tmp_path):
    assert nf.serves(None, "cpu", 0) and nf.serves("shipped:grip_edge", "cpu", 0)
    assert not nf.serves(None, "cpu", 4)  # samples: torch's generator
    assert not nf.serves(None, "cuda", 0) and not nf.serves(None, "auto", 0)
    legacy = tmp_path / "legacy.pt"
    legacy.write_bytes(pickle.dumps({"format": "mssbcr-grip/1"}))
    assert not nf.serves(str(legacy), "cpu", 0) and not nf.serves(str(tmp_path / "nowhere.pt"), "cpu", 0)
    assert not nf.serves("shipped:no_such_weights", "cpu", 0)


def test_the_reader_refuses_what_is_not_a_checkpoint(tmp_path):
    empty = tmp_path / "empty.pt"
    with zipfile.ZipFile(empty, "w") as z:
        z.writestr("x/other.txt", "no pickle here")
    with pytest.raises(FormatError, match=r"empty\.pt.*no single data\.pkl"):
        nf.read_checkpoint(empty)
    evil = tmp_path / "evil.pt"
    with zipfile.ZipFile(evil, "w") as z:  # a pickle that would call os.system
        z.writestr("x/data.pkl", b"cos\nsystem\n(S'echo hi'\ntR.")
    with pytest.raises(FormatError, match=r"evil\.pt.*os\.system is not a tensor"):
        nf.read_checkpoint(evil)
    other = tmp_path / "other.pt"
    torch.save({"format": "something-else"}, other)
    with pytest.raises(FormatError, match="must have format 'mssbcr-grip/1', got 'something-else'"):
        nf.read_checkpoint(other)
    with pytest.raises(mssbcr.InvalidParameterError, match="existing file"):
        nf.read_checkpoint(tmp_path / "missing.pt")


def test_a_default_grip_solve_never_imports_torch(tmp_path):
    script = (
        "import sys, mssbcr\n"
        "res = mssbcr.solve(mssbcr.generators.uniform(5, 50, seed=0), 'grip')\n"
        "print(res.feasible, 'torch' in sys.modules)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=600, check=False)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True", "False"]
