"""Registry declarations of the exact methods (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec

CPSAT = MethodSpec(
    name="cpsat",
    target="solvers.exact.cpsat:run",
    description="exact: OR-Tools CP-SAT circuit model with optional nodes; certified optimum or bound",
    requires=("ortools",),
    extra="exact",
    exact=True,
    anytime=True,
    accepts_initial=True,
)
MILP = MethodSpec(
    name="milp",
    target="solvers.exact.milp:run",
    description="exact: compact MILP (cvxpy model, HiGHS via highspy); certified optimum or bound",
    requires=("cvxpy", "highspy"),
    extra="exact",
    exact=True,
    anytime=True,
    accepts_initial=True,
)
BRUTEFORCE = MethodSpec(
    name="bruteforce",
    target="solvers.exact.bruteforce:run",
    description="exact by enumeration, for tiny instances only (N <= 9); the test oracle",
    exact=True,
)
