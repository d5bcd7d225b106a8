"""mssbcr: Multi-Subset Selection with Budget-Constrained Routing.

M agents, each with its own depots and route-length budget, choose disjoint subsets of N rewarded nodes
and a tour through each subset to maximise the total reward. Every method sits behind :func:`solve`, and
every number it reports comes from the checker :func:`evaluate`.

>>> import mssbcr
>>> inst = mssbcr.generators.uniform(num_agents=2, num_nodes=10, seed=1)
>>> res = mssbcr.solve(inst, method="greedy")  # doctest: +SKIP
"""

from . import bounds, compose, datasets, generators, metrics, top
from .deadline import Deadline
from .exceptions import (
    DataNotFoundError,
    FormatError,
    InstanceTooLargeError,
    InvalidInstanceError,
    InvalidParameterError,
    InvalidSolutionError,
    MissingDependencyError,
    MssbcrError,
    SolverError,
    UnknownMethodError,
)
from .instance import Agent, Instance, InstanceWarning
from .io import read_instance, read_results, read_solution, write_instance, write_solution
from .registry import MethodSpec, Outcome, methods
from .result import Result
from .solution import FEASIBILITY_TOL, Evaluation, Solution, budget_limit, evaluate, within_budget
from .solve import solve
from .status import Status

__version__ = "0.1.0"

__all__ = [
    "FEASIBILITY_TOL",
    "Agent",
    "DataNotFoundError",
    "Deadline",
    "Evaluation",
    "FormatError",
    "Instance",
    "InstanceTooLargeError",
    "InstanceWarning",
    "InvalidInstanceError",
    "InvalidParameterError",
    "InvalidSolutionError",
    "MethodSpec",
    "MissingDependencyError",
    "MssbcrError",
    "Outcome",
    "Result",
    "Solution",
    "SolverError",
    "Status",
    "UnknownMethodError",
    "__version__",
    "bounds",
    "budget_limit",
    "compose",
    "datasets",
    "evaluate",
    "generators",
    "methods",
    "metrics",
    "read_instance",
    "read_results",
    "read_solution",
    "solve",
    "top",
    "within_budget",
    "write_instance",
    "write_solution",
]
