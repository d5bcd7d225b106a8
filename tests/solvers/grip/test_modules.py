"""Encoder and policy: shapes, masks, and that padding cannot change any valid output."""

from __future__ import annotations

import pytest

from mssbcr.exceptions import InvalidParameterError
from solvers.grip.encoder import MaskedBatchNorm, MultiHeadAttention
from solvers.grip.features import collate
from solvers.grip.policy import GripPolicy, ModelConfig, assignments_from

torch = pytest.importorskip("torch")

CFG = ModelConfig(embed_dim=16, heads=4, layers=2)


def _model(**kw) -> GripPolicy:
    torch.manual_seed(0)
    return GripPolicy(ModelConfig(**{**CFG.to_dict(), **kw}))


def test_attention_ignores_masked_keys():
    torch.manual_seed(0)
    att = MultiHeadAttention(8, 2)
    q, kv = torch.randn(1, 3, 8), torch.randn(1, 5, 8)
    mask = torch.tensor([[True, True, True, False, False]])
    out = att(q, kv, mask)
    kv2 = kv.clone()
    kv2[:, 3:] = 1e3
    assert torch.allclose(out, att(q, kv2, mask), atol=1e-6)
    assert torch.allclose(out, att(q, kv[:, :3], mask[:, :3]), atol=1e-6)
    none = att(q, kv, torch.zeros(1, 5, dtype=torch.bool))
    assert torch.equal(none, torch.zeros_like(none))


def test_masked_batchnorm_uses_valid_entries_only():
    bn = MaskedBatchNorm(4)
    bn.train()
    x = torch.randn(2, 6, 4)
    mask = torch.tensor([[True] * 6, [True] * 3 + [False] * 3])
    y = bn(x, mask).detach()
    valid = y[mask]
    assert torch.allclose(valid.mean(0), torch.zeros(4), atol=1e-5)
    assert torch.allclose(valid.var(0, unbiased=False), torch.ones(4), atol=1e-3)
    assert float(y[1, 3:].abs().sum()) == 0.0
    x2 = x.clone()
    x2[1, 3:] = 1e4
    assert torch.allclose(bn(x2, mask).detach()[mask], valid, atol=1e-5)


@pytest.mark.parametrize("unassigned, edge_bias", [(False, False), (True, False), (False, True), (True, True)])
def test_policy_shapes_and_distribution(mixed_instances, unassigned, edge_bias):
    model = _model(unassigned=unassigned, edge_bias=edge_bias)
    model.eval()
    batch = collate(mixed_instances)
    with torch.no_grad():
        logp = model(batch)
    A = 4 + int(unassigned)
    assert tuple(logp.shape) == (3, 9, A)
    p = logp.exp()
    for b, (n, m) in enumerate(batch.sizes):
        assert torch.allclose(p[b, :n].sum(-1), torch.ones(n), atol=1e-5)
        assert float(p[b, :n, m:4].sum()) == 0.0  # padded agents get probability 0
    assert torch.isfinite(logp[batch.node_mask][..., :1]).all()


@pytest.mark.parametrize("edge_bias", [False, True])
@pytest.mark.parametrize("training", [False, True])
def test_padded_entries_cannot_change_valid_outputs(mixed_instances, training, edge_bias):
    model = _model(edge_bias=edge_bias)
    model.train(training)
    batch = collate(mixed_instances)
    out = model(batch)
    # garbage in every padded slot (nodes and agents)
    nodes, agents = batch.nodes.clone(), batch.agents.clone()
    nodes[~batch.node_mask] = 77.0
    agents[~batch.agent_mask] = -55.0
    out2 = model(type(batch)(nodes, batch.node_mask, agents, batch.agent_mask, batch.sizes))
    for b, (n, m) in enumerate(batch.sizes):
        assert torch.allclose(out[b, :n, :m], out2[b, :n, :m], atol=1e-5)


def test_eval_output_is_independent_of_batch_companions(mixed_instances):
    model = _model()
    model.eval()
    together = model(collate(mixed_instances))
    alone = model(collate(mixed_instances[:1]))
    n, m = 5, 2
    assert torch.allclose(together[0, :n, :m], alone[0, :n, :m], atol=1e-5)


def test_assignments_greedy_and_sampled(mixed_instances):
    model = _model()
    model.eval()
    batch = collate(mixed_instances)
    logp = model(batch)
    g, lg = assignments_from(logp, batch, 1, True, None)
    assert tuple(g.shape) == (3, 1, 9) and tuple(lg.shape) == (3, 1)
    gen = torch.Generator().manual_seed(3)
    s, ls = assignments_from(logp, batch, 6, False, gen)
    assert tuple(s.shape) == (3, 6, 9) and tuple(ls.shape) == (3, 6)
    for b, (n, m) in enumerate(batch.sizes):
        assert bool((s[b, :, n:] == -1).all())
        assert int(s[b, :, :n].min()) >= 0 and int(s[b, :, :n].max()) < m
    # the greedy draw has the highest likelihood any assignment can have
    assert bool((lg >= ls - 1e-5).all())
    s2, _ = assignments_from(logp, batch, 6, False, torch.Generator().manual_seed(3))
    assert torch.equal(s, s2)


def test_unassigned_column_decodes_to_minus_one(mixed_instances):
    model = _model(unassigned=True)
    model.eval()
    batch = collate(mixed_instances)
    logp = model(batch).clone()
    logp[..., -1] = 0.0  # force "leave unassigned"
    logp[..., :-1] = -50.0
    g, _ = assignments_from(logp, batch, 1, True, None)
    assert int(g.max()) == -1


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"embed_dim": 10, "heads": 4}, "embed_dim must be divisible by heads (4), got 10"),
        ({"layers": 0}, "layers must be an integer >= 1, got 0"),
        ({"c1": -1.0}, "c1 must be a finite number > 0, got -1.0"),
        ({"ff_hidden": -2}, "ff_hidden must be an integer >= 0, got -2"),
        ({"edge_bias": 1}, "edge_bias must be True or False, got 1"),
    ],
)
def test_model_config_errors_name_the_field(kwargs, message):
    with pytest.raises(InvalidParameterError, match=message.replace("(", r"\(").replace(")", r"\)")):
        ModelConfig(**kwargs)


def test_edge_features_are_budget_scaled_distances():
    from mssbcr.generators import uniform
    from solvers.grip.policy import edge_features

    inst = uniform(3, 6, seed=5)
    batch = collate([inst])
    z = edge_features(batch)[0]  # (N, M, 4)
    assert tuple(z.shape) == (6, 3, 4)
    D = inst.num_depots
    for i in range(6):
        for j in range(3):
            b = max(float(inst.budgets[j]), 0.01)
            ds = float(inst.dist[inst.starts[j], D + i])
            de = float(inst.dist[D + i, inst.ends[j]])
            expect = [min(ds / b, 10), min(de / b, 10), min((ds + de) / b, 10), b]
            assert z[i, j].tolist() == pytest.approx(expect, rel=1e-5)
