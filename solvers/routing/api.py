"""Typed Python API over the numba routing kernels (:mod:`solvers.routing.kernel`).

Every function takes ``dist`` (an ``(L, L)`` float64 matrix, any, asymmetric allowed), the ``start`` and
``end`` location indices and a tour as location indices without depots. An empty tour has length 0.0
(idle agent), even when ``start != end``. Inputs are checked cheaply (shapes, index ranges); a location
listed twice is not detected here (the checker :func:`mssbcr.evaluate` does that for solutions).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from mssbcr.exceptions import InvalidParameterError
from mssbcr.params import check_choice, check_int
from mssbcr.solution import tour_length as checker_length
from mssbcr.solution import within_budget

from . import kernel as _k

BUILD_METHODS = {"cheapest": _k.CHEAPEST, "farthest": _k.FARTHEST, "nearest": _k.NEAREST}

IntArrayLike = np.ndarray | Sequence[int]


def _dist(dist: Any) -> np.ndarray:
    d = np.asarray(dist, dtype=np.float64)
    if d.ndim != 2 or d.shape[0] != d.shape[1]:
        raise InvalidParameterError(f"dist must be a square 2-D matrix, got shape {d.shape}")
    if not d.flags.c_contiguous:
        d = np.ascontiguousarray(d)
    if d.flags.writeable:
        # one compiled specialisation for every caller: numba types read-only arrays separately, and
        # Instance.dist is read-only, so hand the kernels a read-only view of writable matrices too
        d = d.view()
        d.setflags(write=False)
    return d


def _index(name: str, v: Any, L: int) -> int:
    if isinstance(v, bool) or not isinstance(v, int | np.integer) or not 0 <= int(v) < L:
        raise InvalidParameterError(f"{name} must be a location index in [0, {L - 1}], got {v!r}")
    return int(v)


def _locs(name: str, tour: Any, L: int) -> np.ndarray:
    t = np.asarray(tour)
    if t.size == 0:
        return np.empty(0, dtype=np.int64)
    if t.ndim != 1 or not np.issubdtype(t.dtype, np.integer):
        raise InvalidParameterError(f"{name} must be a 1-D array of integer location indices, got {tour!r:.80}")
    t = np.ascontiguousarray(t, dtype=np.int64)
    if not t.flags.writeable:
        t = t.copy()  # keep to the one (writable) compiled specialisation
    lo, hi = int(t.min()), int(t.max())
    if lo < 0 or hi >= L:
        bad = lo if lo < 0 else hi
        raise InvalidParameterError(f"{name} holds location {bad}, outside [0, {L - 1}]")
    return t


def _args(dist: Any, start: Any, end: Any, tour: Any, name: str = "tour") -> tuple[np.ndarray, int, int, np.ndarray]:
    d = _dist(dist)
    L = d.shape[0]
    return d, _index("start", start, L), _index("end", end, L), _locs(name, tour, L)


def is_symmetric(dist: Any) -> bool:
    """True when ``dist`` equals its transpose exactly (the kernels are exact either way)."""
    return bool(_k.is_symmetric_nb(_dist(dist)))


def tour_length(dist: Any, start: int, end: int, tour: IntArrayLike) -> float:
    """Length of ``start -> tour -> end``; 0.0 for an empty tour."""
    d, s, e, t = _args(dist, start, end, tour)
    return float(_k.tour_length_nb(d, s, e, t))


def _improve(
    d: np.ndarray, s: int, e: int, t: np.ndarray, which: str, max_iter: int | None
) -> tuple[np.ndarray, float]:
    if t.size < 2:
        return t.copy(), float(_k.tour_length_nb(d, s, e, t))
    r = _k.make_route_nb(s, e, t)
    m = r.shape[0]
    if which == "two_opt":
        _k.two_opt_route_nb(d, r, m)
    elif which == "or_opt":
        _k.or_opt_route_nb(d, r, m)
    else:
        _k.improve_route_nb(d, r, m, -1 if max_iter is None else int(max_iter))
    out = r[1 : m - 1].copy()
    return out, float(_k.tour_length_nb(d, s, e, out))


def improve_tour(
    dist: Any, start: int, end: int, tour: IntArrayLike, max_iter: int | None = None
) -> tuple[np.ndarray, float]:
    """2-opt and or-opt (segments of 1..3, both orientations) alternated to a local optimum.

    ``max_iter`` caps the number of improving rounds (``None``: until no move improves). Returns
    ``(tour, length)``; the length never exceeds the input's.
    """
    check_int("max_iter", max_iter, 0, none=True)
    d, s, e, t = _args(dist, start, end, tour)
    return _improve(d, s, e, t, "both", max_iter)


def two_opt(dist: Any, start: int, end: int, tour: IntArrayLike) -> tuple[np.ndarray, float]:
    """2-opt (segment reversal, exact on asymmetric matrices) to a local optimum: ``(tour, length)``."""
    d, s, e, t = _args(dist, start, end, tour)
    return _improve(d, s, e, t, "two_opt", None)


def or_opt(dist: Any, start: int, end: int, tour: IntArrayLike) -> tuple[np.ndarray, float]:
    """Or-opt (move a segment of 1..3 nodes, either orientation) to a local optimum: ``(tour, length)``."""
    d, s, e, t = _args(dist, start, end, tour)
    return _improve(d, s, e, t, "or_opt", None)


def build_tour(
    dist: Any, start: int, end: int, locs: IntArrayLike, method: str = "cheapest", improve: bool = True
) -> tuple[np.ndarray, float]:
    """A tour through all of ``locs``: ``"cheapest"``, ``"farthest"`` or ``"nearest"`` insertion, then
    :func:`improve_tour` if ``improve``. Returns ``(tour, length)``."""
    check_choice("method", method, BUILD_METHODS)
    d, s, e, t = _args(dist, start, end, locs, "locs")
    tour = _k.build_tour_nb(d, s, e, t, BUILD_METHODS[method])
    if improve:
        return _improve(d, s, e, tour, "both", None)
    return tour, float(_k.tour_length_nb(d, s, e, tour))


def best_insertion(dist: Any, start: int, end: int, tour: IntArrayLike, loc: int) -> tuple[int, float]:
    """Cheapest place for ``loc``: ``(p, delta)`` with ``p`` = insert before ``tour[p]`` (``p == len(tour)``:
    after the last) and ``delta`` the added length; into an empty tour ``d[start, loc] + d[loc, end]``."""
    d, s, e, t = _args(dist, start, end, tour)
    x = _index("loc", loc, d.shape[0])
    p, c = _k.best_insertion_nb(d, s, e, t, t.shape[0], x)
    return int(p), float(c)


def insertion_costs(
    dist: Any, start: int, end: int, tour: IntArrayLike, locs: IntArrayLike
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`best_insertion` for every location in ``locs``: ``(positions int64, deltas float64)``."""
    d, s, e, t = _args(dist, start, end, tour)
    x = _locs("locs", locs, d.shape[0])
    pos = np.empty(x.shape[0], dtype=np.int64)
    delta = np.empty(x.shape[0], dtype=np.float64)
    _k.insertion_costs_nb(d, s, e, t, t.shape[0], x, pos, delta)
    return pos, delta


def removal_gains(dist: Any, start: int, end: int, tour: IntArrayLike) -> np.ndarray:
    """Length saved by removing each tour position (removing the only node saves the whole length)."""
    d, s, e, t = _args(dist, start, end, tour)
    out = np.empty(t.shape[0], dtype=np.float64)
    if t.shape[0]:
        _k.removal_gains_nb(d, s, e, t, t.shape[0], out)
    return out


def trim_to_budget(
    dist: Any, start: int, end: int, tour: IntArrayLike, rewards: Any, budget: float
) -> tuple[np.ndarray, float]:
    """Drop nodes from ``start -> tour -> end`` until it is within ``budget``; returns ``(tour, length)``.

    ``rewards[p]`` is the reward of ``tour[p]`` (one finite value per position). While the tour's length,
    summed as the checker sums it (:func:`mssbcr.solution.tour_length`), breaks the checker's budget rule
    (:func:`mssbcr.within_budget`), the position with the smallest ``reward / saving`` is removed, where the
    saving is :func:`removal_gains`'s exact local arc difference ``d[u, x] + d[x, w] - d[u, w]`` on ``dist``
    as given (asymmetric or non-metric alike; the only node saves the whole length). A saving ``<= 0`` (a
    non-metric detour) sorts last; ties go to the earliest position. The remaining nodes keep their order, so
    a tour already within budget comes back as it was, and the empty tour (length 0) always fits. The returned
    length is the checker's sum for the returned tour. Re-ordering the tour first is the caller's choice
    (:func:`improve_tour`).
    """
    d, s, e, t = _args(dist, start, end, tour)
    r = np.asarray(rewards, dtype=np.float64)
    if r.shape != t.shape or not np.all(np.isfinite(r)):
        raise InvalidParameterError(
            f"rewards must hold one finite reward per tour position ({t.shape[0]}), got {rewards!r:.80}"
        )
    b = float(budget)
    length = checker_length(d, s, e, t)
    while t.shape[0] and not within_budget(length, b):
        out = np.empty(t.shape[0], dtype=np.float64)
        _k.removal_gains_nb(d, s, e, t, t.shape[0], out)
        with np.errstate(divide="ignore", invalid="ignore"):
            score = np.where(out > 0, r / np.where(out > 0, out, 1.0), np.inf)
        p = int(np.argmin(score))  # the first minimum; all infinite: position 0
        t = np.delete(t, p)
        r = np.delete(r, p)
        length = checker_length(d, s, e, t)
    return t, length
