"""GRIP v2's ``feedback`` model: round-based decoding with each agent's committed nodes fed back."""

from __future__ import annotations

import math

import numpy as np
import pytest

import mssbcr
from mssbcr.exceptions import InvalidParameterError
from mssbcr.generators import uniform
from solvers.compose.grip import teacher
from solvers.grip.checkpoint import load_checkpoint, save_checkpoint
from solvers.grip.features import collate
from solvers.grip.imitation import make_labels
from solvers.grip.policy import Geometry, GripPolicy, ModelConfig, _commitment_geometry, decode
from solvers.grip.trainer import (
    TrainConfig,
    commitments,
    imitation_indices,
    imitation_lr_at,
    init_from,
    train,
)
from tests.timing import allowed

torch = pytest.importorskip("torch")

CFG = ModelConfig(embed_dim=16, heads=4, layers=2, unassigned=True, feedback=True, rounds=3)


def _model(**kw) -> GripPolicy:
    torch.manual_seed(0)
    return GripPolicy(ModelConfig(**{**CFG.to_dict(), **kw})).eval()


def test_feedback_needs_the_unassigned_column_and_valid_rounds():
    with pytest.raises(InvalidParameterError, match="unassigned"):
        ModelConfig(feedback=True)
    with pytest.raises(InvalidParameterError, match="rounds"):
        ModelConfig(unassigned=True, feedback=True, rounds=0)
    with pytest.raises(InvalidParameterError, match="rounds"):
        mssbcr.solve(uniform(2, 5, seed=0), "grip", rounds=True)


def test_commitment_geometry_matches_brute_force():
    insts = [uniform(3, 9, seed=1), uniform(2, 5, seed=2)]
    batch = collate(insts)
    geo = Geometry.of(batch)
    c = torch.tensor([[0, -1, 2, 0, -1, 1, 1, -1, 0], [1, -1, 1, 0, -1, -1, -1, -1, -1]])
    c[1, 5:] = -1  # padding
    M = batch.agent_mask.shape[1]
    onehot = torch.nn.functional.one_hot(c + 1, M + 1)[..., 1:].float()
    count = onehot.sum(dim=1)
    m, length = _commitment_geometry(geo, c, onehot, count)
    xy = batch.nodes[..., :2].numpy()
    s, e = batch.agents[..., 2:4].numpy(), batch.agents[..., 4:6].numpy()
    for b, (n, mb) in enumerate(batch.sizes):
        for j in range(mb):
            own = [k for k in range(n) if c[b, k] == j]
            for i in range(n):
                pts = [xy[b, k] for k in own if k != i] + [s[b, j], e[b, j]]
                want = min(float(np.linalg.norm(xy[b, i] - p)) for p in pts)
                assert m[b, i, j].item() == pytest.approx(want, abs=1e-5)
            if own:
                want_len = sum(m[b, i, j].item() for i in own)
            else:
                want_len = float(np.linalg.norm(s[b, j] - e[b, j]))
            assert length[b, j].item() == pytest.approx(want_len, abs=1e-5)


def test_decode_shapes_determinism_and_padding_invariance():
    model = _model()
    insts = [uniform(3, 9, seed=1), uniform(4, 14, seed=2)]
    with torch.inference_mode():
        both = decode(model, collate(insts))
        alone = decode(model, collate(insts[:1]))
        again = decode(model, collate(insts))
        gen = torch.Generator().manual_seed(0)
        samples = decode(model, collate(insts), greedy=False, num_samples=5, generator=gen)
        gen = torch.Generator().manual_seed(0)
        samples2 = decode(model, collate(insts), greedy=False, num_samples=5, generator=gen)
    assert both.shape == (2, 1, 14) and samples.shape == (2, 5, 14)
    assert torch.equal(both, again) and torch.equal(samples, samples2)
    assert torch.equal(both[0, 0, :9], alone[0, 0])  # padding to 14 nodes / 4 agents changes nothing
    assert (both[0, 0, 9:] == -1).all()  # padded nodes are never assigned
    for t, M in ((both, 3), (samples, 3)):
        assert int(t[0].max()) < M and int(t.min()) >= -1


def test_commitments_change_the_other_nodes_scores():
    model = _model()
    batch = collate([uniform(3, 12, seed=4)])
    with torch.inference_mode():
        free = model(batch)
        c = torch.full((1, 12), -1)
        c[0, :6] = 1
        fed = model(batch, c)
    assert free.shape == (1, 12, 4)
    assert not torch.allclose(free[0, 6:], fed[0, 6:])
    assert torch.isfinite(fed[0]).all()
    assert torch.allclose(fed.exp().sum(-1), torch.ones(1, 12), atol=1e-5)


def test_commitments_lr_schedule_and_size_buckets():
    rng = np.random.default_rng(0)
    labels = [np.array([0, 1, -1, 2, 0, 1, 1, 0]), np.array([1, -1, 0])]
    fixed = commitments(labels, 8, rng)
    assert fixed.shape == (2, 8) and (fixed[1, 3:] == -1).all()
    for b, lab in enumerate(labels):
        kept = fixed[b, : lab.shape[0]] >= 0
        assert (fixed[b, : lab.shape[0]][kept] == lab[kept]).all() and not kept[lab < 0].any()
    cfg = TrainConfig(imitation_data=("x",), imitation_steps=100, imitation_lr=1e-3, imitation_lr_final=1e-5)
    assert imitation_lr_at(cfg, 0) == pytest.approx(1e-3)
    assert imitation_lr_at(cfg, 50) == pytest.approx(1e-4)
    assert imitation_lr_at(cfg, 100) == imitation_lr_at(cfg, 500) == pytest.approx(1e-5)
    sizes = np.array([10] * 50 + [200] * 50)
    order = np.argsort(sizes, kind="stable")
    cfg = TrainConfig(batch_size=32, imitation_tokens=800)
    for k in range(20):
        idx = imitation_indices(cfg, sizes, order, np.random.default_rng(k))
        n = sizes[idx]
        assert len(idx) in (32, 4)  # 800 // 10 capped at 32; 800 // 200 = 4
        assert n.max() <= 20 * n.min()
    with pytest.raises(InvalidParameterError, match="imitation_tokens"):
        TrainConfig(imitation_tokens=-1)
    with pytest.raises(InvalidParameterError, match="imitation_lr_final"):
        TrainConfig(imitation_lr_final=math.nan)


def test_init_weights_copies_the_tensors_that_fit(tmp_path):
    faithful = GripPolicy(ModelConfig(embed_dim=16, heads=4, layers=2))
    path = save_checkpoint(tmp_path / "f.pt", faithful)
    model = _model()
    assert init_from(model, str(path), "cpu") == len(faithful.state_dict())
    for k, v in faithful.state_dict().items():
        assert torch.equal(model.state_dict()[k], v)
    other = save_checkpoint(tmp_path / "o.pt", GripPolicy(ModelConfig(embed_dim=8, heads=2, layers=1)))
    with pytest.raises(InvalidParameterError, match="no tensor"):
        init_from(_model(), str(other), "cpu")


def test_feedback_training_fits_labels_and_solves_feasibly(tmp_path):
    out = tmp_path / "labels.jsonl"
    make_labels(out, 8, seed=2, teacher=teacher("insertion", None), sizes=(2, 3, 2, 12), progress=False)
    init = save_checkpoint(tmp_path / "f.pt", GripPolicy(ModelConfig(embed_dim=16, heads=4, layers=2)))
    cfg = TrainConfig(
        steps=30,
        batch_size=8,
        min_agents=2,
        max_agents=3,
        min_nodes_per_agent=2,
        max_nodes=12,
        imitation_data=(str(out),),
        imitation_steps=30,
        imitation_lr=1e-2,
        imitation_lr_final=1e-3,
        imitation_visited_only=True,
        imitation_tokens=48,
        init_weights=str(init),
        val_size=4,
        val_every=10,
        threads=1,
        device="cpu",
        model=CFG,
    )
    res = train(cfg, tmp_path / "run", progress=False)
    losses = [r["loss"] for r in res["curve"][1:]]
    assert all(math.isfinite(v) for v in losses) and losses[-1] < losses[0]
    assert res["curve"][-1]["lr"] == pytest.approx(1e-3, rel=0.1)  # the last step's rate, near the final one
    blob = load_checkpoint(res["last_path"])
    assert blob["model_config"]["feedback"] is True
    inst = uniform(3, 12, seed=9)
    for kw in ({}, {"rounds": 1}, {"samples": 4, "augment": True}):
        r = mssbcr.solve(inst, "grip", checkpoint=res["best_path"], **kw)
        assert r.feasible and r.reward == pytest.approx(r.evaluation.reward)


def test_mixed_commitments_grow_from_the_depots():
    inst = uniform(2, 40, seed=5)
    lab = np.array([k % 2 for k in range(40)])
    # instance 1 of a batch is the "grown" half: per agent, the committed nodes are near its start depot
    near, far = [], []
    for k in range(200):
        fixed = commitments([lab, lab], 40, np.random.default_rng(k), [inst, inst], "mixed")[1]
        for j in (0, 1):
            own = np.flatnonzero(lab == j)
            d = inst.dist[inst.starts[j], inst.num_depots + own]
            kept = fixed[own] == j
            if 0 < kept.sum() < own.size:
                near.append(d[kept].mean())
                far.append(d[~kept].mean())
    assert near and np.mean(near) < 0.8 * np.mean(far)
    with pytest.raises(InvalidParameterError, match="imitation_commit"):
        TrainConfig(imitation_commit="random")


def test_faithful_preset_is_the_paper_configuration():
    from solvers.grip.inference import FAITHFUL_DEFAULTS, GripParams

    p = GripParams.from_kwargs(faithful=True)
    assert p.checkpoint == FAITHFUL_DEFAULTS["checkpoint"] and p.reoptimize is False
    assert GripParams.from_kwargs(faithful=True, reoptimize=True).reoptimize is True  # explicit keywords win
    assert GripParams.from_kwargs().reoptimize is True  # the default pipeline re-optimises tours
    assert (p.pruning, p.polish, p.unassigned_bias) == ("intended", 0, 0.0)  # the paper's pipeline
    v2 = GripParams.from_kwargs()
    assert (v2.pruning, v2.polish, v2.unassigned_bias) == ("ratio", 10, -1.0) and v2.rollout.polish == 10
    assert (v2.exchange, v2.empty_start, v2.rollout.exchange) == (True, True, True)  # Stage V, the empty start
    assert (p.exchange, p.empty_start, p.rollout.exchange) == (False, False, False)
    assert GripParams.from_kwargs(stages="s1s2s3").rollout.exchange is False  # no Stage IV, no Stage V
    for name in ("exchange", "empty_start"):
        with pytest.raises(InvalidParameterError, match=f"{name} must be"):
            GripParams.from_kwargs(**{name: "yes"})
    with pytest.raises(InvalidParameterError, match="unassigned_bias must be a finite number, got nan"):
        GripParams.from_kwargs(unassigned_bias=float("nan"))
    with pytest.raises(InvalidParameterError, match="faithful"):
        GripParams.from_kwargs(faithful="yes")


def test_sampling_the_shipped_feedback_model_honours_the_time_limit():
    import time

    from solvers.grip.checkpoint import load_policy

    if not load_policy(None).config.feedback:
        pytest.skip("the shipped weights are not a feedback model")
    mssbcr.solve(uniform(2, 6, seed=0), "grip", samples=4)  # weights and compilation outside the clock
    inst = uniform(5, 50, seed=1)
    start = time.perf_counter()
    res = mssbcr.solve(inst, "grip", samples=1024, augment=True, time_limit=0.4)
    assert time.perf_counter() - start <= allowed(0.4)
    assert res.stats["evaluated"] >= 1 and res.feasible


def test_round_decoding_log_likelihood_is_the_sum_of_committed_choices():
    """``with_logp``: the same assignments as without, and a log-likelihood that a replay of the rounds
    (each node scored in the round that committed it) reproduces; gradients flow to the head."""
    from solvers.grip.policy import decode_rounds

    model = _model()
    insts = [uniform(3, 10, seed=1), uniform(2, 7, seed=2)]
    batch = collate(insts, 1.0)
    gen = torch.Generator().manual_seed(5)
    with torch.no_grad():
        plain = decode_rounds(model, batch, 3, False, 4, torch.Generator().manual_seed(5))
    assign, logp = decode_rounds(model, batch, 3, False, 4, gen, with_logp=True)
    assert torch.equal(assign, plain) and logp.shape == (2, 4)
    assert bool((logp <= 0).all()) and bool(torch.isfinite(logp).all())
    logp.sum().backward()
    assert any(p.grad is not None and float(p.grad.abs().sum()) > 0 for p in model.feedback_head.parameters())
    # greedy decoding with the log-likelihood gives the greedy assignment
    g, glp = decode_rounds(model, batch, 3, True, 1, None, with_logp=True)
    assert torch.equal(g, decode(model, batch, rounds=3)) and glp.shape == (2, 1)


def test_round_reinforce_fine_tunes_a_feedback_model_on_label_instances(tmp_path):
    out = tmp_path / "labels.jsonl"
    make_labels(out, 8, seed=3, teacher=teacher("insertion", None), sizes=(2, 3, 2, 12), progress=False)
    init = save_checkpoint(tmp_path / "v2.pt", _model())
    common = dict(
        steps=6,
        batch_size=4,
        samples=3,
        lr=1e-3,
        min_agents=2,
        max_agents=3,
        min_nodes_per_agent=2,
        max_nodes=12,
        imitation_data=(str(out),),
        imitation_visited_only=True,
        imitation_tokens=24,
        init_weights=str(init),
        val_size=4,
        val_every=3,
        threads=1,
        device="cpu",
        model=CFG,
        reoptimize=True,
    )
    res = train(TrainConfig(**common, rl_instances="labels", imitation_mix=0.5), tmp_path / "rl", progress=False)
    rows = res["curve"][1:]
    assert len(rows) == 2 and all(math.isfinite(r["loss"]) and r["train_reward"] > 0 for r in rows)
    before = load_checkpoint(init)["state_dict"]
    after = load_checkpoint(res["last_path"])["state_dict"]
    assert any(not torch.equal(before[k], after[k]) for k in before)  # the policy moved
    r = mssbcr.solve(uniform(3, 12, seed=4), "grip", checkpoint=res["last_path"])
    assert r.feasible
    # uniform instances, no imitation term: also runs
    res2 = train(TrainConfig(**{**common, "steps": 2, "val_every": 2}), tmp_path / "rl2", progress=False)
    assert res2["steps"] == 2
    # self-critical baseline (the greedy decoding's reward) with polished rollouts: the policy moves too
    res3 = train(
        TrainConfig(**{**common, "steps": 2, "val_every": 2}, baseline="greedy", polish=5),
        tmp_path / "rl3",
        progress=False,
    )
    after3 = load_checkpoint(res3["last_path"])["state_dict"]
    assert res3["steps"] == 2 and any(not torch.equal(before[k], after3[k]) for k in before)
    assert all(math.isfinite(r["loss"]) for r in res3["curve"][1:])


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"imitation_mix": -1.0}, "imitation_mix must be a finite number >= 0, got -1.0"),
        ({"rl_instances": "cities"}, "rl_instances must be one of 'uniform', 'labels', got 'cities'"),
        ({"rl_instances": "labels"}, "imitation_mix > 0 and rl_instances='labels' need imitation_data"),
        ({"objective": "self_imitation", "model": CFG}, "objective='self_imitation' is for models without"),
        ({"baseline": "critic"}, "baseline must be one of 'shared', 'greedy', got 'critic'"),
        ({"baseline": "greedy", "objective": "self_imitation"}, "baseline='greedy' is for objective='reinforce'"),
        ({"polish": -2}, "polish must be an integer in [0, 100000], got -2"),
    ],
)
def test_policy_gradient_options_are_checked(kwargs, message):
    import re

    with pytest.raises(InvalidParameterError, match=re.escape(message)):
        TrainConfig(**kwargs)


def test_rounds_grow_with_the_instance_unless_given():
    """A feedback model decodes in ``max(its rounds, ceil(N / ROUND_NODES))`` rounds by default."""
    from solvers.grip.policy import ROUND_NODES, default_rounds

    assert default_rounds(12, 50) == 12 and default_rounds(12, 12 * ROUND_NODES) == 12
    assert default_rounds(12, 12 * ROUND_NODES + 1) == 13 and default_rounds(12, 1000) == 50
    model = _model()  # rounds=3: at 70 nodes the default is 4 rounds
    batch = collate([uniform(3, 70, seed=2)], 1.0, [0])
    with torch.inference_mode():
        auto = decode(model, batch)
        assert torch.equal(auto, decode(model, batch, rounds=default_rounds(3, 70)))
        assert default_rounds(3, 70) == 4


def test_sampling_with_a_deadline_starts_with_one_sample_and_stops_in_time():
    import time

    model = _model()
    batch = collate([uniform(3, 60, seed=2)], 1.0, [0])
    gen = torch.Generator().manual_seed(0)
    with torch.inference_mode():
        past = decode(model, batch, greedy=False, num_samples=8, generator=gen, deadline=time.perf_counter() - 1)
        assert past.shape == (1, 0, 60)
        t = time.perf_counter()
        some = decode(model, batch, greedy=False, num_samples=10_000, generator=gen, deadline=t + 0.3)
        assert time.perf_counter() - t < 0.3 + 0.5 and 1 <= some.shape[1] < 10_000
        every = decode(model, batch, greedy=False, num_samples=5, generator=gen, deadline=time.perf_counter() + 60)
        assert every.shape == (1, 5, 60)


def test_incremental_commitment_geometry_equals_the_full_pass(monkeypatch):
    """Within a decoding the per-agent minima are updated with the new commitments only; the decodings (greedy
    and sampled, several instances side by side) are those of a full recomputation every round."""
    import solvers.grip.policy as pol

    model = _model()
    batch = collate([uniform(3, 40, seed=1), uniform(3, 33, seed=4)], 1.0, [0, 3])
    with torch.inference_mode():
        fast = [
            decode(model, batch, rounds=5),
            decode(model, batch, greedy=False, num_samples=3, generator=torch.Generator().manual_seed(1)),
        ]
        full = pol._commitment_geometry

        def always_full(geo, c, onehot, count):
            geo.cache.pop("commitments", None)
            return full(geo, c, onehot, count)

        monkeypatch.setattr(pol, "_commitment_geometry", always_full)
        slow = [
            decode(model, batch, rounds=5),
            decode(model, batch, greedy=False, num_samples=3, generator=torch.Generator().manual_seed(1)),
        ]
    for a, b in zip(fast, slow, strict=True):
        assert torch.equal(a, b)


def test_scoring_only_the_free_nodes_decodes_as_scoring_all(monkeypatch):
    """Each round scores only the uncommitted nodes (``rows``); the decodings equal those of a head that scores
    every node and keeps those rows."""
    import solvers.grip.policy as pol

    model = _model()
    batch = collate([uniform(3, 40, seed=1), uniform(3, 33, seed=4)], 1.0, [0, 3])
    with torch.inference_mode():
        fast = [
            decode(model, batch, rounds=5),
            decode(model, batch, greedy=False, num_samples=3, generator=torch.Generator().manual_seed(1)),
        ]
        forward = pol.FeedbackHead.forward

        def every_node(self, hp, fp, f_null, h, batch, geo, committed, rows=None):
            u = forward(self, hp, fp, f_null, h, batch, geo, committed, None)
            return u if rows is None else u.gather(1, rows[..., None].expand(*rows.shape, u.shape[-1]))

        monkeypatch.setattr(pol.FeedbackHead, "forward", every_node)
        slow = [
            decode(model, batch, rounds=5),
            decode(model, batch, greedy=False, num_samples=3, generator=torch.Generator().manual_seed(1)),
        ]
    for a, b in zip(fast, slow, strict=True):
        assert torch.equal(a, b)


def test_the_unassigned_bias_moves_nodes_between_the_agents_and_stage_iv():
    """A negative bias on the "leave unassigned" logit leaves no more nodes unassigned, a positive one no fewer;
    a huge positive one leaves every node to Stage IV."""
    model = _model()
    batch = collate([uniform(3, 40, seed=1), uniform(3, 33, seed=4)], 1.0, [0, 3])
    with torch.inference_mode():
        left = {
            b: int((decode(model, batch, rounds=4, unassigned_bias=b)[batch.node_mask[:, None, :]] < 0).sum())
            for b in (-50.0, -1.0, 0.0, 1.0, 50.0)
        }
    assert left[-50.0] <= left[-1.0] <= left[0.0] <= left[1.0] <= left[50.0] == 73 and left[-50.0] < left[50.0]
