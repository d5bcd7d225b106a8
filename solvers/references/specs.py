"""Registry declarations of the reference heuristics (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec


def _reference(name: str, module: str, description: str, **flags: bool) -> MethodSpec:
    """An anytime reference heuristic of the ``references`` extra that needs the package ``name``:
    ``solvers.references.<module>:run``, warmed up by ``solvers.references.warmup:<name>``."""
    return MethodSpec(
        name=name,
        target=f"solvers.references.{module}:run",
        warmup=f"solvers.references.warmup:{name}",
        description=description,
        requires=(name,),
        extra="references",
        anytime=True,
        **flags,
    )


ORTOOLS = _reference("ortools", "ortools_routing", "OR-Tools routing with prize disjunctions and guided local search")
PYVRP = _reference(
    "pyvrp",
    "pyvrp_backend",
    "PyVRP iterated local search, one vehicle type per agent, optional prize-collecting clients",
    accepts_initial=True,
)
