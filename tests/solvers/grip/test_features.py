"""Stage I inputs: feature shapes, per-instance normalisation, symmetries, padding."""

from __future__ import annotations

import numpy as np
import pytest

import mssbcr
from mssbcr.generators import uniform
from solvers.grip.features import AGENT_DIM, NODE_DIM, SYMMETRIES, collate, instance_features


def test_shapes_and_unit_square_unchanged():
    inst = uniform(3, 7, seed=0)
    nf, af = instance_features(inst)
    assert nf.shape == (7, NODE_DIM) and af.shape == (3, AGENT_DIM)
    # data in [0,1]^2 with rewards in [0,1]: features are the raw values (the faithful configuration)
    np.testing.assert_allclose(nf[:, :2], inst.nodes, rtol=1e-6)
    np.testing.assert_allclose(nf[:, 2], inst.rewards, rtol=1e-6)
    np.testing.assert_allclose(af[:, 0:2], inst.depots[inst.starts], rtol=1e-6)  # current position
    np.testing.assert_allclose(af[:, 4:6], inst.depots[inst.ends], rtol=1e-6)
    np.testing.assert_allclose(af[:, 6], inst.budgets, rtol=1e-6)


def test_large_coordinates_are_scaled_to_the_unit_box_with_budgets():
    inst = uniform(2, 6, seed=4)
    big = inst.replace(
        depots=inst.depots * 500 + 1000,
        nodes=inst.nodes * 500 + 1000,
        budgets=inst.budgets * 500,
        rewards=inst.rewards * 40,
    )
    nf, af = instance_features(big)
    assert nf[:, :2].min() >= 0 and nf[:, :2].max() <= 1.0 + 1e-6
    assert nf[:, 2].max() == pytest.approx(1.0)  # rewards / max reward
    # the same scale divides coordinates and budgets: budget / extent is invariant
    ext = big.coords.max() - 0.0
    np.testing.assert_allclose(af[:, 6], big.budgets / ext, rtol=1e-5)


def test_symmetries_are_eight_distinct_isometries():
    inst = uniform(2, 6, seed=5)
    base = instance_features(inst)[0][:, :2].astype(np.float64)
    seen = set()
    for s in range(len(SYMMETRIES)):
        xy = instance_features(inst, symmetry=s)[0][:, :2].astype(np.float64)
        d0 = np.linalg.norm(base[:, None] - base[None], axis=-1)
        d1 = np.linalg.norm(xy[:, None] - xy[None], axis=-1)
        np.testing.assert_allclose(d0, d1, atol=1e-5)
        seen.add(tuple(np.round(xy.ravel(), 5)))
    assert len(SYMMETRIES) == 8 and len(seen) == 8


def test_collate_pads_and_masks(mixed_instances):
    b = collate(mixed_instances)
    assert tuple(b.nodes.shape) == (3, 9, NODE_DIM) and tuple(b.agents.shape) == (3, 4, AGENT_DIM)
    assert b.node_mask.sum(dim=1).tolist() == [5, 9, 7]
    assert b.agent_mask.sum(dim=1).tolist() == [2, 4, 3]
    assert float(b.nodes[0, 5:].abs().sum()) == 0.0
    assert b.sizes == ((5, 2), (9, 4), (7, 3))


def test_instance_without_nodes():
    inst = mssbcr.Instance(depots=np.zeros((1, 2)), nodes=np.zeros((0, 2)), rewards=[], budgets=[1.0])
    b = collate([inst])
    assert tuple(b.nodes.shape) == (1, 1, NODE_DIM) and not bool(b.node_mask.any())
