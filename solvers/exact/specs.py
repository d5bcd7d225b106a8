"""Registry declarations of the exact methods (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec

CPSAT = MethodSpec(
    name="cpsat",
    target="solvers.exact.cpsat:run",
    warmup="solvers.exact.warmup:cpsat",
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
    warmup="solvers.exact.warmup:milp",
    description="exact: compact MILP (cvxpy model, HiGHS via highspy); certified optimum or bound",
    requires=("cvxpy", "highspy"),
    extra="exact",
    exact=True,
    anytime=True,
    accepts_initial=True,
)
BNP = MethodSpec(
    name="bnp",
    target="solvers.exact.bnp:run",
    warmup="solvers.exact.bnp:warm_up",
    description="exact: branch-and-price (set-packing LP in HiGHS, numba labelling pricing); optimum or bound",
    requires=("highspy", "numba"),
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
