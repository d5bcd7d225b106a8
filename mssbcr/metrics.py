"""All gap and ratio arithmetic of the toolkit lives here, with its formula."""

from __future__ import annotations

import math

#: Relative tolerance under which a bound "meets" a value (status OPTIMAL, agreement checks).
OPTIMALITY_TOL = 1e-6


def gap(value: float, bound: float | None) -> float | None:
    """Optimality gap of a maximisation solution, as a fraction.

    ``gap = (bound - value) / max(|bound|, 1e-12)``, and ``0.0`` when both are zero. ``None`` when there is
    no bound. A valid bound is never below the value, so the gap is in ``[0, 1]`` for non-negative rewards.
    """
    if bound is None:
        return None
    if abs(bound) < 1e-12 and abs(value) < 1e-12:
        return 0.0
    return (bound - value) / max(abs(bound), 1e-12)


def gap_to_reference(value: float, reference: float) -> float:
    """Relative shortfall against a reference value (e.g. the exact optimum or a best-known value).

    ``(reference - value) / max(|reference|, 1e-12)``; negative when ``value`` beats the reference.
    """
    if abs(reference) < 1e-12 and abs(value) < 1e-12:
        return 0.0
    return (reference - value) / max(abs(reference), 1e-12)


#: Absolute difference below which a value and a bound meet whatever their scale (float dust around 0).
MEETS_ABS_FLOOR = 1e-12


def meets(value: float, bound: float, tol: float = OPTIMALITY_TOL) -> bool:
    """True when ``value`` and ``bound`` agree within the relative tolerance ``tol``:
    ``|bound - value| <= tol * max(|bound|, |value|)``, or ``|bound - value| <= 1e-12`` (:data:`MEETS_ABS_FLOOR`).

    Relative at every scale: an instance whose rewards are all about ``1e-9`` is certified like the same
    instance with rewards about 1 (a tolerance relative to ``max(1, |bound|)`` would call any answer of it
    optimal).
    """
    diff = abs(bound - value)
    return diff <= tol * max(abs(bound), abs(value)) or diff <= MEETS_ABS_FLOOR


def rpcb(reward: float, length: float) -> float:
    """Reward per consumed budget: total reward / total length of all tours (0 when nothing is travelled)."""
    return reward / length if length > 0 and math.isfinite(length) else 0.0
