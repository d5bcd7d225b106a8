"""Warm-ups: after a method's warm-up, solving compiles (or loads from numba's cache) nothing more, so no
compilation is charged to a time limit; the numba cache falls back to per-process compilation."""

from __future__ import annotations

import pytest

from tests.solvers.heuristics.warmup_probe import compiled_while_solving


def test_heuristics_compile_nothing_after_their_warm_up():
    runs = [
        ("insertion", {}),
        ("insertion", {"ratio": "reward", "improve": False}),
        ("greedy", {}),
        ("el", {}),
        ("el", {"variant": "pomc"}),
        ("refine", {}),
    ]
    assert compiled_while_solving(runs) == {}


def test_njit_cached_falls_back_where_no_cache_can_be_kept():
    from solvers.routing.kernel import njit_cached

    ns: dict = {}
    exec(compile("def f(x):\n    return x + 1\n", "<generated>", "exec"), ns)  # no source file: no cache
    with pytest.raises(RuntimeError, match="cannot cache function"):
        from numba import njit

        njit(cache=True)(ns["f"])
    assert njit_cached(ns["f"])(1) == 2
