"""Registry declarations of the reference heuristics (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec

ORTOOLS = MethodSpec(
    name="ortools",
    target="solvers.references.ortools_routing:run",
    warmup="solvers.references.warmup:ortools",
    description="OR-Tools routing with prize disjunctions and guided local search",
    requires=("ortools",),
    extra="references",
    anytime=True,
)
PYVRP = MethodSpec(
    name="pyvrp",
    target="solvers.references.pyvrp_backend:run",
    warmup="solvers.references.warmup:pyvrp",
    description="PyVRP iterated local search, one vehicle type per agent, optional prize-collecting clients",
    requires=("pyvrp",),
    extra="references",
    anytime=True,
    accepts_initial=True,
)
