"""One conformance suite over every registered backend (cvxpy's solver_test_helpers in spirit).

For every method: feasible and checker-consistent on every tiny fixture (solve() itself refuses anything
else), never above the exact optimum, deterministic for a seed where the method is not wall-clock bound,
and the time limit honoured. A method whose extra is missing is skipped with its reason.
"""

from __future__ import annotations

import importlib.util
import json
import time
from pathlib import Path

import pytest

import mssbcr
from mssbcr import Status, registry
from mssbcr.generators import uniform
from tests.timing import allowed

#: Every backend registered through an entry point: a new one is in every test below from its first day.
SHIPPED = tuple(name for name in registry.all_specs() if name not in registry.manual_specs())
#: The backends this repository ships; each must be registered (a lost entry point fails, it is not skipped).
EXPECTED = (
    "insertion",
    "city",
    "greedy",
    "el",
    "refine",
    "ortools",
    "pyvrp",
    "cpsat",
    "milp",
    "bnp",
    "bruteforce",
    "grip",
)

#: Per-method settings that keep the suite fast on tiny instances.
FAST = {
    "el": {"time_limit": 2.0},
    "ortools": {"time_limit": 1.0},
    "pyvrp": {"time_limit": 1.0},
    "cpsat": {"time_limit": 20.0},
    "milp": {"time_limit": 20.0},
    "bnp": {"time_limit": 20.0},
}


#: The tiny fixtures, named files in tests/data (tests/data/make_conformance_fixtures.py wrote them), with their
#: optima from bruteforce stored beside them (ConformanceOptima.json); test_stored_optima_are_bruteforce_optima
#: re-derives every stored value, so it cannot rot silently.
_DATA = Path(__file__).resolve().parents[1] / "data"
_STORED = json.loads((_DATA / "ConformanceOptima.json").read_text())["optima"]


FIXTURES = {file.removesuffix(".json"): mssbcr.read_instance(_DATA / file) for file in _STORED}


def _spec_or_skip(name: str) -> registry.MethodSpec:
    spec = registry.get(name)
    missing = spec.missing()
    if missing:
        pytest.skip(f"{name} needs {', '.join(missing)} (pip install 'mssbcr[{spec.extra}]')")
    return spec


def _solve(name: str, inst: mssbcr.Instance, seed: int = 0, **extra) -> mssbcr.Result:
    kwargs = {**FAST.get(name, {}), **extra}
    return mssbcr.solve(inst, name, seed=seed, **kwargs)


def _optimum(key: str) -> float:
    return _STORED[f"{key}.json"]


def test_stored_optima_are_bruteforce_optima():
    assert len(FIXTURES) == 7
    for key, inst in FIXTURES.items():
        res = mssbcr.solve(inst, "bruteforce")
        assert res.status is Status.OPTIMAL
        assert res.reward == pytest.approx(_optimum(key), rel=1e-12, abs=1e-12), key


def test_fixture_files_are_what_their_script_writes():
    spec = importlib.util.spec_from_file_location("make_conformance_fixtures", _DATA / "make_conformance_fixtures.py")
    script = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(script)
    built = script.fixtures()
    assert sorted(built) == sorted(_STORED)
    for file, inst in built.items():
        assert inst == FIXTURES[file.removesuffix(".json")], file


def test_every_shipped_backend_is_registered_and_tested():
    assert set(EXPECTED) <= set(SHIPPED), f"not registered: {sorted(set(EXPECTED) - set(SHIPPED))}"


@pytest.mark.parametrize("method", SHIPPED)
@pytest.mark.parametrize("key", list(FIXTURES))
def test_feasible_and_below_optimum(method, key):
    _spec_or_skip(method)
    inst = FIXTURES[key]
    res = _solve(method, inst)
    assert res.status in (Status.OPTIMAL, Status.FEASIBLE)
    assert res.feasible and res.evaluation == mssbcr.evaluate(inst, res.solution)
    opt = _optimum(key)
    assert res.reward <= opt + 1e-6 * max(1.0, opt)
    if registry.get(method).exact:
        assert res.status is Status.OPTIMAL and res.reward == pytest.approx(opt, rel=1e-6, abs=1e-9)
        assert res.bound is not None and res.bound >= res.reward - 1e-9


@pytest.mark.parametrize("method", SHIPPED)
def test_same_seed_same_answer(method):
    spec = _spec_or_skip(method)
    inst = FIXTURES["ConformanceUniformM3N8"]
    a, b = _solve(method, inst, seed=5), _solve(method, inst, seed=5)
    if spec.exact:
        assert a.reward == pytest.approx(b.reward, rel=1e-9)
    elif spec.anytime and method != "refine":  # stops on the wall clock: repeated under a search-length limit
        assert method in COUNTED, f"{method} stops on the wall clock: give it a search-length limit in COUNTED"
    else:
        assert a.solution == b.solution


#: Search-length limits that make the wall-clock methods reproducible (their time limit is then generous).
COUNTED = {
    "pyvrp": {"max_iterations": 300},
    "ortools": {"solution_limit": 40},
    "el": {"iterations": 200},
    "city": {"iterations": 200},
}


@pytest.mark.parametrize("method", sorted(COUNTED))
def test_wall_clock_methods_repeat_under_a_search_length_limit(method):
    _spec_or_skip(method)
    inst = FIXTURES["ConformanceUniformM3N8"]
    a, b = (mssbcr.solve(inst, method, time_limit=30.0, seed=5, **COUNTED[method]) for _ in range(2))
    assert a.solution == b.solution and a.reward == b.reward
    assert a.runtime < 25.0  # the counted limit stopped it, not the clock


@pytest.mark.parametrize("method", [m for m in SHIPPED if m != "bruteforce"])
def test_time_limit_honoured(method):
    spec = _spec_or_skip(method)
    if not spec.anytime:
        pytest.skip(f"{method} is not time-limited (it runs to completion)")
    _solve(method, FIXTURES["ConformanceUniformM2N6"])  # warm-up: JIT compilation and imports are not the method's time
    inst = uniform(4, 60, seed=11)
    limit = 1.0
    start = time.perf_counter()
    res = mssbcr.solve(inst, method, time_limit=limit, seed=0)
    wall = time.perf_counter() - start
    assert wall <= allowed(limit), f"{method} took {wall:.2f}s under a {limit}s limit"  # tests/timing.py
    assert res.feasible and 0 < res.runtime <= allowed(limit)


#: Explicit matrices that break the triangle inequality (asymmetric, integer or float, start != end), each with
#: its optimum from bruteforce (tests/data/NonMetricExactOptima.json). cpsat and milp once certified less
#: than the optimum on every one: their pair-conflict cut bounded a pair by the direct arc, not the shortest path.
_NONMETRIC = json.loads((_DATA / "NonMetricExactOptima.json").read_text())["optima"]


@pytest.mark.parametrize("method", [m for m in SHIPPED if registry.get(m).exact])
@pytest.mark.parametrize("file", sorted(_NONMETRIC))
def test_exact_backends_certify_the_optimum_of_non_metric_matrices(method, file):
    _spec_or_skip(method)
    inst = mssbcr.read_instance(_DATA / file)
    opt = _NONMETRIC[file]
    res = _solve(method, inst)
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(opt, rel=1e-9)
    assert res.bound >= opt * (1 - 1e-6)
