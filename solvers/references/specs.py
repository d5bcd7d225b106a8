"""Registry declarations of the reference heuristics (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec


def _reference(name: str, module: str, description: str, **flags: bool) -> MethodSpec:
    """An anytime reference heuristic of the ``references`` extra that needs the package ``name``:
    ``solvers.references.<module>:run``, warmed up by ``solvers.references.warmup:<name>``."""
    return MethodSpec.in_package(
        "solvers.references",
        name,
        description,
        module=module,
        tier="solvers.routing.jit:compiled_tier",
        requires=(name,),
        extra="references",
        anytime=True,
        **flags,
    )


ORTOOLS = _reference(
    "ortools", "ortools_routing", "a second reference given seconds (OR-Tools routing, guided local search)"
)
PYVRP = _reference(
    "pyvrp",
    "pyvrp_backend",
    "the strongest answer when it can have seconds (PyVRP iterated local search)",
    accepts_initial=True,
)
