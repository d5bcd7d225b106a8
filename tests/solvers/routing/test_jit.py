"""The kernels' two tiers (solvers.routing.jit): small first calls in plain Python, the rest compiled."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from solvers.routing import jit

ROOT = Path(__file__).resolve().parents[3]

_PROBE = """
import json, sys
import mssbcr
from mssbcr.generators import uniform
from solvers.routing import jit
out = {}
for method in sys.argv[1:]:
    res = mssbcr.solve(uniform(5, 50, seed=3), method)
    out[method] = [res.reward, [list(t) for t in res.solution.tours], res.stats.get("warmup_s", 0.0)]
out["numba"] = "numba" in sys.modules
out["compiled"] = jit.compiled()
big = mssbcr.solve(uniform(5, 120, seed=3), "insertion")  # above MAX_NODES: the process compiles
out["big_compiled"] = jit.compiled() and "numba" in sys.modules
print(json.dumps(out))
"""


def _probe(env_extra: dict[str, str], *methods: str) -> dict:
    env = {**os.environ, **env_extra}
    proc = subprocess.run(
        [sys.executable, "-c", _PROBE, *methods], capture_output=True, text=True, cwd=ROOT, env=env, timeout=900
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_small_first_call_runs_interpreted_with_the_compiled_answers():
    methods = ("insertion", "grip", "greedy")
    light = _probe({}, *methods)
    assert not light["numba"] and not light["compiled"]  # numba not even imported for the small calls
    assert light["big_compiled"]
    full = _probe({jit.ENV_VAR: "always"}, *methods)
    for m in methods:
        assert light[m][:2] == full[m][:2], m  # the same reward and tours as the compiled kernels
        # nothing compiled before the light call: no warm-up, or only GRIP's weights (numpy, well under 1 s)
        assert light[m][2] == 0.0 if m != "grip" else light[m][2] < 1.0


def test_a_kernel_is_its_python_function_while_interpreted(monkeypatch):
    monkeypatch.setattr(jit, "_STATE", {"compiled": False, "interpreted": True, "since": None})

    def add(a, b):
        return a + b

    k = jit.Kernel(add)
    assert k(2, 3) == 5 and k.signatures == [] and k.__name__ == "add" and k.py_func is add
    assert "Kernel" in repr(k)


def test_a_large_argument_or_no_decision_compiles(monkeypatch):
    state = {"compiled": False, "interpreted": True, "since": None}
    monkeypatch.setattr(jit, "_STATE", state)
    switched = []
    monkeypatch.setattr(jit, "compile_all", lambda: (switched.append(True), state.update(compiled=True)))

    def total(a):
        return a.sum()

    k = jit.Kernel(total)
    assert k(np.ones(10)) == 10.0 and not switched  # small: interpreted
    assert k(np.ones(jit.MAX_ELEMENTS + 1)) == jit.MAX_ELEMENTS + 1 and switched  # large: compiled
    assert k.signatures  # numba compiled it


def test_the_decision_follows_size_budget_and_environment(monkeypatch):
    class Inst:
        def __init__(self, n):
            self.num_nodes = n

    switched = []
    state = {"compiled": False, "interpreted": False, "since": None}
    monkeypatch.setattr(jit, "_STATE", state)
    monkeypatch.setattr(jit, "compile_all", lambda: switched.append(True))
    monkeypatch.delenv(jit.ENV_VAR, raising=False)
    assert jit.interpret({}, Inst(50)) and state["interpreted"] and not switched
    assert not jit.interpret({}, Inst(jit.MAX_NODES + 1)) and switched  # large: the process compiles
    state.update(compiled=False, since=-1e9)  # the CPU budget spent
    assert not jit.interpret({}, Inst(10))
    state.update(since=None)
    monkeypatch.setenv(jit.ENV_VAR, "always")
    assert not jit.interpret({}, Inst(10))
