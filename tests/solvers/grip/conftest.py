"""Shared tiny data and a tiny untrained checkpoint for the GRIP tests."""

from __future__ import annotations

import numpy as np
import pytest

import mssbcr
from mssbcr.generators import uniform

torch = pytest.importorskip("torch")


@pytest.fixture
def mixed_instances() -> list[mssbcr.Instance]:
    """Three instances with different M and N (for padding tests)."""
    return [uniform(2, 5, seed=1), uniform(4, 9, seed=2), uniform(3, 7, seed=3)]


@pytest.fixture
def line_two_nodes() -> mssbcr.Instance:
    """One agent at 0 on a line; node 0 at x=0.1 (reward 1), node 1 at x=1.0 (reward 0.2); budget 0.5.

    The tour through both is 2.0 long: pruning must remove one node. The intended score removes the far,
    low-reward node 1 (saves 1.8 of length, costs 0.2 reward); the printed score removes node 0.
    """
    return mssbcr.Instance(
        depots=np.array([[0.0, 0.0]]),
        nodes=np.array([[0.1, 0.0], [1.0, 0.0]]),
        rewards=np.array([1.0, 0.2]),
        budgets=np.array([0.5]),
    )


@pytest.fixture(scope="session")
def tiny_checkpoint(tmp_path_factory) -> str:
    """An untrained tiny policy saved as a checkpoint (d=16, one layer)."""
    from solvers.grip.checkpoint import save_checkpoint
    from solvers.grip.policy import GripPolicy, ModelConfig

    torch.manual_seed(0)
    model = GripPolicy(ModelConfig(embed_dim=16, heads=2, layers=1))
    model.eval()
    path = tmp_path_factory.mktemp("grip") / "tiny.pt"
    save_checkpoint(path, model, step=0, train_config={"note": "untrained test policy"})
    return str(path)
