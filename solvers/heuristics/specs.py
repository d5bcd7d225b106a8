"""Registry declarations of the heuristic methods (light: imports only mssbcr.registry)."""

from mssbcr.registry import MethodSpec

INSERTION = MethodSpec(
    name="insertion",
    target="solvers.heuristics.insertion:run",
    warmup="solvers.heuristics.warmup:insertion",
    description="cost-benefit insertion greedy: best reward per added length over (node, agent, position), 2-opt",
)
GREEDY = MethodSpec(
    name="greedy",
    target="solvers.heuristics.greedy:run",
    warmup="solvers.heuristics.warmup:greedy",
    description="generalized cost-benefit greedy of Zhang & Vorobeychik (2016) extended to M agents (paper baseline)",
)
EL = MethodSpec(
    name="el",
    target="solvers.heuristics.el:run",
    warmup="solvers.heuristics.warmup:el",
    description="evolutionary subset search per agent (EAMC, Bian et al. 2020; POMC variant), paper baseline",
    anytime=True,
)
REFINE = MethodSpec(
    name="refine",
    target="solvers.heuristics.refine:run",
    warmup="solvers.heuristics.warmup:refine",
    description="local search from an initial solution: 2-opt, or-opt, relocate, swap, insert, exchange",
    anytime=True,
    accepts_initial=True,
)
