"""Seeded instance generators and the writer of instance sets.

Every generator takes one ``seed`` and draws everything from ``numpy.random.default_rng(seed)`` (PCG64) in a
fixed order, so the same seed gives the same instance on every machine and numpy version that keeps the
PCG64 stream (the tests pin a few values so a stream change is caught). :func:`incidents` also runs
scikit-learn's K-Means, pinned to one thread; see its docstring for what that guarantees.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .exceptions import InvalidParameterError
from .instance import Instance
from .params import check_int


def _rng(seed: int) -> np.random.Generator:
    check_int("seed", seed, 0, numpy=True)
    return np.random.default_rng(int(seed))


#: The most agents or nodes one generated instance may have (its distance matrix is dense, (M+N)^2 floats).
MAX_LOCATIONS = 100_000


def _check_count(label: str, v: Any, lo: int, hi: int | None = None) -> None:
    check_int(label, v, lo, numpy=True)
    if hi is not None and v > hi:
        raise InvalidParameterError(f"{label} must be at most {hi:,} (a dense distance matrix), got {v:,}")


def _check_range(label: str, r: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in r)
    except (TypeError, ValueError):
        raise InvalidParameterError(f"{label} must be a pair (low, high) of numbers, got {r!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 <= lo <= hi):
        raise InvalidParameterError(f"{label} must satisfy 0 <= low <= high (finite), got {r!r}")
    return lo, hi


def uniform(
    num_agents: int,
    num_nodes: int,
    seed: int = 0,
    *,
    reward_range: tuple[float, float] = (0.0, 1.0),
    budget_range: tuple[float, float] = (0.0, 2.0),
    name: str | None = None,
) -> Instance:
    """The GRIP paper's synthetic distribution.

    M + N points uniform in ``[0, 1]^2``; M of them, chosen at random, are the agents' depots (agent j starts
    and ends at depot j); node rewards ``U[reward_range]``; budgets ``U[budget_range]``. Unreachable nodes are
    common with small budgets: :meth:`Instance.diagnostics` lists them, :func:`mssbcr.solve` reports them.

    Draw order from ``default_rng(seed)``: the ``(M + N, 2)`` points, a permutation of them (the first M are
    depots, the rest nodes, in permutation order), the N rewards, the M budgets. The default name is
    ``uniform_M<M>_N<N>_s<seed>``.

    >>> inst = uniform(num_agents=2, num_nodes=10, seed=1)
    >>> inst.num_agents, inst.num_nodes, inst.name
    (2, 10, 'uniform_M2_N10_s1')
    """
    _check_count("num_agents", num_agents, 1, MAX_LOCATIONS)
    _check_count("num_nodes", num_nodes, 0, MAX_LOCATIONS)
    reward_range = _check_range("reward_range", reward_range)
    budget_range = _check_range("budget_range", budget_range)
    rng = _rng(seed)
    pts = rng.random((num_agents + num_nodes, 2))
    perm = rng.permutation(num_agents + num_nodes)
    depots = pts[perm[:num_agents]]
    nodes = pts[perm[num_agents:]]
    rewards = rng.uniform(reward_range[0], reward_range[1], size=num_nodes)
    budgets = rng.uniform(budget_range[0], budget_range[1], size=num_agents)
    return Instance(
        depots=depots,
        nodes=nodes,
        rewards=rewards,
        budgets=budgets,
        name=name or f"uniform_M{num_agents}_N{num_nodes}_s{seed}",
    )


# ---------------------------------------------------------------------------------------------- incidents
def cities() -> tuple[str, ...]:
    """Names of the cities :func:`incidents` can use (the shipped ``instances/cities/*.csv.gz``)."""
    from .datasets import cities as _cities

    return _cities()


def normalised_points(city: str) -> np.ndarray:
    """``(P, 2)`` incident coordinates of ``city`` mapped to ``[0, 1]^2`` with the aspect ratio kept.

    Longitude/latitude are first projected to a local plane, ``x = lon * cos(mean lat)``, ``y = lat``
    (equirectangular around the city's mean latitude); then the bounding box is shifted to the origin and
    scaled by its longer side, so that side spans exactly ``[0, 1]`` and the other ``[0, h]`` with
    ``h <= 1``. The frame is the whole city's, whatever subsample :func:`incidents` takes.
    """
    from .datasets import city_points

    latlon = city_points(city)
    lat, lon = latlon[:, 0], latlon[:, 1]
    xy = np.column_stack([lon * math.cos(math.radians(float(lat.mean()))), lat])
    xy -= xy.min(axis=0)
    span = float(xy.max())
    if span > 0:
        xy /= span
    return xy


def _distinct(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The distinct rows of ``(P, 2)`` ``points`` (sorted by x, then y) and how often each occurs."""
    flat = np.ascontiguousarray(points, dtype=np.float64).view(np.complex128).ravel()
    u, counts = np.unique(flat, return_counts=True)
    return np.column_stack([u.real, u.imag]), counts.astype(np.int64)


def _cluster(locations: np.ndarray, counts: np.ndarray, k: int, random_state: int) -> tuple[np.ndarray, np.ndarray]:
    """K-Means centres ``(k, 2)`` and cluster sizes ``(k,)`` (int64) of points given as distinct
    ``locations`` ``(L, 2)`` with multiplicities ``counts`` ``(L,)`` (see :func:`_distinct`).

    Incident data repeat locations a lot (blurred to the hundred block or intersection: about 18,000
    distinct locations among Toronto's 198,409 points), so K-Means runs on the distinct locations weighted
    by their multiplicity. That is the same algorithm and objective as on the raw points (k-means++ draws
    with probability proportional to weight x squared distance, each Lloyd step takes weighted means),
    though not the same random draws, and 3 to 30 times faster. One thread, so that results do not depend
    on the core count.
    """
    from sklearn.cluster import KMeans
    from threadpoolctl import threadpool_limits

    km = KMeans(n_clusters=k, init="k-means++", n_init=1, max_iter=300, tol=1e-4, random_state=random_state)
    with threadpool_limits(limits=1):
        labels = km.fit_predict(locations, sample_weight=counts.astype(np.float64))
    sizes = np.bincount(labels, weights=counts, minlength=k)
    return np.asarray(km.cluster_centers_, dtype=np.float64), np.rint(sizes).astype(np.int64)


def incidents(
    city: str,
    num_agents: int,
    num_nodes: int,
    seed: int = 0,
    *,
    budget_range: tuple[float, float] = (0.0, 2.0),
    max_points: int | None = None,
    name: str | None = None,
) -> Instance:
    """The GRIP paper's real-world construction on a city's incident points.

    1. The city's points are normalised to ``[0, 1]^2`` keeping the aspect ratio (:func:`normalised_points`).
    2. With ``max_points`` set and smaller than the city's P points, a seeded uniform subsample of
       ``max_points`` of them (without replacement, file order kept) is used; ``None`` (default) uses all
       points, as the paper does (P is 27,760 for los_angeles and about 200,000 for the other cities).
    3. K-Means (scikit-learn, k-means++ init, one run, ``random_state`` drawn from the seed) splits the points
       used into M + N clusters; each cluster's size (number of incidents) is its reward.
    4. M of the centres, chosen at random, are the depots (agent j starts and ends at depot j); the other N
       centres are the nodes, in that random order. Budgets are ``U[budget_range]`` as in :func:`uniform`.

    So the node rewards plus the M depot clusters' sizes add up to the number of points used. Draw order from
    ``default_rng(seed)``: the subsample (only when one is taken), the K-Means ``random_state``, the
    permutation of the centres, the M budgets. K-Means runs on one thread (parallel reductions would make
    the centres depend on the core count); results are identical for a given numpy / scikit-learn version,
    while another BLAS build may change centres in the last bits. The default name is
    ``<city>_M<M>_N<N>_s<seed>`` (plus ``_p<max_points>`` when subsampling).

    Time per instance on one core of a busy shared 2-core machine (scikit-learn 1.9, points already
    loaded, all points): ``<5, 50>`` 0.1-0.9 s; ``<10, 500>`` 0.8-2.4 s for los_angeles, seattle and
    toronto, 4-8 s for denver (56,528 distinct locations, the most). ``max_points=20_000``: 0.1-0.2 s and
    0.5-1.0 s.
    """
    _check_count("num_agents", num_agents, 1, MAX_LOCATIONS)
    _check_count("num_nodes", num_nodes, 0, MAX_LOCATIONS)
    budget_range = _check_range("budget_range", budget_range)
    if max_points is not None:
        _check_count("max_points", max_points, 1)
    rng = _rng(seed)
    k = num_agents + num_nodes
    centres, sizes, subsample = _clustered(city, k, rng, max_points)
    perm = rng.permutation(k)
    budgets = rng.uniform(budget_range[0], budget_range[1], size=num_agents)
    default = f"{city}_M{num_agents}_N{num_nodes}_s{seed}" + (f"_p{max_points}" if subsample else "")
    return Instance(
        depots=centres[perm[:num_agents]],
        nodes=centres[perm[num_agents:]].reshape(-1, 2),
        rewards=sizes[perm[num_agents:]].astype(np.float64),
        budgets=budgets,
        name=name or default,
    )


def _clustered(
    city: str, k: int, rng: np.random.Generator, max_points: int | None
) -> tuple[np.ndarray, np.ndarray, bool]:
    """Steps 1-3 of :func:`incidents`: ``(centres (k, 2), sizes (k,), whether a subsample was taken)``."""
    if not isinstance(city, str) or city not in cities():
        known = ", ".join(cities()) or "(none shipped)"
        raise InvalidParameterError(f"city must be one of {known}, got {city!r}")
    xy = normalised_points(city)
    subsample = max_points is not None and max_points < xy.shape[0]
    if subsample:
        xy = xy[np.sort(rng.choice(xy.shape[0], size=max_points, replace=False))]
    locations, counts = _distinct(xy)
    distinct = locations.shape[0]
    if distinct < k:
        used = f"{city} with max_points = {max_points}" if subsample else city
        raise InvalidParameterError(
            f"num_agents + num_nodes = {k} clusters need at least {k} distinct points, but {used} has {distinct}"
        )
    centres, sizes = _cluster(locations, counts, k, int(rng.integers(0, 2**31 - 1)))
    return centres, sizes, subsample


def incident_clusters(
    city: str, num_clusters: int, seed: int = 0, *, max_points: int | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(centres (k, 2), sizes (k,))`` of the K-Means step of :func:`incidents`, before depots are chosen.

    ``incidents(city, M, N, seed, max_points=...)`` uses exactly these for ``k = M + N`` (same seed, same
    draws), and ``sizes.sum()`` is the number of points used.
    """
    _check_count("num_clusters", num_clusters, 1)
    if max_points is not None:
        _check_count("max_points", max_points, 1)
    centres, sizes, _ = _clustered(city, num_clusters, _rng(seed), max_points)
    return centres, sizes


# ---------------------------------------------------------------------------------------------- sets
def generate(
    kind: str,
    num_agents: int,
    num_nodes: int,
    seed: int = 0,
    *,
    budget_range: tuple[float, float] = (0.0, 2.0),
    max_points: int | None = None,
) -> Instance:
    """One instance of ``kind``: ``"uniform"`` (:func:`uniform`) or a city name (:func:`incidents`)."""
    if kind == "uniform":
        if max_points is not None:
            raise InvalidParameterError(f"max_points applies to city instances only, got {max_points!r} for uniform")
        return uniform(num_agents, num_nodes, seed, budget_range=budget_range)
    if isinstance(kind, str) and kind in cities():
        return incidents(kind, num_agents, num_nodes, seed, budget_range=budget_range, max_points=max_points)
    raise InvalidParameterError(f"kind must be 'uniform' or a city ({', '.join(cities())}), got {kind!r}")


def write_set(
    folder: str | Path,
    kind: str,
    sizes: Iterable[tuple[int, int]],
    count: int,
    seed: int = 0,
    *,
    budget_range: tuple[float, float] = (0.0, 2.0),
    max_points: int | None = None,
) -> list[Path]:
    """Write ``count`` instances of each size ``(M, N)`` as ``mssbcr.instance.v1`` JSON into ``folder``.

    Instance ``k = 0..count-1`` of every size uses seed ``seed + k``; its file is ``<folder>/<name>.json``
    with the generator's default name, ``<kind>_M<M>_N<N>_s<seed + k>`` (plus ``_p<max_points>`` for a
    subsampled city), e.g. ``uniform_M5_N50_s3.json``: a set is rebuilt byte-identically and files of
    different sizes, kinds or seeds never collide. Existing files of the same name are overwritten. Returns
    the paths in writing order (size by size, then seed). Everything is validated before the first write.
    """
    from .io import write_instance

    if kind != "uniform" and kind not in cities():
        raise InvalidParameterError(f"kind must be 'uniform' or a city ({', '.join(cities())}), got {kind!r}")
    _check_count("count", count, 1)
    _rng(seed)  # validates seed
    _check_range("budget_range", budget_range)
    if max_points is not None:
        if kind == "uniform":
            raise InvalidParameterError(f"max_points applies to city instances only, got {max_points!r} for uniform")
        _check_count("max_points", max_points, 1)
    pairs: list[tuple[int, int]] = []
    for q, size in enumerate(sizes):
        if not isinstance(size, Sequence) or isinstance(size, str) or len(size) != 2:
            raise InvalidParameterError(f"sizes[{q}] must be a pair (num_agents, num_nodes), got {size!r}")
        _check_count(f"sizes[{q}] num_agents", size[0], 1, MAX_LOCATIONS)
        _check_count(f"sizes[{q}] num_nodes", size[1], 0, MAX_LOCATIONS)
        pairs.append((int(size[0]), int(size[1])))
    if not pairs:
        raise InvalidParameterError("sizes must hold at least one (num_agents, num_nodes) pair, got none")
    out = Path(folder)
    paths: list[Path] = []
    for m, n in pairs:
        for k in range(count):
            s = int(seed) + k
            inst = generate(kind, m, n, s, budget_range=budget_range, max_points=max_points)
            paths.append(write_instance(inst, out / f"{inst.name}.json"))
    return paths


__all__ = [
    "cities",
    "generate",
    "incident_clusters",
    "incidents",
    "normalised_points",
    "uniform",
    "write_set",
]
