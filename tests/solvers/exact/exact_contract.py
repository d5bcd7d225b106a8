"""The contract both exact backends (``cpsat``, ``milp``) meet; each test file imports these tests and
defines the ``method`` fixture.

Everything goes through :func:`mssbcr.solve`, so every solution is re-checked by :func:`mssbcr.evaluate`.
"""

from __future__ import annotations

import time

import pytest
from exact_instances import TINY, line_single_agent, random_instance, stranded_agent, uniform

import mssbcr
from mssbcr import InvalidParameterError, Solution, Status
from mssbcr.metrics import OPTIMALITY_TOL
from tests.timing import allowed, load_factor

HEURISTICS = ("insertion", "greedy", "el", "ortools", "pyvrp")


@pytest.mark.parametrize(("name", "make"), TINY, ids=[n for n, _ in TINY])
def test_equals_bruteforce(method, name, make):
    inst = make()
    oracle = mssbcr.solve(inst, method="bruteforce")
    res = mssbcr.solve(inst, method=method, time_limit=30)
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9, abs=1e-12)
    assert res.bound >= oracle.reward - OPTIMALITY_TOL * max(1.0, oracle.reward)


def test_bound_covers_every_heuristic(method):
    insts = [random_instance(3, 12, 40), random_instance(2, 12, 41, open_paths=True)]
    for inst in insts:
        res = mssbcr.solve(inst, method=method, time_limit=30)
        assert res.status is Status.OPTIMAL
        ran = 0
        for h in HEURISTICS:
            spec = mssbcr.registry.all_specs().get(h)
            if spec is None or not spec.available:
                continue
            try:
                spec.load()
            except (ImportError, AttributeError):
                continue  # that backend is not written yet
            other = mssbcr.solve(inst, method=h, time_limit=1.0)
            assert other.reward <= res.bound + 1e-9, f"{h} beats the {method} bound on {inst.name}"
            ran += 1
        assert ran >= 1


def test_agent_that_reaches_nothing_stays_idle(method):
    res = mssbcr.solve(stranded_agent(), method=method, time_limit=10)
    assert res.status is Status.OPTIMAL
    assert res.solution.tours[1] == ()
    assert res.evaluation.lengths[1] == 0.0
    assert res.reward == pytest.approx(3.0)


def test_single_agent_takes_the_whole_line(method):
    res = mssbcr.solve(line_single_agent(), method=method, time_limit=10)
    assert res.status is Status.OPTIMAL
    assert sorted(res.solution.tours[0]) == [0, 1, 2]  # length 6 = budget exactly


def test_no_incumbent_gives_no_solution(method):
    inst = uniform(3, 40, 7)
    mssbcr.solve(uniform(2, 5, 0), method=method, time_limit=5)  # imports and compilation done here
    res = mssbcr.solve(inst, method=method, time_limit=0.005, warm_start=False)
    assert res.status is Status.NO_SOLUTION
    assert res.solution is None and res.evaluation is None
    assert res.bound is not None and res.bound >= 0.0


def test_time_limit_is_respected_and_incumbent_kept(method):
    inst = uniform(4, 45, 8)
    mssbcr.solve(uniform(2, 5, 0), method=method, time_limit=5)
    limit = 2.0
    t0 = time.perf_counter()
    res = mssbcr.solve(inst, method=method, time_limit=limit)
    wall = time.perf_counter() - t0
    assert wall <= allowed(limit), f"{method} ran {wall:.2f} s for a {limit} s limit"
    assert res.status in (Status.FEASIBLE, Status.OPTIMAL)
    assert res.feasible and res.reward > 0
    assert res.bound >= res.reward
    times = [t for t, _ in res.incumbents]
    values = [v for _, v in res.incumbents]
    assert times == sorted(times) and values == sorted(values)
    assert values[-1] == pytest.approx(res.reward)


def test_initial_solution_is_used(method):
    inst = random_instance(2, 9, 42)
    seed_sol = mssbcr.solve(inst, method="bruteforce").solution
    res = mssbcr.solve(inst, method=method, time_limit=10, warm_start=False, initial=seed_sol)
    assert res.incumbents[0][1] == pytest.approx(mssbcr.evaluate(inst, seed_sol).reward)
    assert res.status is Status.OPTIMAL


def test_initial_must_be_a_solution(method):
    with pytest.raises(InvalidParameterError, match=r"initial must be a mssbcr\.Solution"):
        mssbcr.solve(line_single_agent(), method=method, initial=[[0, 1]])


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"workers": 0}, r"workers must be an integer in \[1, 2147483647\], got 0"),
        ({"workers": 1.5}, r"workers must be an integer in \[1, 2147483647\], got 1.5"),
        ({"workers": 10**30}, r"workers must be an integer in \[1, 2147483647\], got 10+"),  # overflows C++ int
        ({"warm_start": "yes"}, "warm_start must be True or False, got 'yes'"),
        ({"bogus": 1}, r"unknown parameter\(s\) for method '(cpsat|milp)': bogus"),
    ],
)
def test_parameters_are_validated(method, params, message):
    with pytest.raises(InvalidParameterError, match=message):
        mssbcr.solve(line_single_agent(), method=method, **params)


def test_empty_instance(method):
    res = mssbcr.solve(uniform(2, 0, 0), method=method, time_limit=5)
    assert res.status is Status.OPTIMAL and res.reward == 0.0
    assert res.solution == Solution.empty(2)


# ------------------------------------------------------------------ time limits, Ctrl-C, scale (issue #11)


def _warm(method: str) -> None:
    mssbcr.solve(uniform(2, 5, 0), method=method, time_limit=5)  # imports and compilation are not timed


@pytest.mark.parametrize(("M", "N", "seed"), [(5, 400, 3), (10, 200, 0)])
def test_one_second_limit_on_a_model_too_large_for_it(method, M, N, seed):
    # <5,400> (8e5 arcs): cpsat built its model for ~10 s before; <10,200>: milp's root cuts and cvxpy ran ~3 s
    inst = uniform(M, N, seed)
    _warm(method)
    limit = 1.0
    t0 = time.perf_counter()
    res = mssbcr.solve(inst, method=method, time_limit=limit)
    wall = time.perf_counter() - t0
    assert wall <= allowed(limit, extra=0.8), f"{method} ran {wall:.2f} s for a {limit} s limit"
    assert res.status is Status.FEASIBLE and res.feasible and res.reward > 0  # the warm start
    assert res.bound is not None and res.bound >= res.reward
    assert res.bound <= float(inst.rewards.sum()) + 1e-9


def test_limit_spent_before_any_model_gives_a_valid_bound(method):
    # no warm start and a limit too short for any model: NO_SOLUTION with the reachable-rewards bound
    inst = uniform(3, 150, 5)
    _warm(method)
    t0 = time.perf_counter()
    res = mssbcr.solve(inst, method=method, time_limit=0.3, warm_start=False)
    assert time.perf_counter() - t0 <= allowed(0.3, extra=1.0)
    assert res.status is Status.NO_SOLUTION and res.bound is not None
    assert res.bound >= mssbcr.solve(inst, method="insertion").reward


_SIGINT_CHILD = """
import signal, sys, time, mssbcr
# a runner started in the background may hand SIGINT down ignored: the child takes Python's own handler back
signal.signal(signal.SIGINT, signal.default_int_handler)
from mssbcr.generators import uniform
method = sys.argv[1]
mssbcr.solve(uniform(2, 5, 0), method=method, time_limit=5)
inst = uniform(6, 70, 4)
print("solving", flush=True)
t = time.perf_counter()
try:
    res = mssbcr.solve(inst, method=method, time_limit=30, warm_start=False, root_cuts=False)
except KeyboardInterrupt:
    print("KeyboardInterrupt", flush=True)  # the moment the backend gave the interrupt back
    raise
print("RETURNED", res.status.value, round(time.perf_counter() - t, 2), flush=True)
"""


def test_ctrl_c_raises_keyboard_interrupt_promptly(method):
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-c", _SIGINT_CHILD, method], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "solving"
        time.sleep(3.0)  # inside the solver by now (no warm start, no root cuts: the model builds in < 1 s)
        assert proc.poll() is None, "the solve ended before the interrupt: pick a harder instance"
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        first = proc.stdout.readline().strip()  # blocks until the backend raises (or returns)
        waited = time.perf_counter() - t0
        out, err = proc.communicate(timeout=20)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert first == "KeyboardInterrupt", f"{method} turned Ctrl-C into a normal return: {first} {out.strip()}"
    assert "KeyboardInterrupt" in err
    assert proc.returncode != 0
    # the promise is about the backend: it gives the interrupt back within its 1 s stop wait (plus load)
    assert waited <= 3.0 * load_factor(), f"{method} took {waited:.2f} s to raise KeyboardInterrupt after Ctrl-C"


@pytest.mark.parametrize(("length", "reward"), [(1e12, 1e12), (1e-9, 1.0)], ids=["1e12", "1e-9"])
def test_scaled_instance_gives_the_scaled_optimum(method, length, reward):
    # milp failed here before ("HiGHS failed with status Solve error"): HiGHS saw budgets and rewards of 1e12
    base = random_instance(2, 7, 31, open_paths=True)
    big = base.replace(
        depots=base.depots * length,
        nodes=base.nodes * length,
        rewards=base.rewards * reward,
        budgets=base.budgets * length,
        name=f"scaled_{length:g}",
    )
    oracle = mssbcr.solve(big, method="bruteforce")
    if length > 1:  # (tiny budgets: the checker's absolute 1e-9 tolerance makes it another instance)
        assert oracle.reward == pytest.approx(reward * mssbcr.solve(base, method="bruteforce").reward, rel=1e-9)
    res = mssbcr.solve(big, method=method, time_limit=30)
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9)
    assert res.bound >= oracle.reward * (1 - OPTIMALITY_TOL)
