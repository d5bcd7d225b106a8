"""Registry declarations of the heuristic methods (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec


def _heuristic(name: str, description: str, **flags: bool) -> MethodSpec:
    """A core heuristic, ``solvers.heuristics.<name>:run``, warmed up by ``solvers.heuristics.warmup:<name>``."""
    return MethodSpec.in_package("solvers.heuristics", name, description, tier="solvers.routing.jit:interpret", **flags)


INSERTION = _heuristic(
    "insertion",
    "a fast, good first answer at any size; the baseline every other method is measured against",
    scalable=True,
)
GREEDY = _heuristic("greedy", "reproducing the paper's Greedy baseline (Zhang & Vorobeychik's cost-benefit greedy)")
EL = _heuristic(
    "el", "reproducing the paper's EL baseline (EAMC per agent, variant='pomc'); weak at large N", anytime=True
)
REFINE = _heuristic(
    "refine",
    "improving any answer by local search: refine=True or --refine after another method",
    anytime=True,
    accepts_initial=True,
)
CITY = _heuristic(
    "city",
    "city scale, 10,000-100,000 sites or a street network: insertion, then ruin and recreate",
    anytime=True,
    accepts_initial=True,
    scalable=True,
)
