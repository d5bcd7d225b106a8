"""One status vocabulary shared by every backend (each backend maps its native codes onto it)."""

from __future__ import annotations

from enum import StrEnum


class Status(StrEnum):
    """Outcome of one solve.

    - ``OPTIMAL``: the solution is proven optimal: a valid upper bound meets its reward within
      :data:`mssbcr.metrics.OPTIMALITY_TOL` (relative).
    - ``FEASIBLE``: a feasible solution without a proof of optimality (heuristics, time-outs).
    - ``NO_SOLUTION``: the method stopped without any solution (e.g. an exact solver timed out before its
      first incumbent). The result then carries no solution and no evaluation.
    """

    OPTIMAL = "optimal"
    FEASIBLE = "feasible"
    NO_SOLUTION = "no_solution"
