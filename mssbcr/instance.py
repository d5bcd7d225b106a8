"""The problem data: nodes with rewards, depots, and agents with their own depots and budgets.

Locations are indexed *depots first, then nodes*: location ``k < D`` is depot ``k`` and location ``D + i`` is
node ``i``. Every distance matrix in the toolkit (:attr:`Instance.dist`) uses that order.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from collections.abc import Hashable, Mapping, Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np

from .exceptions import InvalidInstanceError, shown


class InstanceWarning(UserWarning):
    """Legal but suspicious instance data (an agent that cannot reach its end depot, an unreachable node)."""


class Agent(NamedTuple):
    """One agent's view: indices into ``Instance.depots`` and its route-length budget."""

    start: int
    end: int
    budget: float


#: Coordinates are at most this large in absolute value, so that no Euclidean distance overflows.
MAX_COORDINATE = 1e150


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
        raise InvalidInstanceError(
            f"{name} must be one depot index per agent ({length}), got {shown(value)}"
        ) from None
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
        on the coordinates.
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
    starts: np.ndarray | None = None
    ends: np.ndarray | None = None
    distances: np.ndarray | None = None
    name: str = "instance"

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
            raise InvalidInstanceError(
                f"agents[{neg[0]}].budget must be finite and >= 0, got {budgets[neg[0]]}"
            )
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
        dist = None
        if self.distances is not None:
            dist = _float_array("distances", self.distances, 2)
            L = D + nodes.shape[0]
            if dist.shape[0] != dist.shape[1]:
                raise InvalidInstanceError(f"distances must be a square matrix, got shape {dist.shape}")
            if dist.shape[0] != L:
                raise InvalidInstanceError(
                    f"distances must be ({L}, {L}) for {D} depots + {nodes.shape[0]} nodes, got {dist.shape}"
                )
            neg2 = np.argwhere(dist < 0)
            if neg2.size:
                a, b = (int(v) for v in neg2[0])
                raise InvalidInstanceError(f"distances[{a}][{b}] must be >= 0, got {dist[a, b]}")
            diag = np.flatnonzero(np.diag(dist) != 0)
            if diag.size:
                k = int(diag[0])
                raise InvalidInstanceError(f"distances[{k}][{k}] must be 0 (diagonal), got {dist[k, k]}")
            dist = _readonly(dist)
        set_(self, "depots", _readonly(depots))
        set_(self, "nodes", _readonly(nodes))
        set_(self, "rewards", _readonly(rewards))
        set_(self, "budgets", _readonly(budgets))
        set_(self, "starts", _readonly(starts))
        set_(self, "ends", _readonly(ends))
        set_(self, "distances", dist)
        for message in self.diagnostics():
            warnings.warn(message, InstanceWarning, stacklevel=3)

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

    @cached_property
    def dist(self) -> np.ndarray:
        """``(D+N, D+N)`` read-only float64 distance matrix, depots first then nodes."""
        if self.distances is not None:
            return self.distances
        c = self.coords
        diff = c[:, None, :] - c[None, :, :]
        d = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
        np.fill_diagonal(d, 0.0)
        d.setflags(write=False)
        return d

    def node_location(self, i: int) -> int:
        """Row/column of node ``i`` in :attr:`dist`."""
        return self.num_depots + int(i)

    def diagnostics(self) -> list[str]:
        """Human-readable findings about legal but suspicious data (also emitted as warnings)."""
        out: list[str] = []
        D = self.num_depots
        s, e = self.starts, self.ends
        if self.distances is None:  # Euclidean: the direct leg is the shortest
            d_from, d_to = self.dist[s], self.dist[:, e].T  # (M, L) each
        else:  # an explicit matrix may break the triangle inequality: use shortest paths
            from scipy.sparse.csgraph import shortest_path

            d_from = shortest_path(self.dist, directed=True, indices=s)
            d_to = shortest_path(self.dist.T, directed=True, indices=e)
        for j, a in enumerate(self.agents):
            if a.start != a.end and d_from[j, a.end] > a.budget:
                out.append(
                    f"{self.name}: agents[{j}].budget {a.budget:g} cannot reach its end depot {a.end} "
                    f"(distance {d_from[j, a.end]:g}); it can only stay idle"
                )
        if self.num_nodes:
            trip = d_from[:, D:] + d_to[:, D:]  # (M, N) shortest out-and-back via the node
            from .solution import budget_limit  # the checker's rule (solution imports this module)

            reachable = (trip <= budget_limit(self.budgets)[:, None]).any(axis=0)
            bad = np.flatnonzero(~reachable)
            if bad.size:
                shown = ", ".join(str(int(i)) for i in bad[:10]) + (", ..." if bad.size > 10 else "")
                out.append(
                    f"{self.name}: {bad.size} node(s) cannot be reached by any agent within its budget "
                    f"(nodes {shown})"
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
        if self.distances is not None:
            pairs.append((self.distances, other.distances))
        return all(a.shape == b.shape and np.array_equal(a, b) for a, b in pairs)

    __hash__ = None  # type: ignore[assignment]

    def __repr__(self) -> str:
        return (
            f"Instance(name={self.name!r}, N={self.num_nodes}, M={self.num_agents}, D={self.num_depots}, "
            f"distances={'explicit' if self.distances is not None else 'euclidean'})"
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
        """Build an instance from a weighted networkx graph (e.g. a street network).

        Distances are shortest-path lengths (Dijkstra on ``weight``) between the graph nodes chosen as
        ``depots`` and ``sites``. ``rewards`` is a sequence aligned with ``sites``, a mapping site -> reward,
        or the name of a node attribute. Coordinates (only for plotting and learned features) come from the
        node attribute ``pos`` or a mapping; without them, a 2-D classical MDS embedding of the distance
        matrix is used. A site or depot that cannot reach, or be reached from, another is an error.
        """
        import networkx as nx

        locs = list(depots) + list(sites)
        for label, group in (("depots", depots), ("sites", sites)):
            for k, v in enumerate(group):
                if v not in graph:
                    raise InvalidInstanceError(f"{label}[{k}] = {v!r} is not a node of the graph")
        for u, v, data in graph.edges(data=True):
            w = data.get(weight, 1.0)
            if not (isinstance(w, int | float) and math.isfinite(w) and w >= 0):
                raise InvalidInstanceError(f"edge ({u!r}, {v!r}) {weight} must be finite and >= 0, got {w!r}")
        L = len(locs)
        dist = np.zeros((L, L))
        for a, src in enumerate(locs):
            lengths = nx.single_source_dijkstra_path_length(graph, src, weight=weight)
            for b, dst in enumerate(locs):
                if dst not in lengths:
                    raise InvalidInstanceError(f"graph node {dst!r} cannot be reached from {src!r}")
                dist[a, b] = 0.0 if a == b else lengths[dst]
        if isinstance(rewards, str):
            rew = []
            for s in sites:
                if rewards not in graph.nodes[s]:
                    raise InvalidInstanceError(f"site {s!r} has no attribute {rewards!r}")
                rew.append(float(graph.nodes[s][rewards]))
        elif isinstance(rewards, Mapping):
            rew = [float(rewards[s]) for s in sites]
        else:
            rew = list(rewards)
        if isinstance(pos, str):
            have = all(pos in graph.nodes[v] for v in locs)
            coords = np.array([graph.nodes[v][pos] for v in locs], dtype=float) if have else None
        elif pos is not None:
            coords = np.array([pos[v] for v in locs], dtype=float)
        else:
            coords = None
        if coords is None:
            coords = _classical_mds(dist)
        D = len(depots)
        return cls(depots=coords[:D], nodes=coords[D:].reshape(-1, 2), rewards=rew, budgets=budgets, starts=starts,
                   ends=ends, distances=dist, name=name)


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
