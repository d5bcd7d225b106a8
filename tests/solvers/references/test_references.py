"""What both reference backends (``ortools``, ``pyvrp``) must do beyond the conformance suite.

Both solve a prize-collecting model on integer-scaled distances, so both are held to the same checks here: a
real search (within 10% of the optimum on the tiny fixtures, not just the empty solution), and an agent whose
end depot lies beyond its budget stays idle without blocking the other agent (OR-Tools needs a virtual end
depot for it, PyVRP leaves the unused vehicle out).
"""

from __future__ import annotations

import pytest
from fixtures import tiny

import mssbcr
from mssbcr.generators import uniform

#: the backend name is also the module it needs
METHODS = ["ortools", "pyvrp"]
NAMED = ("OpenPathsOneStranded", "StartEndDifferBothServe", "AgentReachesNothing", "AsymmetricNonMetricExplicit")
TINY = [*map(tiny, NAMED), uniform(2, 7, seed=3)]


def _needs(method: str) -> None:
    pytest.importorskip(method, reason=f"{method} is the 'references' extra: pip install 'mssbcr[references]'")


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("inst", TINY, ids=lambda i: i.name)
def test_feasible_and_within_ten_percent_of_bruteforce(inst, method):
    _needs(method)
    res = mssbcr.solve(inst, method, time_limit=0.3)
    opt = mssbcr.solve(inst, "bruteforce").reward
    assert res.feasible
    assert res.reward <= opt + 1e-9 * max(1.0, opt)
    assert res.reward >= 0.9 * opt  # a real search, not the empty solution


@pytest.mark.parametrize("method", METHODS)
def test_stranded_agent_is_an_empty_tour_and_the_other_serves(method):
    # agent 1's unused start->end arc (10) must not count against its budget (3): an idle agent has length 0
    _needs(method)
    res = mssbcr.solve(tiny("OpenPathsOneStranded"), method, time_limit=0.3)
    assert res.solution.tours[1] == ()
    assert res.reward == 3.0


@pytest.mark.parametrize("method", METHODS)
def test_warm_up_imports_the_solver_before_the_clock(method):
    _needs(method)
    import subprocess
    import sys

    code = (
        "import sys, mssbcr; from mssbcr import registry; spec = registry.get(sys.argv[1]); spec.load(); "
        "seconds = spec.warm_up(); print(sys.argv[1] in sys.modules, seconds is not None)"
    )
    out = subprocess.run([sys.executable, "-c", code, method], capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert out.stdout.split() == ["True", "True"]  # imported (and searched once) outside solve's clock
