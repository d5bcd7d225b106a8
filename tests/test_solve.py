"""solve(): every backend claim is re-checked by the checker; misbehaving backends are refused loudly."""

from __future__ import annotations

import time
import warnings

import numpy as np
import pytest

import mssbcr
from mssbcr import Outcome, Solution, Status
from mssbcr.registry import MethodSpec, register, unregister


@pytest.fixture
def inst() -> mssbcr.Instance:
    # two agents at their own depots, four nodes on a line; agent 0 can reach nodes 0 and 1, node 3 nobody
    return mssbcr.Instance(
        depots=[[0.0, 0.0], [10.0, 0.0]],
        nodes=[[1.0, 0.0], [2.0, 0.0], [9.0, 0.0], [5.0, 0.0]],
        rewards=[1.0, 2.0, 3.0, 4.0],
        budgets=[4.0, 2.0],
        name="line",
    )


def test_building_is_silent_and_solve_reports_the_diagnostics(inst, backend):
    """Node 3 is out of reach: the instance says so when asked, ``solve`` reports it, the build does not."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        again = inst.replace(name="again")
    assert any("again: 1 node(s) cannot be reached" in m for m in again.diagnostics())
    assert any("line: 1 node(s) cannot be reached" in m and "(nodes 3)" in m for m in inst.diagnostics())
    name = backend("good-diag", Outcome(Solution([[0, 1], [2]]), Status.FEASIBLE))
    with pytest.warns(mssbcr.InstanceWarning, match=r"line: 1 node\(s\) cannot be reached .*\(nodes 3\)"):
        mssbcr.solve(inst, name)


# Each backend below is a small, real (if deliberately wrong) solver used to exercise solve()'s checks.
def _returns(outcome: Outcome):
    def run(instance, *, time_limit, seed, **params):
        return outcome

    return run


@pytest.fixture
def backend(request):
    names = []

    def make(name: str, outcome: Outcome, **spec_kwargs) -> str:
        import sys
        import types

        mod = types.ModuleType(f"_mssbcr_test_{name}")
        mod.run = _returns(outcome)
        sys.modules[mod.__name__] = mod
        register(MethodSpec(name=name, target=f"{mod.__name__}:run", description="test backend", **spec_kwargs))
        names.append(name)
        return name

    yield make
    for n in names:
        unregister(n)


def test_good_backend_result_is_the_checkers(inst, backend):
    name = backend("good", Outcome(Solution([[0, 1], [2]]), Status.FEASIBLE, objective=6.0))
    res = mssbcr.solve(inst, name)
    assert res.status is Status.FEASIBLE
    assert res.reward == pytest.approx(6.0)
    assert res.evaluation.lengths == pytest.approx((4.0, 2.0))
    assert res.feasible
    rec = res.to_record()
    assert rec["reward"] == pytest.approx(6.0) and rec["status"] == "feasible" and rec["error"] == ""
    assert set(rec) == set(mssbcr.result.RECORD_FIELDS)


def test_infeasible_solution_is_refused(inst, backend):
    name = backend("overbudget", Outcome(Solution([[0, 1, 3], []]), Status.FEASIBLE))
    with pytest.raises(mssbcr.SolverError, match=r"infeasible solution: agent 0 is over budget by 6"):
        mssbcr.solve(inst, name)


def test_claimed_reward_must_match_checker(inst, backend):
    name = backend("liar", Outcome(Solution([[0], []]), Status.FEASIBLE, objective=5.0))
    with pytest.raises(mssbcr.SolverError, match=r"claims reward 5 but the checker measures 1"):
        mssbcr.solve(inst, name)


def test_bound_below_solution_is_refused(inst, backend):
    name = backend("badbound", Outcome(Solution([[0, 1], []]), Status.FEASIBLE, bound=2.5))
    with pytest.raises(mssbcr.SolverError, match=r"bound 2.5 below its own solution's reward 3"):
        mssbcr.solve(inst, name)


def test_optimal_needs_matching_bound(inst, backend):
    name = backend("boast", Outcome(Solution([[0], []]), Status.OPTIMAL, bound=None))
    with pytest.raises(mssbcr.SolverError, match=r"reports OPTIMAL but its bound None"):
        mssbcr.solve(inst, name)


def test_bound_meeting_value_upgrades_to_optimal(inst, backend):
    name = backend("proof", Outcome(Solution([[0, 1], [2]]), Status.FEASIBLE, bound=6.0 + 1e-9))
    res = mssbcr.solve(inst, name)
    assert res.status is Status.OPTIMAL
    assert res.gap == pytest.approx(0.0, abs=1e-9)


def test_no_solution(inst, backend):
    name = backend("nothing", Outcome(None, Status.NO_SOLUTION, bound=10.0))
    res = mssbcr.solve(inst, name)
    assert res.status is Status.NO_SOLUTION and res.solution is None and res.evaluation is None
    assert res.reward == 0.0 and res.gap == pytest.approx(1.0)
    assert res.to_record()["reward"] == ""


def test_structural_error_in_backend_solution(inst, backend):
    name = backend("twice", Outcome(Solution([[0], [0]]), Status.FEASIBLE))
    with pytest.raises(mssbcr.InvalidSolutionError, match="node 0 is visited twice"):
        mssbcr.solve(inst, name)


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"time_limit": -1.0}, r"time_limit must be finite and > 0, got -1.0"),  # negative limit
        ({"time_limit": float("nan")}, r"time_limit must be finite and > 0, got nan"),  # NaN limit
        ({"time_limit": "5"}, r"time_limit must be a number of seconds or None, got '5'"),  # wrong type
        ({"seed": -3}, r"seed must be an integer >= 0, got -3"),  # negative seed
        ({"seed": 1.5}, r"seed must be an integer >= 0, got 1.5"),  # non-integer seed
        ({"refine": "no"}, r"refine must be True or False, got 'no'"),  # a truthy string would refine
        ({"refine": 0}, r"refine must be True or False, got 0"),
        ({"seed": True}, r"seed must be an integer >= 0, got True"),  # a bool is not a seed
    ],
)
def test_bad_solve_arguments(inst, backend, kwargs, message):
    name = backend("noop", Outcome(Solution([[], []])))
    with pytest.raises(mssbcr.InvalidParameterError, match=message):
        mssbcr.solve(inst, name, **kwargs)


@pytest.mark.parametrize("instance", [None, 5, ["not", "an", "instance"]])
def test_instance_must_be_an_instance_or_a_path(instance):
    with pytest.raises(mssbcr.InvalidParameterError, match="instance must be an Instance or a file path, got "):
        mssbcr.solve(instance, "greedy")


def test_numpy_integer_seed_is_accepted(inst, backend):
    name = backend("noop_np_seed", Outcome(Solution([[], []])))
    assert mssbcr.solve(inst, name, seed=np.int64(3)).seed == 3


def test_unknown_method_lists_available(inst):
    with pytest.raises(mssbcr.UnknownMethodError, match=r"unknown method 'nope'; available methods: .*greedy"):
        mssbcr.solve(inst, "nope")


def test_missing_dependency_names_the_extra(inst):
    register(
        MethodSpec(
            name="needs-missing",
            target="x:y",
            description="needs a module that does not exist",
            requires=("surely_not_a_module_mssbcr",),
            extra="exotic",
        )
    )
    try:
        with pytest.raises(mssbcr.MissingDependencyError, match=r"pip install 'mssbcr\[exotic\]'"):
            mssbcr.solve(inst, "needs-missing")
        assert "not installed" in mssbcr.methods()["needs-missing"]
    finally:
        unregister("needs-missing")


def test_solve_reads_paths(inst, tmp_path, backend):
    path = mssbcr.write_instance(inst, tmp_path / "line.json")
    name = backend("good2", Outcome(Solution([[0, 1], [2]]), Status.FEASIBLE))
    with pytest.warns(mssbcr.InstanceWarning):
        assert mssbcr.solve(path, name).reward == pytest.approx(6.0)


# --------------------------------------------------------------------------- warm-up outside the clock
def test_warm_up_runs_once_before_the_clock(inst, backend):
    calls = []

    def warm():
        time.sleep(0.3)  # what compiling or loading weights would cost the first call
        calls.append("warm")

    name = backend("warmed", Outcome(Solution([[0, 1], [2]]), Status.FEASIBLE), warmup=warm)
    first = mssbcr.solve(inst, name)
    assert calls == ["warm"]
    assert first.stats["warmup_s"] >= 0.3
    assert first.runtime < first.stats["warmup_s"]  # the warm-up is not the method's time
    second = mssbcr.solve(inst, name)
    assert calls == ["warm"] and "warmup_s" not in second.stats


def test_refine_is_warmed_up_before_the_clock_too(inst, backend, monkeypatch):
    key = mssbcr.registry.get("refine").warmup
    monkeypatch.setattr(mssbcr.registry, "_WARMED", {})  # as in a fresh process (compiled code stays loaded)
    name = backend("to-refine", Outcome(Solution([[0], [2]]), Status.FEASIBLE))
    res = mssbcr.solve(inst, name, refine=True)
    assert res.reward == pytest.approx(6.0) and res.method == "to-refine+refine"
    assert res.stats["warmup_s"] == pytest.approx(mssbcr.registry._WARMED[key], abs=1e-5)


def test_a_failing_warm_up_warns_once_and_the_solve_goes_on(inst, backend):
    def broken():
        raise ValueError("no weights here")

    name = backend("bad-warm", Outcome(Solution([[0, 1], [2]]), Status.FEASIBLE), warmup=broken)
    with pytest.warns(RuntimeWarning, match=r"warm-up of method 'bad-warm' .* failed: ValueError: no weights here"):
        res = mssbcr.solve(inst, name)
    assert res.reward == pytest.approx(6.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        assert mssbcr.solve(inst, name).reward == pytest.approx(6.0)
