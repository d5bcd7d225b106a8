"""Registry declarations of the heuristic methods (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec

INSERTION = MethodSpec(
    name="insertion",
    target="solvers.heuristics.insertion:run",
    description="cost-benefit insertion greedy: best reward per added length over (node, agent, position), 2-opt",
)
GREEDY = MethodSpec(
    name="greedy",
    target="solvers.heuristics.greedy:run",
    description="generalized cost-benefit greedy of Zhang & Vorobeychik (2016) extended to M agents (paper baseline)",
)
EL = MethodSpec(
    name="el",
    target="solvers.heuristics.el:run",
    description="evolutionary subset search per agent (EAMC, Bian et al. 2020; POMC variant), paper baseline",
    anytime=True,
)
REFINE = MethodSpec(
    name="refine",
    target="solvers.heuristics.refine:run",
    description="local search from an initial solution: 2-opt, or-opt, relocate, swap, insert, exchange",
    anytime=True,
    accepts_initial=True,
)
