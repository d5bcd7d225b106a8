"""GRIP's warm-up (torch, the shipped weights, the compiled rollouts) leaves nothing to compile in a solve."""

from __future__ import annotations

import pytest

from tests.solvers.heuristics.warmup_probe import compiled_while_solving

pytest.importorskip("torch")


def test_grip_compiles_nothing_after_its_warm_up():
    runs = [("grip", {}), ("grip", {"samples": 4, "rescore": 2, "augment": True, "refine_top": 1})]
    assert compiled_while_solving(runs) == {}


def test_grip_first_call_loads_the_weights_before_the_clock(monkeypatch):
    import mssbcr
    from mssbcr import registry
    from solvers.grip import checkpoint, inference

    monkeypatch.setattr(registry, "_WARMED", {})  # as in a fresh process
    checkpoint.clear_cache()
    loaded_at_entry = []  # were the weights in memory when the backend (and so the clock) started?
    real_run = inference.run

    def spy(instance, **kwargs):
        loaded_at_entry.append(bool(checkpoint._CACHE))
        return real_run(instance, **kwargs)

    monkeypatch.setattr(inference, "run", spy)
    res = mssbcr.solve(mssbcr.generators.uniform(3, 12, seed=0), "grip", time_limit=2.0)
    assert res.feasible and res.stats["warmup_s"] > 0
    assert loaded_at_entry[-1] is True  # the solve's own call found the weights loaded by the warm-up
    again = mssbcr.solve(mssbcr.generators.uniform(3, 12, seed=1), "grip", time_limit=2.0)
    assert "warmup_s" not in again.stats
