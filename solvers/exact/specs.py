"""Registry declarations of the exact methods (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec


def _solver(name: str, warmup: str, requires: tuple[str, ...], description: str) -> MethodSpec:
    """An exact backend of the ``exact`` extra, anytime and warm-startable: ``solvers.exact.<name>:run``."""
    return MethodSpec(
        name=name,
        target=f"solvers.exact.{name}:run",
        warmup=f"solvers.exact.{warmup}",
        description=description,
        requires=requires,
        extra="exact",
        exact=True,
        anytime=True,
        accepts_initial=True,
    )


CPSAT = _solver(
    "cpsat",
    "warmup:cpsat",
    ("ortools",),
    "exact: OR-Tools CP-SAT circuit model with optional nodes; certified optimum or bound",
)
MILP = _solver(
    "milp",
    "warmup:milp",
    ("cvxpy", "highspy"),
    "exact: compact MILP (cvxpy model, HiGHS via highspy); certified optimum or bound",
)
BNP = _solver(
    "bnp",
    "bnp:warm_up",
    ("highspy", "numba"),
    "exact: branch-and-price (set-packing LP in HiGHS, numba labelling pricing); optimum or bound",
)
BRUTEFORCE = MethodSpec(
    name="bruteforce",
    target="solvers.exact.bruteforce:run",
    exact=True,
    description="exact by enumeration, for tiny instances only (N <= 9); the test oracle",
)
