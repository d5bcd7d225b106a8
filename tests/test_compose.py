"""The Deadline (one route for time) and the composition layer (Stage, Hook, Pipeline)."""

from __future__ import annotations

import math
import sys
import time
import types

import pytest

import mssbcr
from mssbcr import Deadline, InvalidParameterError, Outcome, Solution, SolverError, Status
from mssbcr.compose import Hook, Pipeline, Stage
from mssbcr.deadline import RESERVE_MAX, reserve
from mssbcr.registry import MethodSpec, register, unregister


# --------------------------------------------------------------------------------------------- Deadline
@pytest.mark.parametrize("bad", [0, -1.0, math.nan, math.inf, "5", True])
def test_a_time_limit_is_validated_once_with_one_sentence(bad):
    with pytest.raises(InvalidParameterError, match="time_limit must be"):
        Deadline.after(bad)
    with pytest.raises(InvalidParameterError, match="time_limit must be"):  # solve() says the same
        mssbcr.solve(mssbcr.generators.uniform(1, 3, seed=0, budget_range=(3.0, 3.0)), "greedy", time_limit=bad)


def test_shares_are_children_that_never_outlive_the_parent():
    d = Deadline.after(10.0)
    child = d.share(0.1, cap=5.0)
    assert 0.9 < child.seconds <= 1.0 and child.end <= d.end
    assert d.share(1.0, cap=60.0).end <= d.end + 1e-9  # a cap beyond the parent does not extend it
    assert d.less(4.0).end == pytest.approx(d.end - 4.0, abs=1e-3)
    assert d.seconds == 10.0  # the parent is unchanged (immutable)
    with pytest.raises(InvalidParameterError, match="share must be in"):
        d.share(1.5)


def test_without_a_limit_a_share_is_its_cap():
    d = Deadline.after(None)
    assert not d.limited and d.remaining() == math.inf and d.limit() is None and not d.expired()
    assert d.share(0.5, cap=2.0).seconds == 2.0
    assert not d.share(0.5).limited
    assert d.working() is d


def test_the_one_reserve_rule():
    assert reserve(1.0) == pytest.approx(0.025)
    assert reserve(1000.0) == RESERVE_MAX
    d = Deadline.after(1.0)
    assert d.working().end == pytest.approx(d.end - 0.025, abs=2e-3)


def test_expiry_and_limit():
    d = Deadline.after(0.05)
    assert not d.expired() and 0 < d.limit() <= 0.05
    time.sleep(0.06)
    assert d.expired() and d.remaining() == 0.0 and d.limit() == pytest.approx(1e-3)
    assert Deadline.after(d) is d  # a deadline is passed on as it is


# --------------------------------------------------------------------------------------------- pipelines
@pytest.fixture
def inst() -> mssbcr.Instance:
    return mssbcr.Instance(
        depots=[[0.0, 0.0]],
        nodes=[[1.0, 0.0], [0.0, 1.0], [3.0, 0.0]],
        rewards=[1.0, 2.0, 5.0],
        budgets=[7.0],
        name="three",
    )


@pytest.fixture
def methods():
    """Registers small real backends (each a fixed answer, recording what it was given) under test names."""
    names, calls = [], []

    def make(name: str, outcome: Outcome, *, accepts_initial: bool = True, requires=(), extra=None) -> str:
        mod = types.ModuleType(f"_compose_test_{name}")

        def run(instance, *, time_limit, seed, **params):
            calls.append((name, time_limit, {k: v for k, v in params.items()}))
            if "hook" in params:
                params["hook"](outcome.solution)
            return outcome

        mod.run = run
        sys.modules[mod.__name__] = mod
        register(
            MethodSpec(
                name=name,
                target=f"{mod.__name__}:run",
                description="test",
                accepts_initial=accepts_initial,
                requires=requires,
                extra=extra,
            )
        )
        names.append(name)
        return name

    make.calls = calls
    yield make
    for n in names:
        unregister(n)


def test_stages_run_in_order_and_pass_the_best_so_far(inst, methods):
    a = methods("c-a", Outcome(Solution([[0]]), objective=1.0))
    b = methods("c-b", Outcome(Solution([[0, 1]]), objective=3.0))
    out = Pipeline("a+b", (Stage(a, share=0.5, warm=False, main=True), Stage(b)))(
        inst, time_limit=2.0, seed=3, flavour="x"
    )
    (n1, t1, p1), (n2, t2, p2) = methods.calls
    assert (n1, n2) == (a, b)
    assert p1 == {"flavour": "x"} and p2["initial"].tours == ((0,),)  # main params only to the main stage
    assert 0.9 < t1 <= 1.0 and t1 < t2 <= 2.0  # half of the time, then the rest
    assert out.objective == 3.0 and out.solution.tours == ((0, 1),) and out.status is Status.FEASIBLE
    assert [s["stage"] for s in out.stats["pipeline"]["stages"]] == [a, b]
    assert out.incumbents == [(out.incumbents[0][0], 1.0), (out.incumbents[1][0], 3.0)]  # strict, checked


def test_a_worse_stage_does_not_replace_the_best_and_the_smallest_bound_wins(inst, methods):
    a = methods("c-good", Outcome(Solution([[0, 1]]), objective=3.0, bound=8.0))
    b = methods("c-worse", Outcome(Solution([[0]]), objective=1.0, bound=6.0))
    out = Pipeline("p", (Stage(a), Stage(b, warm=False)))(inst, time_limit=None, seed=0)
    assert out.objective == 3.0 and out.bound == 6.0


def test_a_proven_optimum_stops_the_pipeline(inst, methods):
    a = methods("c-proof", Outcome(Solution([[0, 1]]), Status.OPTIMAL, objective=3.0, bound=3.0))
    b = methods("c-never", Outcome(Solution([[0]]), objective=1.0))
    out = Pipeline("p", (Stage(a), Stage(b)))(inst, time_limit=None, seed=0)
    assert out.status is Status.OPTIMAL and [c[0] for c in methods.calls] == [a]
    assert out.stats[b] == "skipped: proven optimal"


def test_every_outcome_is_checked(inst, methods):
    bad = methods("c-bad", Outcome(Solution([[2, 1]]), objective=7.0))  # 3 + 3.16 + 1 > the budget of 7
    with pytest.raises(SolverError, match="'c-bad' returned an infeasible solution"):
        Pipeline("p", (Stage(bad),))(inst, time_limit=None, seed=0)


def test_when_optional_and_starts(inst, methods):
    a = methods(
        "c-pool",
        Outcome(Solution([[0, 1]]), objective=3.0, pool=[Solution([[1]]), Solution([[0, 1]]), Solution([[0]])]),
    )
    b = methods("c-refine", Outcome(Solution([[0]]), objective=1.0))
    gone = methods("c-missing", Outcome(Solution([[0]])), requires=("no_such_module_xyz",), extra="exotic")
    skip = methods("c-skip", Outcome(Solution([[0]])))
    out = Pipeline(
        "p",
        (
            Stage(a, warm=False),
            Stage(skip, when=lambda pr: pr.reward > 100),
            Stage(gone, optional=True),
            Stage(b, starts=3),
        ),
    )(inst, time_limit=3.0, seed=0)
    starts = [c[2]["initial"].tours for c in methods.calls if c[0] == b]
    assert starts == [((0, 1),), ((1,),), ((0,),)]  # the best, then the pool without the repeat
    assert out.stats[skip] == "skipped: not needed" and out.stats[gone] == "unavailable"
    assert [r["objective"] for r in out.stats[b]["starts"]] == [1.0, 1.0, 1.0]  # each start's result


def test_a_hook_runs_inside_a_stage_within_its_share(inst, methods):
    inner = methods("c-inner", Outcome(Solution([[1]]), objective=2.0))
    outer = methods("c-outer", Outcome(Solution([[0, 1]]), objective=3.0))
    out = Pipeline("p", (Stage(outer, hooks=(Hook("hook", inner, share=0.25),)),))(inst, time_limit=4.0, seed=0)
    (_, t_in, p_in) = next(c for c in methods.calls if c[0] == inner)
    assert t_in <= 1.0 and p_in["initial"].tours == ((0, 1),)
    assert inner in out.stats[outer]["hooks"]


def test_solve_with_refine_is_the_declared_two_stage_pipeline(inst):
    res = mssbcr.solve(inst, "greedy", refine=True, time_limit=5.0)
    assert res.method == "greedy+refine" and "refine" in res.stats
    assert [s["stage"] for s in res.stats["pipeline"]["stages"]] == ["greedy", "refine"]
    assert res.reward >= mssbcr.solve(inst, "greedy").reward
