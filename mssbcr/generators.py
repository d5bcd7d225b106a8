"""Seeded instance generators. Same seed, same instance, on every machine (numpy's PCG64 streams)."""

from __future__ import annotations

import warnings

import numpy as np

from .exceptions import InvalidParameterError
from .instance import Instance, InstanceWarning


def _rng(seed: int) -> np.random.Generator:
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer) or seed < 0:
        raise InvalidParameterError(f"seed must be an integer >= 0, got {seed!r}")
    return np.random.default_rng(int(seed))


def uniform(
    num_agents: int,
    num_nodes: int,
    seed: int = 0,
    *,
    reward_range: tuple[float, float] = (0.0, 1.0),
    budget_range: tuple[float, float] = (0.0, 2.0),
    name: str | None = None,
) -> Instance:
    """The GRIP paper's synthetic distribution.

    M + N points uniform in ``[0, 1]^2``; M of them, chosen at random, are the agents' depots (agent j starts
    and ends at depot j); node rewards ``U[reward_range]``; budgets ``U[budget_range]``. Suspicious-data
    warnings (unreachable nodes are common with small budgets) are silenced.
    """
    for label, v, lo in (("num_agents", num_agents, 1), ("num_nodes", num_nodes, 0)):
        if isinstance(v, bool) or not isinstance(v, int | np.integer) or v < lo:
            raise InvalidParameterError(f"{label} must be an integer >= {lo}, got {v!r}")
    rng = _rng(seed)
    pts = rng.random((num_agents + num_nodes, 2))
    perm = rng.permutation(num_agents + num_nodes)
    depots = pts[perm[:num_agents]]
    nodes = pts[perm[num_agents:]]
    rewards = rng.uniform(reward_range[0], reward_range[1], size=num_nodes)
    budgets = rng.uniform(budget_range[0], budget_range[1], size=num_agents)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", InstanceWarning)
        return Instance(
            depots=depots,
            nodes=nodes,
            rewards=rewards,
            budgets=budgets,
            name=name or f"uniform_M{num_agents}_N{num_nodes}_s{seed}",
        )
