"""Warm-ups that take the call's parameters and instance compile only what that call reaches (issue #24:
the first ``mssbcr solve`` of a ⟨5,50⟩ instance paid for every kernel any option could reach)."""

from __future__ import annotations

import sys
import types

import pytest

import mssbcr
from mssbcr import registry


@pytest.fixture
def warm_module(monkeypatch):
    mod = types.ModuleType("_mssbcr_test_warm_params")
    mod.calls = []

    def warm(params=None, instance=None):
        mod.calls.append(None if params is None else (dict(params), getattr(instance, "name", None)))

    mod.warm = warm
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    monkeypatch.setattr(registry, "_WARMED", {})
    return mod


def test_a_warm_up_for_the_calls_params_runs_once_per_params_and_a_full_one_covers_all(warm_module):
    spec = registry.MethodSpec(name="w", target="x:y", description="", warmup=f"{warm_module.__name__}:warm")
    inst = mssbcr.generators.uniform(2, 5, seed=0)
    assert spec.warm_up({"a": 1}, inst) is not None
    assert spec.warm_up({"a": 1}, inst) is None  # the same call again: nothing to do
    assert spec.warm_up({"a": 2}, inst) is not None  # other parameters may reach other kernels
    assert warm_module.calls == [({"a": 1}, inst.name), ({"a": 2}, inst.name)]
    assert spec.warm_up() is not None and warm_module.calls[-1] is None  # everything
    assert spec.warm_up({"a": 3}, inst) is None and len(warm_module.calls) == 3  # covered by it


def test_a_warm_up_without_parameters_is_called_as_before(monkeypatch):
    calls = []
    monkeypatch.setattr(registry, "_WARMED", {})
    spec = registry.MethodSpec(name="w0", target="x:y", description="", warmup=lambda: calls.append(1))
    assert spec.warm_up({"a": 1}, None) is not None and spec.warm_up({"a": 2}, None) is None
    assert calls == [1]


def test_insertions_warm_up_takes_only_the_search_the_call_takes(monkeypatch):
    from solvers.heuristics import insertion, warmup

    seen = []
    monkeypatch.setattr(insertion, "run", lambda inst, **kw: seen.append(kw.get("granular")))
    dense = mssbcr.generators.uniform(5, 50, seed=0)
    warmup.insertion({}, dense)
    warmup.insertion({"ratio": "reward"}, dense)
    warmup.insertion({"granular": True}, dense)
    assert seen == [False, False, True]
    seen.clear()
    warmup.insertion()  # no call: both searches
    assert seen == [None, True]
    seen.clear()
    warmup.insertion({"ratio": "no such ratio"}, dense)  # the call itself reports bad parameters
    assert seen == []


def test_grips_warm_up_runs_the_core_with_the_calls_params_cut(monkeypatch):
    from solvers.grip import inference, warmup

    seen = []
    monkeypatch.setattr(inference, "run", lambda inst, **kw: seen.append(kw))
    monkeypatch.setattr(warmup, "_WARMED", set())
    warmup.grip({"augment": True}, None)
    warmup.grip({"samples": 1024, "refine_top": 3}, None)  # counts cut to what reaches the same code
    warmup.grip({"samples": 64, "refine_top": 2}, None)  # the same cut: already warm
    assert seen == [
        {"time_limit": None, "seed": 0, "augment": True},
        {"time_limit": None, "seed": 0, "samples": 2, "refine_top": 1},
    ]


def test_the_grip_pipelines_warm_up_adds_refine_only_when_the_call_refines(monkeypatch):
    from solvers.compose import grip as pipeline
    from solvers.grip import warmup

    cores, refines = [], []
    monkeypatch.setattr(warmup, "grip", lambda params, instance: cores.append(dict(params)))
    refine = registry.get("refine")
    monkeypatch.setattr(
        registry,
        "get",
        lambda name: types.SimpleNamespace(warm_up=lambda: refines.append(name)) if name == "refine" else refine,
    )
    pipeline.warm_up({}, None)
    pipeline.warm_up({"refine_top": 2}, None)
    assert cores == [{}, {"refine_top": 2}] and refines == ["refine"]
