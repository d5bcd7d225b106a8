"""What the exact backends share: parameters, time checks, preprocessing, the start and the float-safe finish.

The float scheme (see ``FORMULATION.md``): each backend first solves a *relaxed* model — distances rounded
down, budgets rounded up by the checker's tolerance — whose optimum and dual bound are valid upper bounds for
the float instance. Its solutions are then checked in floats by :func:`mssbcr.evaluate`; a tour that the
rounding let slip over budget is re-ordered and, if still over, trimmed (:func:`make_feasible`). Only when that
repair lost value does a backend solve again more precisely (CP-SAT: a 1000x finer distance scale; HiGHS:
tolerances 1e-10), keeping the smallest valid bound.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from mssbcr import Deadline, Instance, InvalidParameterError, Solution, evaluate
from mssbcr.params import check_bool, check_int
from mssbcr.solution import tour_length as checker_length
from mssbcr.solution import within_budget as checker_within_budget
from solvers.routing import improve_tour, trim_to_budget

# --------------------------------------------------------------------------------------------- parameters


@dataclass(frozen=True)
class ExactParams:
    """Options shared by ``cpsat`` and ``milp``.

    - ``workers``: solver threads (CP-SAT ``num_workers``, HiGHS ``threads``); >= 1, default 2.
    - ``warm_start``: the method's pipeline first runs ``insertion`` and ``refine`` and hands their best to the
      solver as ``initial`` (:mod:`solvers.compose.exact`); the solver itself only reads ``initial``.
    - ``preprocess``: drop agent–node pairs and arcs that no feasible tour can use.
    - ``symmetry_breaking``: order interchangeable agents (same depots and budget) by collected reward.
    - ``initial``: an optional feasible :class:`mssbcr.Solution` used as a hint / incumbent.
    - ``log``: print the solver's log.
    """

    workers: int = 2
    warm_start: bool = True
    preprocess: bool = True
    symmetry_breaking: bool = True
    initial: Solution | None = None
    log: bool = False

    def __post_init__(self) -> None:
        check_int("workers", self.workers, 1, C_INT_MAX, numpy=True)
        for name in ("warm_start", "preprocess", "symmetry_breaking", "log"):
            check_bool(name, getattr(self, name))
        if self.initial is not None and not isinstance(self.initial, Solution):
            raise InvalidParameterError(f"initial must be a mssbcr.Solution or None, got {self.initial!r:.80}")


#: The largest integer the solvers' C++ ints hold (the default upper end of an exact backend's integer option).
C_INT_MAX = 2**31 - 1


# --------------------------------------------------------------------------------------------- time


def check(deadline: Deadline, reserve: float = 0.05) -> None:
    """Raise :class:`OutOfTime` when no more than ``reserve`` seconds are left (used while building)."""
    if deadline.expired(reserve):
        raise OutOfTime


class OutOfTime(Exception):
    """Internal: the time limit ran out while a model was being built (caught by the backend)."""


# --------------------------------------------------------------------------------------------- preprocessing


def shortest_paths(cost: np.ndarray, deadline: Deadline | None = None) -> np.ndarray:
    """All-pairs shortest path lengths (Floyd–Warshall); a lower bound on any walk, metric or not.

    ``O(n^3)``: with ``deadline``, checked once per pivot (raises :class:`OutOfTime`)."""
    sp = np.array(cost, copy=True)
    for k in range(sp.shape[0]):
        if deadline is not None and k % 16 == 0:
            check(deadline)
        np.minimum(sp, sp[:, k : k + 1] + sp[k : k + 1, :], out=sp)
    return sp


#: Float lower bounds on lengths are multiplied by this before they are compared with a budget: a
#: shortest-path sum (or a Euclidean direct leg) may round differently from the checker's own sum of the tour.
LB_MARGIN = 1.0 - 1e-11


def is_metric(instance: Instance, dist: np.ndarray) -> bool:
    """True when ``dist`` is the instance's own Euclidean matrix (or an exact power-of-two multiple of it,
    which the caller vouches for): the direct leg is then a lower bound on any walk (up to float rounding,
    covered by :data:`LB_MARGIN`). An explicit matrix, or integer-rounded distances, may break the triangle
    inequality."""
    return instance.distances is None and dist is instance.dist


def _dijkstra(d: np.ndarray, sources: np.ndarray, num_depots: int, deadline: Deadline | None) -> np.ndarray:
    """``(S, L)`` shortest path lengths from each source over the dense non-negative matrix ``d``, with only
    *nodes* (locations ``>= num_depots``) as intermediate stops (a tour never passes through a depot).
    Vectorised over the sources: ``O(L)`` steps of ``O(S L)`` each."""
    S, L = len(sources), d.shape[0]
    rows = np.arange(S)
    out = np.array(d[sources], dtype=np.float64)
    out[rows, sources] = 0.0
    done = np.zeros((S, L), dtype=bool)
    done[:, :num_depots] = True  # depots are never expanded (their entries stay direct legs)
    done[rows, sources] = True
    dd = np.asarray(d, dtype=np.float64)
    for it in range(L - num_depots):
        if deadline is not None and it % 64 == 0:
            check(deadline)
        cand = np.where(done, np.inf, out)
        u = cand.argmin(axis=1)
        du = cand[rows, u]
        live = np.isfinite(du)
        if not live.any():
            break
        done[rows[live], u[live]] = True
        out[live] = np.minimum(out[live], du[live, None] + dd[u[live]])
    return out


def depot_bounds(
    instance: Instance, dist: np.ndarray, metric: bool, deadline: Deadline | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """``(head, tail)``, each ``(M, N)``: lower bounds on the length from agent ``j``'s start depot to node
    ``i`` and from node ``i`` to its end depot, in the units of ``dist``. Direct legs when ``metric``;
    otherwise shortest paths (Dijkstra from each depot, nodes as intermediate stops), valid for any matrix."""
    D = instance.num_depots
    s, e = np.asarray(instance.starts), np.asarray(instance.ends)
    if metric:
        return np.asarray(dist[s, D:], dtype=np.float64), np.asarray(dist[D:, e].T, dtype=np.float64)
    us, inv_s = np.unique(s, return_inverse=True)
    ue, inv_e = np.unique(e, return_inverse=True)
    head = _dijkstra(dist, us, D, deadline)[inv_s][:, D:]
    tail = _dijkstra(np.asarray(dist).T, ue, D, deadline)[inv_e][:, D:]
    return head, tail


def reachable(
    instance: Instance, dist: np.ndarray, budgets: Sequence[float], metric: bool, deadline: Deadline | None = None
) -> list[np.ndarray]:
    """Per agent, the nodes with ``head + tail <= budget`` (the nodes :func:`agent_graphs` keeps), without
    building any graph: cheap, for sizing a model before it is built and for the "reachable rewards" bound."""
    heads, tails = depot_bounds(instance, dist, metric, deadline)
    margin = 1.0 if np.issubdtype(np.asarray(dist).dtype, np.integer) else LB_MARGIN
    return [np.flatnonzero((heads[j] + tails[j]) * margin <= budgets[j]) for j in range(instance.num_agents)]


@dataclass(frozen=True)
class AgentGraph:
    """One agent's reduced graph: vertex 0 is its depot (start and end merged), vertex ``v >= 1`` is node
    ``nodes[v - 1]``. ``arcs`` is an ``(A, 2)`` int array of ``(u, v)`` vertex pairs (``u != v``) that may lie
    on a tour; ``cost`` the ``(n+1, n+1)`` arc costs (``cost[0, v] = d(start, node)``, ``cost[v, 0] = d(node,
    end)``). ``metric``: the node-to-node costs satisfy the triangle inequality (Euclidean instance), so the
    direct arc is a lower bound on any path between two nodes; otherwise use shortest paths."""

    nodes: np.ndarray
    arcs: np.ndarray
    cost: np.ndarray
    budget: float
    head: np.ndarray  # (n+1,) lower bound on the length from the start depot to each vertex (0 at the depot)
    tail: np.ndarray  # (n+1,) lower bound on the length from each vertex to the end depot (0 at the depot)
    metric: bool = False

    def arc_list(self) -> list[tuple[int, int]]:
        return [(int(u), int(v)) for u, v in self.arcs.tolist()]


def agent_graphs(
    instance: Instance,
    dist: np.ndarray,
    budgets: Sequence[float],
    preprocess: bool,
    deadline: Deadline | None = None,
    metric: bool | None = None,
) -> list[AgentGraph]:
    """Per agent, the nodes and arcs that can lie on a tour of length <= budget under costs ``dist``.

    A node ``i`` stays iff ``head(i) + tail(i) <= B``; an arc ``(i, j)`` iff ``head(i) + d(i, j) + tail(j)
    <= B``, where ``head``/``tail`` are lower bounds on the length from the start / to the end depot
    (:func:`depot_bounds`: shortest paths unless ``metric``; no triangle inequality is assumed). Float lower
    bounds are compared after :data:`LB_MARGIN`; integer ones (a CP-SAT model's costs) exactly, so removal
    never cuts off a tour that the model itself allows. With ``preprocess=False`` every node and arc is kept.
    ``metric`` defaults to :func:`is_metric`. Vectorised; ``deadline`` is checked per agent.
    """
    N = instance.num_nodes
    D = instance.num_depots
    if metric is None:
        metric = is_metric(instance, dist)
    integral = np.issubdtype(np.asarray(dist).dtype, np.integer)
    margin = 1.0 if integral else LB_MARGIN
    heads, tails = depot_bounds(instance, dist, metric, deadline)
    out = []
    for j, agent in enumerate(instance.agents):
        if deadline is not None:
            check(deadline)
        s, e, B = agent.start, agent.end, budgets[j]
        locs = np.arange(N)
        h, t = heads[j], tails[j]
        if preprocess:
            locs = locs[(h + t) * margin <= B]
        n = len(locs)
        cost = np.zeros((n + 1, n + 1), dtype=dist.dtype)
        if n:
            cost[0, 1:] = dist[s, D + locs]
            cost[1:, 0] = dist[D + locs, e]
            cost[1:, 1:] = dist[np.ix_(D + locs, D + locs)]
        hh = np.concatenate([[0.0], h[locs]])
        tt = np.concatenate([[0.0], t[locs]])
        if preprocess:
            ok = (hh[:, None] + cost + tt[None, :]) * margin <= B
        else:
            ok = np.ones((n + 1, n + 1), dtype=bool)
        np.fill_diagonal(ok, False)
        arcs = np.argwhere(ok).astype(np.int32)
        if integral:
            hh, tt = np.round(hh), np.round(tt)
        out.append(
            AgentGraph(
                nodes=locs,
                arcs=arcs,
                cost=cost,
                budget=B,
                head=hh.astype(dist.dtype),
                tail=tt.astype(dist.dtype),
                metric=bool(metric),
            )
        )
    return out


def symmetry_classes(instance: Instance) -> list[list[int]]:
    """Groups (size >= 2) of interchangeable agents: same start, end and budget (exactly)."""
    groups: dict[tuple[int, int, float], list[int]] = {}
    for j, a in enumerate(instance.agents):
        groups.setdefault((a.start, a.end, a.budget), []).append(j)
    return [g for g in groups.values() if len(g) > 1]


def order_for_symmetry(solution: Solution, instance: Instance, classes: list[list[int]]) -> Solution:
    """Permute the tours within each class so collected rewards are non-increasing (the symmetry order)."""
    tours = list(solution.tours)
    r = instance.rewards
    for g in classes:
        ts = sorted((tours[j] for j in g), key=lambda t: -float(r[list(t)].sum()) if t else 0.0)
        for j, t in zip(g, ts, strict=True):
            tours[j] = t
    return Solution(tours)


def all_integer(values: np.ndarray, limit: float = 2.0**40) -> bool:
    return bool(np.all(values == np.round(values)) and np.all(np.abs(values) < limit))


def reward_unit(values: np.ndarray) -> float:
    """The largest ``u`` of which every value is an integer multiple, for integer values (their greatest common
    divisor; 1 when all are 0): every solution's value is then a multiple of ``u``, so a bound may be floored to
    one. 0.0 when a value is not an integer (no unit)."""
    if not all_integer(values):
        return 0.0
    g = int(np.gcd.reduce(np.abs(np.asarray(values)).astype(np.int64))) if np.size(values) else 0
    return float(g) if g > 0 else 1.0


def floor_to_unit(value: float, unit: float, tol: float) -> float:
    """``value`` floored to a multiple of ``unit`` (:func:`reward_unit`), ``tol`` forgiving round-off; as it is
    when ``unit`` is 0 (no unit) or ``value`` is not finite."""
    if not unit or not math.isfinite(value):
        return value
    return unit * math.floor((value + tol) / unit)


# --------------------------------------------------------------------------------------------- float finish


def tour_length(instance: Instance, j: int, tour: Sequence[int]) -> float:
    """Length of agent ``j``'s tour (node indices), summed as :func:`mssbcr.evaluate` does."""
    locs = np.asarray(tour, dtype=np.int64) + instance.num_depots
    return checker_length(instance.dist, int(instance.starts[j]), int(instance.ends[j]), locs)


def within_budget(instance: Instance, j: int, length: float) -> bool:
    """The checker's budget rule (:func:`mssbcr.within_budget`) for agent ``j``."""
    return checker_within_budget(length, float(instance.budgets[j]))


def make_feasible(instance: Instance, solution: Solution) -> tuple[Solution, int]:
    """Return a float-feasible solution close to ``solution`` and the number of tours that needed fixing.

    An over-budget tour is first re-ordered (:func:`solvers.routing.improve_tour`, 2-opt/or-opt, kept only if
    shorter), then, if still over, trimmed by :func:`solvers.routing.trim_to_budget` (drop the node with the
    least reward per unit of length saved until it fits).
    """
    D = instance.num_depots
    tours = [list(t) for t in solution.tours]
    fixed = 0
    for j, t in enumerate(tours):
        L = tour_length(instance, j, t)
        if within_budget(instance, j, L):
            continue
        fixed += 1
        s, e = int(instance.starts[j]), int(instance.ends[j])
        locs = np.asarray(t, dtype=np.int64) + D
        new, _ = improve_tour(instance.dist, s, e, locs)
        if checker_length(instance.dist, s, e, new) < L:
            locs = new
        kept, _ = trim_to_budget(instance.dist, s, e, locs, instance.rewards[locs - D], float(instance.budgets[j]))
        tours[j] = [int(v) - D for v in kept]
    return Solution(tours), fixed


def initial_start(instance: Instance, params: ExactParams) -> Solution | None:
    """The user's ``initial`` when it is float-feasible, else None. The warm-start heuristics (``insertion``,
    then ``refine``) are stages of the method's pipeline (:mod:`solvers.compose.exact`), which hands their best
    solution to the backend as ``initial``; a backend itself runs no other method."""
    if params.initial is not None and evaluate(instance, params.initial).feasible:
        return params.initial
    return None


def reward_of(instance: Instance, solution: Solution | None) -> float:
    return 0.0 if solution is None else evaluate(instance, solution).reward
