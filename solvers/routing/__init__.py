"""solvers.routing: the one routing kernel of the toolkit (numba), behind a small typed API.

>>> import numpy as np
>>> from solvers.routing import build_tour, tour_length
>>> d = np.array([[0.0, 1, 2], [1, 0, 1], [2, 1, 0]])
>>> tour, length = build_tour(d, 0, 0, [1, 2])
>>> length == tour_length(d, 0, 0, tour) == 4.0
True

Low-level numba functions (for code that is itself compiled with numba) live in
:mod:`solvers.routing.kernel`.
"""

from .api import (
    BUILD_METHODS,
    best_insertion,
    build_tour,
    improve_tour,
    insertion_costs,
    is_symmetric,
    or_opt,
    removal_gains,
    tour_length,
    trim_to_budget,
    two_opt,
)

__all__ = [
    "BUILD_METHODS",
    "best_insertion",
    "build_tour",
    "improve_tour",
    "insertion_costs",
    "is_symmetric",
    "or_opt",
    "removal_gains",
    "tour_length",
    "trim_to_budget",
    "two_opt",
]
