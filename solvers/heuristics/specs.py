"""Registry declarations of the heuristic methods (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec


def _heuristic(name: str, description: str, **flags: bool) -> MethodSpec:
    """A core heuristic, ``solvers.heuristics.<name>:run``, warmed up by ``solvers.heuristics.warmup:<name>``."""
    return MethodSpec(
        name=name,
        target=f"solvers.heuristics.{name}:run",
        warmup=f"solvers.heuristics.warmup:{name}",
        description=description,
        **flags,
    )


INSERTION = _heuristic(
    "insertion",
    "cost-benefit insertion greedy: best reward per added length over (node, agent, position), 2-opt; granular "
    "above 5,000 locations",
    scalable=True,
)
GREEDY = _heuristic(
    "greedy", "generalized cost-benefit greedy of Zhang & Vorobeychik (2016) extended to M agents (paper baseline)"
)
EL = _heuristic(
    "el", "evolutionary subset search per agent (EAMC, Bian et al. 2020; POMC variant), paper baseline", anytime=True
)
REFINE = _heuristic(
    "refine",
    "local search from an initial solution: 2-opt, or-opt, relocate, swap, insert, exchange",
    anytime=True,
    accepts_initial=True,
)
CITY = _heuristic(
    "city",
    "city scale (10,000-100,000 sites): granular insertion, then ruin and recreate of neighbouring tours until "
    "the time limit; no dense matrix, a certified knapsack bound",
    anytime=True,
    scalable=True,
)
