"""The problem data: nodes with rewards, depots, and agents with their own depots and budgets.

Locations are indexed *depots first, then nodes*: location ``k < D`` is depot ``k`` and location ``D + i`` is
node ``i``. Every distance matrix in the toolkit (:attr:`Instance.dist`) uses that order.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from .exceptions import InstanceTooLargeError, InvalidInstanceError, shown


class InstanceWarning(UserWarning):
    """Legal but suspicious instance data (an agent that cannot reach its end depot, an unreachable node),
    reported by :func:`mssbcr.solve` and :func:`mssbcr.read_instance`; building an :class:`Instance` is silent
    (see :meth:`Instance.diagnostics`)."""


#: The methods that work above :data:`DENSE_LIMIT` (named in refusals).
SCALABLE = ("insertion", "city")


class Agent(NamedTuple):
    """One agent's view: indices into ``Instance.depots`` and its route-length budget."""

    start: int
    end: int
    budget: float


#: Coordinates are at most this large in absolute value, so that no Euclidean distance overflows.
MAX_COORDINATE = 1e150

#: The most locations (depots + nodes) for which :attr:`Instance.dist` builds the dense matrix implicitly
#: (5,000 locations: 200 MB). Above it distances come from :meth:`Instance.legs`, :meth:`Instance.neighbours`
#: and :meth:`Instance.depot_distances`; the methods that need a dense matrix refuse such instances by name.
DENSE_LIMIT = 5_000


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True)
    a.setflags(write=False)
    return a


def _ragged_row(name: str, value: Any) -> str | None:
    """The message for the first row of ``value`` whose length differs from row 0's, if any."""
    if not isinstance(value, list | tuple) or not value:
        return None

    def size(r: Any) -> str:
        if not isinstance(r, list | tuple | np.ndarray):
            return "a single number"
        return f"{len(r)} entr{'y' if len(r) == 1 else 'ies'}"

    sizes = [size(r) for r in value]
    for k, n in enumerate(sizes):
        if n != sizes[0]:
            return f"{name}[{k}] has {n} but {name}[0] has {sizes[0]}: every row must have the same length"
    return None


#: The largest float64; a Python int beyond it cannot become one (``float(10**400)`` raises OverflowError).
_FLOAT_MAX = float(np.finfo(np.float64).max)


def _first_non_number(value: Any, where: str, depth: int, huge: bool = False) -> tuple[str, str] | None:
    """``(path, problem)`` of the first entry of nested lists, ``depth`` levels deep, that is not a real number
    (a bool, text, None, a list where a number belongs, an int no float can hold), e.g.
    ``('nodes[2][0]', "must be a number, got '3.0'")``.

    ``np.asarray`` would read ``"3"`` as 3.0 and ``True`` as 1.0, so a mistyped file would pass silently.
    The walk stops ``depth`` levels down, so a list nested thousands of levels deep is one message, not a
    RecursionError. Ints too large for a float are looked for only with ``huge`` (after ``np.asarray`` raised
    OverflowError), which keeps the common path a type check.
    """
    if not isinstance(value, list | tuple | np.ndarray | str | bytes) and (
        hasattr(value, "__array__") or hasattr(value, "__iter__")
    ):
        try:
            value = np.asarray(value)  # a range, a pandas Series, a tensor, ...
        except (TypeError, ValueError, OverflowError, RecursionError):
            return where, f"must be a number or a list of numbers, got {shown(value)}"
    if isinstance(value, np.ndarray):
        if value.dtype.kind in "iuf":
            return None
        value = value.tolist()
    if isinstance(value, list | tuple):
        if depth == 0:  # one level too deep: a row of numbers gets the shape message, anything deeper stops here
            if all(isinstance(v, int | float) for v in value):
                return None
            return where, f"must be a number, got {shown(value)}"
        if not huge and all(type(v) is float or type(v) is int for v in value):
            return None  # the common case, fast
        for k, v in enumerate(value):
            found = _first_non_number(v, f"{where}[{k}]", depth - 1, huge)
            if found is not None:
                return found
        return None
    if isinstance(value, bool | np.bool_) or not isinstance(value, int | float | np.integer | np.floating):
        return where, f"must be a number, got {shown(value)}"
    if isinstance(value, int) and not -_FLOAT_MAX <= value <= _FLOAT_MAX:
        return where, f"must be finite, got {shown(value)}, beyond the largest float (1.8e308)"
    return None


def _float_array(name: str, value: Any, ndim: int, item: Any = None) -> np.ndarray:
    """``value`` as a float64 array of ``ndim`` dimensions, every entry a finite real number.

    ``item(i)`` names entry ``i`` of a 1-D array in messages (default ``name[i]``).
    """

    def fail(found: tuple[str, str]) -> InvalidInstanceError:
        where, problem = found
        if item is not None and where.startswith(f"{name}[") and where.count("[") == 1:
            where = item(int(where[len(name) + 1 : -1]))
        return InvalidInstanceError(f"{where} {problem}")

    found = _first_non_number(value, name, ndim)
    if found is not None:
        raise fail(found)
    raw = value
    try:
        arr = np.asarray(raw, dtype=np.float64)
    except OverflowError as exc:  # an int beyond the largest float: name it
        found = _first_non_number(value, name, ndim, huge=True)
        if found is not None:
            raise fail(found) from exc
        raise InvalidInstanceError(f"{name} must be numeric, got {shown(value)}") from exc
    except (TypeError, ValueError) as exc:
        ragged = _ragged_row(name, value)
        raise InvalidInstanceError(ragged or f"{name} must be numeric, got {shown(value)}") from exc
    if ndim == 2 and arr.size == 0 and arr.ndim < 2:
        arr = arr.reshape(0, 2)
    if arr.ndim != ndim:
        raise InvalidInstanceError(f"{name} must be a {ndim}-D array, got shape {arr.shape}")
    bad = np.argwhere(~np.isfinite(arr))
    if bad.size:
        idx = tuple(int(i) for i in bad[0])
        if ndim == 1:
            where = item(idx[0]) if item is not None else f"{name}[{idx[0]}]"
        else:
            where = f"{name}[{idx[0]}][{idx[1]}]"
        raise InvalidInstanceError(f"{where} must be finite, got {arr[idx]}")
    return arr


def _int_array(name: str, value: Any, length: int, upper: int, what: str) -> np.ndarray:
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, OverflowError, RecursionError):  # ragged, or nested beyond numpy
        raise InvalidInstanceError(f"{name} must be one depot index per agent ({length}), got {shown(value)}") from None
    if arr.ndim != 1 or arr.shape[0] != length:
        raise InvalidInstanceError(f"{name} must have one entry per agent ({length}), got shape {arr.shape}")
    out = np.empty(length, dtype=np.int64)
    items = list(value) if isinstance(value, list | tuple) else arr.tolist()  # asarray would hide a bool
    for j, v in enumerate(items):
        number = isinstance(v, int | float | np.integer | np.floating) and not isinstance(v, bool | np.bool_)
        if number and isinstance(v, float | np.floating):
            number = float(v).is_integer()  # float(huge int) would overflow: ints are compared as ints
        if not number:
            raise InvalidInstanceError(f"agents[{j}].{what} must be an integer depot index, got {shown(v)}")
        if not 0 <= int(v) < upper:
            raise InvalidInstanceError(
                f"agents[{j}].{what} must be a depot index in [0, {upper - 1}], got {shown(int(v))}"
            )
        out[j] = int(v)
    return out


def _checked_distances(value: Any, D: int, L: int) -> np.ndarray:
    """``value`` as :attr:`Instance.distances`: read-only, ``(L, L)``, finite, >= 0, zero diagonal."""
    dist = _float_array("distances", value, 2)
    if dist.shape[0] != dist.shape[1]:
        raise InvalidInstanceError(f"distances must be a square matrix, got shape {dist.shape}")
    if dist.shape[0] != L:
        raise InvalidInstanceError(f"distances must be ({L}, {L}) for {D} depots + {L - D} nodes, got {dist.shape}")
    if (neg2 := np.argwhere(dist < 0)).size:
        a, b = (int(v) for v in neg2[0])
        raise InvalidInstanceError(f"distances[{a}][{b}] must be >= 0, got {dist[a, b]}")
    if (diag := np.flatnonzero(np.diag(dist) != 0)).size:
        k = int(diag[0])
        raise InvalidInstanceError(f"distances[{k}][{k}] must be 0 (diagonal), got {dist[k, k]}")
    return _readonly(dist)


def _check_network(network: Any, dist: np.ndarray | None, D: int, L: int) -> None:
    """:attr:`Instance.network`: a StreetNetwork placing the ``L`` locations, and no explicit matrix beside it."""
    from .network import StreetNetwork

    if not isinstance(network, StreetNetwork):
        raise InvalidInstanceError(f"network must be a StreetNetwork, got {shown(network)}")
    if dist is not None:
        raise InvalidInstanceError("network and distances are exclusive: give one of them, got both")
    if network.num_locations != L:
        raise InvalidInstanceError(
            f"network must place {L} locations ({D} depots + {L - D} nodes), got {network.num_locations}"
        )


@dataclass(frozen=True, eq=False)
class Instance:
    """An MSS-BCR instance. Immutable; arrays are read-only; validated at construction.

    Parameters
    ----------
    depots:
        ``(D, 2)`` depot coordinates, each at most :data:`MAX_COORDINATE` (1e150) in absolute value so that no
        distance overflows (so are the nodes').
    nodes:
        ``(N, 2)`` candidate node coordinates.
    rewards:
        ``(N,)`` non-negative node rewards with a finite total.
    budgets:
        ``(M,)`` non-negative route-length budgets, one per agent.
    starts:
        ``(M,)`` start depot index of each agent. Defaults to ``0..M-1`` when ``D == M`` and to all zeros when
        ``D == 1``; otherwise it is required.
    ends:
        ``(M,)`` end depot index of each agent; defaults to ``starts`` (closed tours).
    distances:
        Optional explicit ``(D+N, D+N)`` distance matrix, locations ordered depots then nodes: square,
        finite, non-negative, zero diagonal (it need not be symmetric). ``None`` means Euclidean distances
        on the coordinates (or shortest paths on ``network``).
    network:
        Optional :class:`mssbcr.network.StreetNetwork`: a sparse street graph and the graph node of each
        location; distances are its exact shortest paths, computed where needed (neighbour lists, depot rows,
        any other leg on demand). Built by :meth:`from_graph` above :data:`DENSE_LIMIT` locations; exclusive
        with ``distances``.
    name:
        A label carried into results and files.

    Notes
    -----
    An agent whose tour is empty stays at its depot and travels 0, even when its start and end depots
    differ; so the all-empty solution is always feasible. An agent that serves at least one node travels
    start depot -> nodes -> end depot.
    """

    depots: np.ndarray
    nodes: np.ndarray
    rewards: np.ndarray
    budgets: np.ndarray
    starts: np.ndarray = None  # type: ignore[assignment]  # None: depot j; an array once validated
    ends: np.ndarray = None  # type: ignore[assignment]  # None: the starts; an array once validated
    distances: np.ndarray | None = None
    name: str = "instance"
    network: Any = None

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        if not isinstance(self.name, str):
            raise InvalidInstanceError(f"name must be a string, got {shown(self.name)}")
        depots = _float_array("depots", self.depots, 2)
        nodes = _float_array("nodes", self.nodes, 2)
        for label, arr in (("depots", depots), ("nodes", nodes)):
            if arr.shape[1] != 2:
                raise InvalidInstanceError(f"{label} must have shape (n, 2), got {arr.shape}")
            big = np.argwhere(np.abs(arr) > MAX_COORDINATE)
            if big.size:
                a, b = (int(v) for v in big[0])
                raise InvalidInstanceError(
                    f"{label}[{a}][{b}] must be at most {MAX_COORDINATE:g} in absolute value (the distances "
                    f"would overflow), got {arr[a, b]:g}"
                )
        if depots.shape[0] == 0:
            raise InvalidInstanceError("depots must hold at least one depot, got none")
        rewards = _float_array("rewards", self.rewards, 1)
        if rewards.shape[0] != nodes.shape[0]:
            raise InvalidInstanceError(
                f"rewards must have one entry per node ({nodes.shape[0]}), got {rewards.shape[0]}"
            )
        neg = np.flatnonzero(rewards < 0)
        if neg.size:
            raise InvalidInstanceError(f"rewards[{neg[0]}] must be >= 0, got {rewards[neg[0]]}")
        with np.errstate(over="ignore"):
            total = float(rewards.sum())
        if not math.isfinite(total):
            raise InvalidInstanceError(
                f"rewards must add up to a finite total, got {rewards.size} rewards summing beyond the largest "
                "float (1.8e308)"
            )
        budgets = _float_array("budgets", self.budgets, 1, item=lambda j: f"agents[{j}].budget")
        M, D = budgets.shape[0], depots.shape[0]
        if M == 0:
            raise InvalidInstanceError("budgets must hold at least one agent, got none")
        neg = np.flatnonzero(budgets < 0)
        if neg.size:
            raise InvalidInstanceError(f"agents[{neg[0]}].budget must be finite and >= 0, got {budgets[neg[0]]}")
        if self.starts is None:
            if D == M:
                starts = np.arange(M, dtype=np.int64)
            elif D == 1:
                starts = np.zeros(M, dtype=np.int64)
            else:
                raise InvalidInstanceError(
                    f"starts is required when the number of depots ({D}) differs from the number of agents "
                    f"({M}) and is not 1"
                )
        else:
            starts = _int_array("starts", self.starts, M, D, "start")
        ends = starts.copy() if self.ends is None else _int_array("ends", self.ends, M, D, "end")
        L = D + nodes.shape[0]
        dist = None if self.distances is None else _checked_distances(self.distances, D, L)
        if self.network is not None:
            _check_network(self.network, dist, D, L)
        set_(self, "depots", _readonly(depots))
        set_(self, "nodes", _readonly(nodes))
        set_(self, "rewards", _readonly(rewards))
        set_(self, "budgets", _readonly(budgets))
        set_(self, "starts", _readonly(starts))
        set_(self, "ends", _readonly(ends))
        set_(self, "distances", dist)

    # ------------------------------------------------------------------ sizes and views
    @property
    def num_nodes(self) -> int:
        """N, the number of candidate nodes."""
        return int(self.nodes.shape[0])

    @property
    def num_depots(self) -> int:
        """D, the number of depots."""
        return int(self.depots.shape[0])

    @property
    def num_agents(self) -> int:
        """M, the number of agents."""
        return int(self.budgets.shape[0])

    @property
    def num_locations(self) -> int:
        """D + N, the size of :attr:`dist`."""
        return self.num_depots + self.num_nodes

    @property
    def agents(self) -> tuple[Agent, ...]:
        """One :class:`Agent` per agent, in agent order."""
        return tuple(
            Agent(int(s), int(e), float(b)) for s, e, b in zip(self.starts, self.ends, self.budgets, strict=True)
        )

    @property
    def coords(self) -> np.ndarray:
        """``(D+N, 2)`` coordinates of all locations, depots first."""
        return np.concatenate([self.depots, self.nodes], axis=0)

    @property
    def metric(self) -> str:
        """Where distances come from: ``"euclidean"`` (coordinates), ``"matrix"`` (``distances``) or
        ``"network"`` (shortest paths on ``network``)."""
        if self.distances is not None:
            return "matrix"
        return "network" if self.network is not None else "euclidean"

    @property
    def dense(self) -> bool:
        """Whether :attr:`dist` is available: an explicit matrix, or at most :data:`DENSE_LIMIT` locations."""
        return self.distances is not None or self.num_locations <= DENSE_LIMIT

    @cached_property
    def dist(self) -> np.ndarray:
        """``(D+N, D+N)`` read-only float64 distance matrix, depots first then nodes.

        Built on first use for at most :data:`DENSE_LIMIT` locations; above it (a city-scale instance) it is
        an :class:`~mssbcr.exceptions.InstanceTooLargeError`: use :meth:`legs`, :meth:`neighbours` and
        :meth:`depot_distances`, which never build it.
        """
        if self.distances is not None:
            return self.distances
        L = self.num_locations
        if L > DENSE_LIMIT:
            raise InstanceTooLargeError(
                f"{self.name} has {L:,} locations, above DENSE_LIMIT = {DENSE_LIMIT:,}: its dense distance matrix "
                f"({L * L * 8 / 1e9:.1f} GB) is not built; use a method that scales ({', '.join(SCALABLE)})"
            )
        if self.network is not None:
            d = self.network.all_pairs()
        else:
            c = self.coords
            diff = c[:, None, :] - c[None, :, :]
            d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        np.fill_diagonal(d, 0.0)
        d.setflags(write=False)
        return d

    def legs(self, a: Any, b: Any) -> np.ndarray:
        """Exact distances from locations ``a`` to locations ``b`` (int arrays of one shape, elementwise),
        without the dense matrix: read from :attr:`dist` when it is available, else from the coordinates
        (``sqrt(dx*dx + dy*dy)``, as :attr:`dist` computes them) or the street network's shortest paths."""
        a = np.asarray(a, dtype=np.int64)
        b = np.asarray(b, dtype=np.int64)
        if self.distances is not None or "dist" in self.__dict__:
            return np.asarray(self.dist[a, b], dtype=np.float64)
        if self.network is not None:
            return self.network.legs(a, b)
        c = self.coords
        dx = c[a, 0] - c[b, 0]
        dy = c[a, 1] - c[b, 1]
        out = np.sqrt(dx * dx + dy * dy)
        return np.where(a == b, 0.0, out)

    def depot_distances(self) -> tuple[np.ndarray, np.ndarray]:
        """``(out, back)``, each ``(D, N)``: ``out[k, i]`` the distance from depot ``k`` to node ``i``,
        ``back[k, i]`` from node ``i`` to depot ``k`` (shortest paths for a matrix or a network). Cached;
        ``D * N`` floats each, never the dense matrix for a Euclidean or network instance."""
        cached = self.__dict__.get("_depot_distances")
        if cached is not None:
            return cached
        D, N = self.num_depots, self.num_nodes
        if self.distances is not None:
            from scipy.sparse.csgraph import shortest_path

            out = shortest_path(self.dist, directed=True, indices=np.arange(D))[:, D:]
            back = shortest_path(self.dist.T, directed=True, indices=np.arange(D))[:, D:]
        elif self.network is not None:
            out, back = self.network.depot_rows(D)
        else:
            out = np.empty((D, N))
            for k in range(D):
                dx = self.nodes[:, 0] - self.depots[k, 0]
                dy = self.nodes[:, 1] - self.depots[k, 1]
                out[k] = np.sqrt(dx * dx + dy * dy)
            back = out
        same = back is out or np.shares_memory(back, out)
        out = _readonly(out)
        back = out if same else _readonly(back)
        object.__setattr__(self, "_depot_distances", (out, back))
        return out, back

    def neighbours(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(idx, d)``, each ``(N, min(k, N - 1))``: every node's nearest other nodes (node indices, nearest first,
        ties by index) and the exact distances to them, cached per ``k``: a ``cKDTree`` query (Euclidean), bounded
        Dijkstra (network) or a partial sort of each row (matrix)."""
        from .params import check_int

        check_int("k", k, 1)
        cache = self.__dict__.setdefault("_neighbours", {})
        if k in cache:
            return cache[k]
        N, D = self.num_nodes, self.num_depots
        kk = min(int(k), max(N - 1, 0))
        if kk == 0:
            idx, d = np.zeros((N, 0), dtype=np.int64), np.zeros((N, 0))
        elif self.distances is not None:
            sub = np.array(self.dist[D:, D:], dtype=np.float64)
            np.fill_diagonal(sub, np.inf)
            thr = np.partition(sub, kk - 1, axis=1)[:, kk - 1]  # the k-th smallest of each row
            idx = np.empty((N, kk), dtype=np.int64)
            d = np.empty((N, kk))
            for i in range(N):  # every entry up to the k-th value, by (distance, index): ties by index
                cand = np.flatnonzero(sub[i] <= thr[i])
                order = np.lexsort((cand, sub[i, cand]))[:kk]
                idx[i] = cand[order]
                d[i] = sub[i, cand[order]]
        elif self.network is not None:
            idx, d = self.network.neighbours(D, kk)
        else:
            from scipy.spatial import cKDTree

            tree = cKDTree(self.nodes)
            _, got = tree.query(self.nodes, k=kk + 1)
            got = np.asarray(got, dtype=np.int64).reshape(N, kk + 1)
            rows = np.arange(N)[:, None]  # below: drop each node itself (a duplicate point may come first)
            first = np.argsort(~(got != rows), axis=1, kind="stable")[:, :kk]
            idx = np.take_along_axis(got, first, axis=1)
            dx = self.nodes[idx, 0] - self.nodes[rows, 0]
            dy = self.nodes[idx, 1] - self.nodes[rows, 1]
            d = np.sqrt(dx * dx + dy * dy)
            order = np.lexsort((idx, d), axis=1)
            idx = np.take_along_axis(idx, order, axis=1)
            d = np.take_along_axis(d, order, axis=1)
        out = (_readonly(np.asarray(idx, dtype=np.int64)), _readonly(np.asarray(d, dtype=np.float64)))
        cache[k] = out
        return out

    def node_location(self, i: int) -> int:
        """Row/column of node ``i`` in :attr:`dist`."""
        return self.num_depots + int(i)

    def diagnostics(self) -> list[str]:
        """Human-readable findings about legal but suspicious data (reported as :class:`InstanceWarning` by
        :func:`mssbcr.solve` and :func:`mssbcr.read_instance`; building the instance does not warn).

        Shortest paths throughout (an explicit matrix may break the triangle inequality); ``O(M * N)`` time and
        memory per agent row, never the dense matrix of a Euclidean or network instance.
        """
        out: list[str] = []
        D = self.num_depots
        s, e = self.starts, self.ends
        dep_out, dep_back = self.depot_distances()  # (D, N) each
        if self.distances is not None:
            from scipy.sparse.csgraph import shortest_path

            depot_depot = shortest_path(self.dist, directed=True, indices=np.arange(D))[:, :D]
        elif self.network is not None:
            depot_depot = self.network.depot_depot(D)
        else:
            diff = self.depots[:, None, :] - self.depots[None, :, :]
            depot_depot = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        for j, a in enumerate(self.agents):
            if a.start != a.end and depot_depot[a.start, a.end] > a.budget:
                out.append(
                    f"{self.name}: agents[{j}].budget {a.budget:g} cannot reach its end depot {a.end} "
                    f"(distance {depot_depot[a.start, a.end]:g}); it can only stay idle"
                )
        if self.num_nodes:
            from .solution import budget_limit  # the checker's rule (solution imports this module)

            limits = budget_limit(self.budgets)
            reachable = np.zeros(self.num_nodes, dtype=bool)
            for j in range(self.num_agents):  # one (N,) row at a time: O(N) memory
                reachable |= dep_out[s[j]] + dep_back[e[j]] <= limits[j]
            bad = np.flatnonzero(~reachable)
            if bad.size:
                shown = ", ".join(str(int(i)) for i in bad[:10]) + (", ..." if bad.size > 10 else "")
                out.append(
                    f"{self.name}: {bad.size} node(s) cannot be reached by any agent within its budget (nodes {shown})"
                )
        return out

    # ------------------------------------------------------------------ variants and equality
    def replace(self, **changes: Any) -> Instance:
        """A validated copy with some fields changed (like ``dataclasses.replace``)."""
        return dataclasses.replace(self, **changes)

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Instance):
            return NotImplemented
        if self.name != other.name:
            return False
        pairs = [
            (self.depots, other.depots),
            (self.nodes, other.nodes),
            (self.rewards, other.rewards),
            (self.budgets, other.budgets),
            (self.starts, other.starts),
            (self.ends, other.ends),
        ]
        if (self.distances is None) != (other.distances is None):
            return False
        if self.distances is not None and other.distances is not None:
            pairs.append((self.distances, other.distances))
        if (self.network is None) != (other.network is None):
            return False
        if self.network is not None and not self.network == other.network:
            return False
        return all(a.shape == b.shape and np.array_equal(a, b) for a, b in pairs)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Instance(name={self.name!r}, N={self.num_nodes}, M={self.num_agents}, D={self.num_depots}, "
            f"distances={ {'matrix': 'explicit'}.get(self.metric, self.metric) })"
        )

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_graph(
        cls,
        graph: Any,
        depots: Sequence[Hashable],
        sites: Sequence[Hashable],
        rewards: Sequence[float] | Mapping[Hashable, float] | str,
        budgets: Sequence[float],
        starts: Sequence[int] | None = None,
        ends: Sequence[int] | None = None,
        weight: str = "weight",
        pos: str | Mapping[Hashable, Sequence[float]] | None = "pos",
        name: str = "graph",
    ) -> Instance:
        """Build an instance from a weighted networkx graph (e.g. a street network) or a scipy sparse matrix.

        Distances are shortest-path lengths (Dijkstra on ``weight``) between the graph nodes chosen as
        ``depots`` and ``sites``. ``rewards`` is a sequence aligned with ``sites``, a mapping site -> reward,
        or the name of a node attribute. Coordinates (only for plotting and learned features) come from the
        node attribute ``pos`` or a mapping; without them, a 2-D classical MDS embedding of the distance
        matrix is used (at most :data:`DENSE_LIMIT` locations). A site or depot that cannot reach, or be
        reached from, another is an error. Up to :data:`DENSE_LIMIT` locations the instance holds the dense
        ``distances``; above it a :class:`mssbcr.network.StreetNetwork` (no dense matrix is built). See
        :func:`mssbcr.graphs.build_from_graph` for the details (multigraphs, sparse matrices).
        """
        from .graphs import build_from_graph

        return cls(
            **build_from_graph(
                graph, depots, sites, rewards, budgets, starts=starts, ends=ends, weight=weight, pos=pos, name=name
            )
        )
