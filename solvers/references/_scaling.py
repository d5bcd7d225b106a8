"""Shared plumbing of the integer reference solvers (OR-Tools, PyVRP).

Both solvers want integer distances and prizes. The rounding is chosen so that a tour the integer model
accepts is also within the float budget:

- distances are rounded **up**: ``D[a, b] = ceil(d[a, b] * scale)``, so ``scale * L_float <= L_int``;
- budgets are rounded **down**: ``B_j = floor(b_j * scale)``, so ``L_int <= B_j`` implies ``L_float <= b_j``.

The float checker remains the judge: :func:`repair_tours` re-measures every route on the float matrix and,
should a route still break its budget (it cannot by the argument above, barring float round-off), drops
the node with the least reward per unit of length saved until it fits (:func:`solvers.routing.trim_to_budget`).
A backend therefore never returns an infeasible solution.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from mssbcr import Instance, InvalidParameterError
from solvers.routing import trim_to_budget

#: Largest integer distance entry the scaled matrix aims for (headroom for int64 sums and penalties).
TARGET_MAX_DIST = 1_000_000

#: Largest sum of integer prizes (exact in float64, far from the int64 limit).
MAX_TOTAL_PRIZE = 2.0**53


def distance_scale(dist: np.ndarray) -> float:
    """A power of ten that maps the largest distance to at most :data:`TARGET_MAX_DIST`."""
    top = float(dist.max()) if dist.size else 0.0
    if top <= 0.0:
        return 1.0
    return 10.0 ** math.floor(math.log10(TARGET_MAX_DIST / top))


def scaled_distances(dist: np.ndarray, scale: float) -> np.ndarray:
    """``ceil(dist * scale)`` as int64 (rounded up: integer tours are never shorter than float ones)."""
    out = np.ceil(dist * scale).astype(np.int64)
    np.fill_diagonal(out, 0)
    return out


def scaled_budgets(budgets: np.ndarray, scale: float) -> np.ndarray:
    """``floor(budget * scale)`` as int64 (rounded down)."""
    return np.floor(np.asarray(budgets, dtype=np.float64) * scale).astype(np.int64)


def prize_scale(rewards: np.ndarray, idist: np.ndarray, prize_weight: float) -> float:
    """Integer prize per unit of reward: the largest reward is worth ``prize_weight`` times the largest
    (integer) distance, whatever the units of rewards and distances (so prizes stay far from int64 limits
    and dominate the length term of the objective by about ``prize_weight``)."""
    top = float(np.max(rewards, initial=0.0))
    longest = float(idist.max(initial=1))
    scale = prize_weight * max(longest, 1.0) / top if top > 0 else 1.0
    total = float(np.sum(rewards)) * scale
    if total > MAX_TOTAL_PRIZE:  # the integer objective would lose exactness or wrap around in int64
        raise InvalidParameterError(
            f"prize_weight is too large for this instance, got {prize_weight!r}: the integer prizes would sum "
            f"to {total:.3g}, beyond 2**53"
        )
    return scale


def scaled_prizes(rewards: np.ndarray, prize_scale: float) -> np.ndarray:
    """``round(reward * prize_scale)`` as int64, at least 1 for a positive reward (so it is worth a visit)."""
    r = np.asarray(rewards, dtype=np.float64)
    out = np.rint(r * prize_scale).astype(np.int64)
    out[(r > 0) & (out < 1)] = 1
    return out


def integer_model(instance: Instance) -> tuple[float, np.ndarray, np.ndarray, np.ndarray]:
    """``(scale, integer distances, integer budgets, (M, N) reachable pairs)``: what both reference solvers
    build their integer model from (:func:`distance_scale`, :func:`scaled_distances`, :func:`scaled_budgets`,
    :func:`reachable_pairs`)."""
    scale = distance_scale(instance.dist)
    idist = scaled_distances(instance.dist, scale)
    budgets = scaled_budgets(instance.budgets, scale)
    return scale, idist, budgets, reachable_pairs(instance, idist, budgets)


def reachable_pairs(instance: Instance, idist: np.ndarray, budgets: np.ndarray) -> np.ndarray:
    """``(M, N)`` bool: agent ``j`` can reach node ``i`` and return within its integer budget (out and back on
    the integer matrix ``idist``). All True on an explicit matrix: it need not obey the triangle inequality
    (a detour can be shorter than the direct arc), so the out-and-back test proves nothing there."""
    D, N = instance.num_depots, instance.num_nodes
    starts = np.asarray(instance.starts, dtype=np.int64)
    ends = np.asarray(instance.ends, dtype=np.int64)
    node_locs = D + np.arange(N)
    trip = idist[starts][:, node_locs] + idist[node_locs][:, ends].T  # (M, N)
    allowed = trip <= budgets[:, None]
    if instance.distances is not None:
        allowed[:] = True
    return allowed


def checker_reward(instance: Instance, tours: Sequence[Sequence[int]]) -> float:
    """The reward of ``tours`` summed as the checker sums it (:func:`mssbcr.evaluate`: per agent, then over the
    agents), so an incumbent's reward is exactly what the checker measures for that solution."""
    rewards = instance.rewards
    return float(sum(float(rewards[list(t)].sum()) if t else 0.0 for t in tours))


def repair_tours(instance: Instance, tours: Sequence[Sequence[int]]) -> tuple[list[list[int]], int]:
    """Make every tour (node indices) fit its float budget by dropping nodes; returns (tours, dropped).

    Each tour goes through :func:`solvers.routing.trim_to_budget` (the node with the smallest ``reward /
    length saved`` first, a zero saving last); removal keeps the order of the remaining nodes, so an
    integer-feasible tour stays as it was.
    """
    D = instance.num_depots
    out: list[list[int]] = []
    dropped = 0
    for j, tour in enumerate(tours):
        locs = np.asarray([int(i) for i in tour], dtype=np.int64) + D
        kept, _ = trim_to_budget(
            instance.dist,
            int(instance.starts[j]),
            int(instance.ends[j]),
            locs,
            instance.rewards[locs - D],
            float(instance.budgets[j]),
        )
        dropped += len(locs) - len(kept)
        out.append([int(v) - D for v in kept])
    return out, dropped
