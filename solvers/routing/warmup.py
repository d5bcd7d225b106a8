"""The tiny instance every warm-up runs on, shared by all backend families (``MethodSpec.warmup``)."""

from __future__ import annotations

from functools import cache

from mssbcr import Instance


@cache
def tiny_instance() -> Instance:
    """Two agents (own depots, one with start != end) and seven nodes, every move of the searches reachable."""
    return Instance(
        depots=[[0.0, 0.0], [1.0, 1.0], [0.0, 1.0]],
        nodes=[[0.2, 0.1], [0.4, 0.3], [0.8, 0.9], [0.5, 0.5], [0.9, 0.6], [0.1, 0.7], [0.6, 0.2]],
        rewards=[1.0, 2.0, 3.0, 1.5, 2.5, 0.5, 1.0],
        budgets=[1.6, 1.4],
        starts=[0, 1],
        ends=[0, 2],
        name="warmup",
    )
