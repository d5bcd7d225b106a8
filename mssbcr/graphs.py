"""Building instances on street graphs: :func:`build_from_graph` (behind :meth:`mssbcr.Instance.from_graph`)
and the test-grid generator :func:`street_grid`."""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import breadth_first_order, connected_components

from .exceptions import InvalidInstanceError, InvalidParameterError, shown
from .network import StreetNetwork, _asymmetry, _canonical, _sparse_arcs


def _first_unreachable(net: StreetNetwork, labels: list[Hashable]) -> str | None:
    """The message for a location that cannot be reached from another, as a row-by-row Dijkstra over the
    locations would find it first (sources in location order, then targets), or None when all locations lie
    in one strongly connected component."""
    if not labels:
        return None
    loc = net.locations
    g = net._graph()
    _, comp = connected_components(g, directed=True, connection="strong")
    if np.all(comp[loc] == comp[loc[0]]):
        return None
    reached = np.zeros(net.num_graph_nodes, dtype=bool)
    reached[breadth_first_order(g, int(loc[0]), directed=True, return_predecessors=False)] = True
    miss = np.flatnonzero(~reached[loc])
    if miss.size:  # location 0 misses some: its row is the first with a gap
        return f"graph node {labels[int(miss[0])]!r} cannot be reached from {labels[0]!r}"
    back = np.zeros(net.num_graph_nodes, dtype=bool)
    back[breadth_first_order(net._graph(transpose=True), int(loc[0]), directed=True, return_predecessors=False)] = True
    j = int(np.flatnonzero(~back[loc])[0])  # the first location that cannot reach location 0 (its first target)
    return f"graph node {labels[0]!r} cannot be reached from {labels[j]!r}"


def _classical_mds(dist: np.ndarray) -> np.ndarray:
    """2-D classical MDS embedding of a distance matrix (symmetrised); for drawing and features only."""
    d = 0.5 * (dist + dist.T)
    n = d.shape[0]
    if n == 1:
        return np.zeros((1, 2))
    j = np.eye(n) - 1.0 / n
    b = -0.5 * j @ (d**2) @ j
    w, v = np.linalg.eigh(b)
    order = np.argsort(w)[::-1][:2]
    x = v[:, order] * np.sqrt(np.maximum(w[order], 0.0))
    if x.shape[1] < 2:
        x = np.pad(x, ((0, 0), (0, 2 - x.shape[1])))
    return x


def _is_weight(w: Any) -> bool:
    number = isinstance(w, int | float | np.integer | np.floating) and not isinstance(w, np.bool_)
    return number and math.isfinite(w) and w >= 0


def build_from_graph(
    graph: Any,
    depots: Sequence[Hashable],
    sites: Sequence[Hashable],
    rewards: Sequence[float] | Mapping[Hashable, float] | str,
    budgets: Sequence[float],
    starts: Sequence[int] | None = None,
    ends: Sequence[int] | None = None,
    weight: str = "weight",
    pos: str | Mapping[Hashable, Sequence[float]] | Any | None = "pos",
    name: str = "graph",
) -> dict[str, Any]:
    """The keyword arguments of :class:`~mssbcr.Instance` for :meth:`~mssbcr.Instance.from_graph`.

    ``graph`` is a networkx graph (``Graph``, ``DiGraph``, multigraphs: parallel edges keep the lightest; an
    edge without ``weight`` weighs 1.0; an undirected edge runs both ways), or a scipy sparse matrix whose
    entry ``(u, v)`` is the arc ``u -> v`` (then ``depots`` and ``sites`` are node indices, ``rewards`` a
    sequence or a mapping, ``pos`` a mapping, an ``(n, 2)`` array indexed by node, or None).

    Every location must reach every other one (one strongly connected component). Up to
    :data:`mssbcr.instance.DENSE_LIMIT` locations the instance gets the dense ``distances`` (one Dijkstra per
    location, exactly networkx's values) and, without positions, a classical-MDS embedding for coordinates;
    above it a :class:`StreetNetwork` and no dense matrix anywhere, and positions are required.
    """
    from . import instance as _instance

    matrix = sp.issparse(graph)
    locs = list(depots) + list(sites)
    D = len(depots)
    net, n = _network_of(graph, matrix, depots, sites, locs, weight)
    problem = _first_unreachable(net, locs)
    if problem is not None:
        raise InvalidInstanceError(problem)
    rew = _site_rewards(graph, matrix, sites, rewards)
    coords, missing_pos = _location_coords(graph, matrix, locs, pos, n, net.locations)
    L = len(locs)
    limit = _instance.DENSE_LIMIT
    common = dict(rewards=rew, budgets=budgets, starts=starts, ends=ends, name=name)
    if L <= limit:
        dist = net.all_pairs()
        if coords is None:
            coords = _classical_mds(dist)
        return dict(depots=coords[:D], nodes=coords[D:].reshape(-1, 2), distances=dist, **common)
    if coords is None:
        raise InvalidInstanceError(
            f"pos (node positions) is required above DENSE_LIMIT = {limit:,} locations, got {L:,} locations and "
            f"no positions ({missing_pos}): the fallback embedding needs the dense distance matrix"
        )
    return dict(depots=coords[:D], nodes=coords[D:].reshape(-1, 2), network=net, **common)


def _network_of(
    graph: Any, matrix: bool, depots: Sequence[Hashable], sites: Sequence[Hashable], locs: list[Hashable], weight: str
) -> tuple[StreetNetwork, int]:
    """The :class:`StreetNetwork` of a scipy matrix or a networkx graph with the locations on it, and the
    number of graph nodes; a depot or site that is not a node, or a bad weight, is an error naming it."""
    if matrix:
        n, rows, cols, w = _sparse_arcs(graph, weight)
        for label, group in (("depots", depots), ("sites", sites)):
            for k, v in enumerate(group):
                ok = isinstance(v, int | np.integer) and not isinstance(v, bool | np.bool_) and 0 <= v < n
                if not ok:
                    raise InvalidInstanceError(
                        f"{label}[{k}] = {shown(v)} is not a node of the graph (node indices 0..{n - 1})"
                    )
        node_of = np.array(locs, dtype=np.int64)  # checked above: graph node indices
        indptr, indices, data = _canonical(rows, cols, w, n)
        directed = _asymmetry(indptr, indices, data, n) is not None
        return StreetNetwork._from_canonical(indptr, indices, data, node_of, directed), n
    for label, group in (("depots", depots), ("sites", sites)):
        for k, v in enumerate(group):
            if v not in graph:
                raise InvalidInstanceError(f"{label}[{k}] = {v!r} is not a node of the graph")
    index = {v: i for i, v in enumerate(graph.nodes)}
    n = len(index)
    ru: list[int] = []
    cv: list[int] = []
    ws: list[float] = []
    for u, v, attrs in graph.edges(data=True):
        x = attrs.get(weight, 1.0)
        if not _is_weight(x):
            raise InvalidInstanceError(f"edge ({u!r}, {v!r}) {weight} must be finite and >= 0, got {x!r}")
        ru.append(index[u])
        cv.append(index[v])
        ws.append(float(x))
    directed = bool(graph.is_directed())
    rows = np.array(ru, dtype=np.int64)
    cols = np.array(cv, dtype=np.int64)
    w = np.array(ws, dtype=np.float64)
    if not directed:
        rows, cols, w = np.concatenate([rows, cols]), np.concatenate([cols, rows]), np.concatenate([w, w])
    indptr, indices, data = _canonical(rows, cols, w, n)
    node_of = np.array([index[v] for v in locs], dtype=np.int64)
    return StreetNetwork._from_canonical(indptr, indices, data, node_of, directed), n


def _site_rewards(
    graph: Any, matrix: bool, sites: Sequence[Hashable], rewards: Sequence[float] | Mapping[Hashable, float] | str
) -> list[float]:
    """The sites' rewards from a node attribute name, a mapping site -> reward, or a sequence."""
    if isinstance(rewards, str):
        if matrix:
            raise InvalidInstanceError(
                f"rewards must be a sequence or a mapping when graph is a sparse matrix (it has no node "
                f"attributes), got {rewards!r}"
            )
        rew = []
        for s in sites:
            if rewards not in graph.nodes[s]:
                raise InvalidInstanceError(f"site {s!r} has no attribute {rewards!r}")
            rew.append(float(graph.nodes[s][rewards]))
        return rew
    if isinstance(rewards, Mapping):
        rew = []
        for s in sites:
            if s not in rewards:
                raise InvalidInstanceError(f"rewards has no entry for site {s!r}")
            rew.append(float(rewards[s]))
        return rew
    return list(rewards)


def _location_coords(
    graph: Any, matrix: bool, locs: list[Hashable], pos: Any, n: int, node_of: np.ndarray
) -> tuple[np.ndarray | None, str | None]:
    """``(coordinates of the locations or None, why there are none)`` from ``pos`` (see
    :func:`build_from_graph`)."""
    if isinstance(pos, str):
        if matrix:
            return None, "a sparse matrix has no node attributes"
        lacking = next((v for v in locs if pos not in graph.nodes[v]), None)
        if lacking is None:
            return np.array([graph.nodes[v][pos] for v in locs], dtype=float), None
        return None, f"graph node {lacking!r} has no attribute {pos!r}"
    if pos is None:
        return None, "pos is None"
    if matrix and not isinstance(pos, Mapping):
        arr = np.asarray(pos, dtype=float)
        if arr.shape != (n, 2):
            raise InvalidInstanceError(f"pos must have one row per graph node ({n}, 2), got shape {arr.shape}")
        return arr[node_of], None
    return np.array([pos[v] for v in locs], dtype=float), None


# ------------------------------------------------------------------------------------- a test city
def street_grid(rows: int, cols: int, spacing: float = 1.0, jitter: float = 0.0, seed: int = 0) -> Any:
    """A Manhattan-like street grid as an undirected ``networkx.Graph``.

    Node ``r * cols + c`` sits at ``pos = (c * spacing, r * spacing)``, each coordinate moved by a uniform
    offset in ``[-jitter * spacing, jitter * spacing]`` (``0 <= jitter < 0.5``; seeded by ``seed``); it joins
    its right and lower neighbours by edges whose ``weight`` is their Euclidean length.
    """
    import networkx as nx

    from .params import check_int

    check_int("rows", rows, 1, numpy=True)
    check_int("cols", cols, 1, numpy=True)
    check_int("seed", seed, 0, numpy=True)
    if (
        isinstance(spacing, bool)
        or not isinstance(spacing, int | float | np.integer | np.floating)
        or not (math.isfinite(spacing) and spacing > 0)
    ):
        raise InvalidParameterError(f"spacing must be a finite number > 0, got {shown(spacing)}")
    if (
        isinstance(jitter, bool)
        or not isinstance(jitter, int | float | np.integer | np.floating)
        or not (0 <= jitter < 0.5)
    ):
        raise InvalidParameterError(f"jitter must be a number in [0, 0.5), got {shown(jitter)}")
    rows, cols, spacing, jitter = int(rows), int(cols), float(spacing), float(jitter)
    r, c = np.divmod(np.arange(rows * cols), cols)
    xy = np.stack([c * spacing, r * spacing], axis=1).astype(np.float64)
    if jitter > 0:
        xy += np.random.default_rng(seed).uniform(-jitter * spacing, jitter * spacing, size=xy.shape)
    ids = np.arange(rows * cols).reshape(rows, cols)
    u = np.concatenate([ids[:, :-1].ravel(), ids[:-1, :].ravel()])
    v = np.concatenate([ids[:, 1:].ravel(), ids[1:, :].ravel()])
    d = xy[u] - xy[v]
    w = np.hypot(d[:, 0], d[:, 1])
    g = nx.Graph()
    g.add_nodes_from((int(i), {"pos": (float(x), float(y))}) for i, (x, y) in enumerate(xy.tolist()))
    g.add_edges_from(
        (int(a), int(b), {"weight": float(x)}) for a, b, x in zip(u.tolist(), v.tolist(), w.tolist(), strict=True)
    )
    return g
