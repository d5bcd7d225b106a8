"""Registry declarations of the exact methods (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec


def _solver(name: str, requires: tuple[str, ...], description: str) -> MethodSpec:
    """An exact method of the ``exact`` extra, anytime and warm-startable: the pipeline (warm start, then the
    solver ``solvers.exact.<name>:run``) declared in :mod:`solvers.compose.exact`, with its warm-up."""
    return MethodSpec.in_package(
        "solvers.compose",
        name,
        description,
        module="exact",
        attr=name.upper(),
        warmup=f"solvers.compose.exact:warm_up_{name}",
        tier="solvers.routing.jit:compiled_tier",
        requires=requires,
        extra="exact",
        exact=True,
        anytime=True,
        accepts_initial=True,
    )


CPSAT = _solver(
    "cpsat",
    ("ortools",),
    "proving optima of small, easy instances (OR-Tools CP-SAT circuit model)",
)
MILP = _solver(
    "milp",
    ("cvxpy", "highspy"),
    "proving optima of small instances, up to about 25 nodes (compact MILP, cvxpy + HiGHS)",
)
BNP = _solver(
    "bnp",
    ("highspy", "numba"),
    "proving optima at the paper's sizes, else a certified gap (branch-and-price, HiGHS)",
)
BRUTEFORCE = MethodSpec(
    name="bruteforce",
    target="solvers.exact.bruteforce:run",
    exact=True,
    description="tiny instances only (N <= 9): exact by enumeration, the test oracle",
)
