"""Exact backend ``bnp``: branch-and-price on the set-packing formulation (Boussier, Feillet & Gendreau 2007).

**Master.** Agents with the same start, end and budget form one *type* ``t`` with ``m_t`` copies. A column is
``(t, route)``: an elementary route that an agent of type ``t`` can drive within its budget, measured as the
checker measures it (:func:`mssbcr.within_budget`); its value is the route's
reward. The LP ``max sum r_c l_c`` s.t. ``sum_{c ni i} l_c <= 1`` per node (``= 1`` where branching forces
the node), ``sum_{c in t} l_c <= m_t`` per type, ``l >= 0`` is solved by HiGHS (highspy), columns added with
``addCols`` and every re-solve warm-started from the previous basis.

**Pricing** (:mod:`._pricing`) per type on prizes ``r_i - pi_i``: first a restricted labelling (each vertex
extends only to its nearest successors), then the exact labelling, which returns a valid upper bound ``ub_t``
on the best elementary route's prize whatever stopped it. The exact labelling runs over *ng-routes*
(``ng_size``): a label remembers its visits only within each vertex's neighbourhood, so it prices a superset
of the elementary routes (its ``ub_t`` is still a bound) with far fewer labels. Only elementary routes become
columns; when every route it returns repeats a node, each cycle's node joins the neighbourhoods along the cycle
and the type is priced again (DSSR), so column generation ends only when no ng-route, hence no elementary
route, has a positive reduced cost. The grown neighbourhoods belong to that one pricing call (``ng_memory``):
every call starts again from the base ones. Kept for the rest of the solve (and shared by the types), they
collect the cycles of every dual point and type, and where routes are long the labelling then explodes (uniform
<10,100> s5: an agent with budget 1.82 went from a complete pricing in 0.5-2 s to incomplete after 20 s).
Labels are pruned by the smaller of two completion bounds: a fractional knapsack over the unvisited prizes and
the best 2-cycle-free walk to the end within the remaining length (``qpath_buckets``). No triangle inequality is
assumed: the labelling walks the direct arcs; shortest paths serve only as lower bounds on lengths. Only when
the matrix is metric (checked, to a tolerance that the relaxed budget covers) are nodes of non-positive prize
left out.

**Bounds.** For any duals ``pi`` (``>= 0`` on ``<=`` rows, free on forced rows) the Lagrangian bound
``sum_i pi_i + sum_t m_t max(0, ub_t)`` is valid for the node's integer problem, so it is computed from
HiGHS's duals at every pricing round with exact pricing of every type, in floats plus a relative margin of 1e-9
(floored when all rewards are integers). A round stops at the first type with columns, except every fourth in a
row (:data:`FULL_ROUND_EVERY`), which prices them all: with many types some type nearly always has columns.
The bound is never the LP value itself. When the LP is already below what the incumbent prunes, exact pricing
looks only for routes above thresholds lifted so that finding none prunes the node.

**Branching** (best bound first), in this order, each child pair covering the parent's solutions:
node-type ``y_ti`` (``i`` not served by ``t`` | ``i`` served by ``t``: removed from the other types, its row
forced to 1 with an artificial column so the LP stays feasible), then arcs ``x_tuv`` (removed | the only arc
out of ``u`` and into ``v`` for ``t``). An LP optimum with every ``y`` and ``x`` integral is integral.

**Incumbents**: the warm start (``initial``, ``insertion`` + ``refine``; after a root that leaves a gap, ``pyvrp``
for min(10 s, 5%) when installed), the restricted master solved as a
MIP at the root (and again when the pool has grown), and integral node LPs. The time limit covers the call;
at a time-out the best incumbent returns with the largest bound of the open nodes.

**Hand-over to the compact model** (``compact_nodes``): on an instance with at most that many reachable
nodes (or up to :data:`COMPACT_LONG_NODES` whose warm start has a route of :data:`COMPACT_LONG_ROUTE` nodes or
more), branch-and-price first gets :data:`COMPACT_SHARE` of the limit. If by then its root's pricing has not
converged, or the tree has solved fewer than :data:`COMPACT_MIN_NODES` nodes (long budgets on a small graph: the
labels explode, TOP's p3.2.o-r), the rest of the limit goes to the compact MILP (``milp``, when cvxpy is
installed, from its own warm start); the answer is the better solution and the smaller of the two certified
bounds. Otherwise branch-and-price goes on alone.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import (
    Deadline,
    Instance,
    InvalidParameterError,
    MssbcrError,
    Outcome,
    Solution,
    SolverError,
    Status,
    evaluate,
)
from mssbcr.metrics import meets
from mssbcr.params import check_bool, check_int, make_params
from mssbcr.solution import budget_limit, within_budget

from ._common import ExactParams, all_integer, shortest_paths, tour_length
from ._skeleton import Incumbent, interruptible, new_highs

#: Relative margin added to every Lagrangian bound (covers float error in duals and prize sums).
BOUND_MARGIN = 1e-9
#: A column enters the master when its reduced cost exceeds this (relative to the largest reward).
RC_EPS = 1e-9
FRAC_EPS = 1e-6
#: Default of ``full_round_every``: every this many exact rounds in a row, one prices every type even after
#: columns were found (so a Lagrangian bound exists).
FULL_ROUND_EVERY = 4
#: The share of the time limit that branch-and-price has alone before a hand-over (``compact_nodes``): 0.15, not
#: 0.25, gives the MILP the time that TOP's p3.2.o needs (proven in 55 s; open at 60 s with 0.25 in two of three
#: runs) and no other instance's status on TOP sets 3 and 6 (``bnp_top36_share15.md``)
COMPACT_SHARE = 0.15
#: A tree that has solved fewer nodes than this in that share is slow (each node's pricing is expensive).
COMPACT_MIN_NODES = 20
#: Instances of up to this many reachable nodes qualify too when the warm start has a route of at least
#: :data:`COMPACT_LONG_ROUTE` nodes (long routes are where the labelling explodes and the MILP does well:
#: TOP's p6.2.m and p6.2.n, open after 600 s of branch-and-price, are proven by ``milp`` in 63 s and 30 s).
COMPACT_LONG_NODES = 64
COMPACT_LONG_ROUTE = 20


@dataclass(frozen=True)
class BnpParams(ExactParams):
    """:class:`~solvers.exact._common.ExactParams` (``workers``: HiGHS threads; ``preprocess`` and
    ``symmetry_breaking`` have no effect: reachability is always used and identical agents always share one
    type) plus

    - ``columns_per_pricing``: most columns one pricing call adds per type (default 30).
    - ``heuristic_neighbours``: successors per vertex in the restricted (heuristic) labelling; 0 = exact only.
    - ``root_mip``: solve the restricted master as a MIP for incumbents (root, and when the pool grew).
    - ``max_labels``: label store limit of one exact pricing call (bounds memory; the bound stays valid).
    - ``bidirectional``: exact pricing by bidirectional labelling (default) or forward-only labelling.
    - ``smoothing``: Wentges dual smoothing factor in ``[0, 1)`` (0: price at the LP's duals).
    - ``dive``: after the root, dive for an incumbent (fix the largest fractional column, re-price, repeat).
    - ``ng_size``: exact pricing over ng-routes whose neighbourhoods start as each node and its
      ``ng_size - 1`` nearest (by ``d(i, j) + d(j, i)``) and grow on the cycles that pricing returns (default
      8); 0 (or ``>= N``): elementary labelling throughout.
    - ``ng_memory``: ``"call"`` (default): the neighbourhoods one pricing call grew are dropped when it returns;
      ``"solve"``: they are kept for the rest of the solve and shared by all agent types.
    - ``qpath_buckets``: length buckets of the exact pricing's second completion bound, the best 2-cycle-free
      walk to the end depot (:func:`~solvers.exact._pricing._qpath_table`; default 256); 0: the knapsack bound
      alone.
    - ``full_round_every``: every this many exact rounds in a row, one prices every agent type even after a
      type returned columns (only such a round gives a Lagrangian bound; default 4, 1 = every round).
    - ``compact_nodes``: instances with at most this many reachable nodes (or up to
      :data:`COMPACT_LONG_NODES` with a warm-start route of :data:`COMPACT_LONG_ROUTE` nodes or more) hand the
      rest of the time to the compact MILP when, after :data:`COMPACT_SHARE` of the limit, the root's pricing
      has not converged or the tree is slow (default 40; 0 = never; only with a time limit).
    """

    columns_per_pricing: int = 30
    heuristic_neighbours: int = 6
    root_mip: bool = True
    max_labels: int = 3_000_000
    bidirectional: bool = True
    smoothing: float = 0.5
    dive: bool = True
    ng_size: int = 8
    qpath_buckets: int = 256
    full_round_every: int = FULL_ROUND_EVERY
    compact_nodes: int = 40
    ng_memory: str = "call"

    def __post_init__(self) -> None:
        super().__post_init__()
        check_int("columns_per_pricing", self.columns_per_pricing, 1, 10_000, numpy=True)
        check_int("heuristic_neighbours", self.heuristic_neighbours, 0, 10_000, numpy=True)
        check_bool("root_mip", self.root_mip)
        check_int("max_labels", self.max_labels, 1000, 10**9, numpy=True)
        check_bool("bidirectional", self.bidirectional)
        check_bool("dive", self.dive)
        check_int("ng_size", self.ng_size, 0, 10**6, numpy=True)
        check_int("qpath_buckets", self.qpath_buckets, 0, 4096, numpy=True)  # table memory: n x 8 x buckets
        check_int("full_round_every", self.full_round_every, 1, 10**6, numpy=True)
        check_int("compact_nodes", self.compact_nodes, 0, 10**6, numpy=True)
        if self.ng_memory not in ("call", "solve"):
            raise InvalidParameterError(f"ng_memory must be 'call' or 'solve', got {self.ng_memory!r}")
        number = isinstance(self.smoothing, int | float) and not isinstance(self.smoothing, bool)
        if not (number and 0.0 <= self.smoothing < 1.0):
            raise InvalidParameterError(f"smoothing must be a number in [0, 1), got {self.smoothing!r}")


# --------------------------------------------------------------------------------------------- the problem


@dataclass
class _Type:
    agents: list[int]
    start: int
    end: int
    budget: float
    relaxed: float  # the pricing's budget: checker tolerance plus float margin (and metric slack)
    reach: np.ndarray  # (N,) bool: sp(s, i) + sp(i, e) <= relaxed


@dataclass
class _Node:
    bound: float
    decisions: tuple  # ((kind, t, a, b), ...)
    depth: int = 0


def _types(instance: Instance, sp: np.ndarray, metric_slack: float) -> list[_Type]:
    D, N = instance.num_depots, instance.num_nodes
    groups: dict[tuple[int, int, float], list[int]] = {}
    for j, a in enumerate(instance.agents):
        groups.setdefault((int(a.start), int(a.end), float(a.budget)), []).append(j)
    out = []
    for (s, e, b), agents in groups.items():
        relaxed = float(budget_limit(b)) + 1e-11 * max(1.0, b) + metric_slack
        locs = np.arange(D, D + N)
        reach = sp[s, locs] + sp[locs, e] <= relaxed
        out.append(_Type(agents, s, e, b, relaxed, reach))
    return out


def _skip_margin(dist: np.ndarray, sp: np.ndarray, budgets: np.ndarray) -> float | None:
    """``None`` if the matrix is not metric; else ``delta``, a bound on how much *longer* a route gets when one
    node is skipped (``dist <= sp + delta0`` plus the float error of the running sums)."""
    scale = float(dist.max()) if dist.size else 0.0
    delta0 = 1e-12 * max(1.0, scale)
    if np.all(dist <= sp + delta0):
        return delta0 + 1e-15 * max(1.0, float(budgets.max()) if budgets.size else 1.0)
    return None


def _ng_neighbourhoods(dist: np.ndarray, D: int, N: int, size: int) -> np.ndarray | None:
    """``(N, N)`` bool: row ``i`` holds ``i`` and its ``size - 1`` nearest nodes by ``d(i, j) + d(j, i)``;
    None (elementary pricing) when ``size`` is 0 or covers every node."""
    if size <= 0 or size >= N:
        return None
    block = dist[D:, D:]
    sym = block + block.T
    np.fill_diagonal(sym, -np.inf)  # each node first in its own list
    near = np.argsort(sym, axis=1, kind="stable")[:, :size]
    ng = np.zeros((N, N), dtype=bool)
    ng[np.repeat(np.arange(N), size), near.ravel()] = True
    return ng


def _grow_ng(ng: np.ndarray, routes: list[tuple[int, ...]]) -> None:
    """Decremental state-space relaxation: for each cycle ``i, v_1, ..., v_k, i`` of a route, ``i`` joins
    the neighbourhoods ``ng`` (``(N, N)`` bool, in place) of ``v_1..v_k``, so no later ng-route repeats that
    cycle."""
    for route in routes:
        last: dict[int, int] = {}
        for q, i in enumerate(route):
            p = last.get(i)
            if p is not None:
                ng[list(route[p + 1:q]), i] = True
            last[i] = q


# --------------------------------------------------------------------------------------------- the solver


class _BranchAndPrice:
    def __init__(self, instance: Instance, prm: BnpParams, deadline: Deadline, seed: int) -> None:
        import highspy

        self.hs = highspy
        self.inst = instance
        self.prm = prm
        self.deadline = deadline  # the call's (its elapsed time); each search gets a deadline of its own
        self.N = N = instance.num_nodes
        self.D = instance.num_depots
        self.dist = np.asarray(instance.dist, dtype=np.float64)
        self.sp = shortest_paths(self.dist)
        self.skip = _skip_margin(self.dist, self.sp, np.asarray(instance.budgets, dtype=float))
        self.metric = self.skip is not None
        # dropping non-positive prizes skips up to N nodes of a route: the pricing's budget covers it
        self.types = _types(instance, self.sp, 0.0 if self.skip is None else (N + 2) * self.skip)
        self.T = len(self.types)
        self.ng = _ng_neighbourhoods(self.dist, self.D, N, int(prm.ng_size))  # grown by _grow_ng (DSSR)
        self.r = np.asarray(instance.rewards, dtype=np.float64)
        self.int_rewards = all_integer(self.r)
        self.scale = max(1.0, float(self.r.max()) if N else 1.0)
        self.big = float(self.r.sum()) + 1.0
        # column pool
        self.col_type: list[int] = []
        self.col_route: list[tuple[int, ...]] = []
        self.col_reward: list[float] = []
        self.col_keys: dict[tuple[int, tuple[int, ...]], int] = {}
        self.n_art = N  # columns 0..N-1 are the artificial columns of the node rows
        self.stats: dict[str, Any] = {
            "types": self.T, "metric": self.metric, "lp_solves": 0, "pricing_calls": 0, "exact_pricing_calls": 0,
            "incomplete_pricing": 0, "time_pricing": 0.0, "time_master": 0.0, "time_mip": 0.0, "labels_work": 0,
        }
        # HiGHS keeps one thread scheduler per process, sized by the first run: start a fresh one so that
        # ``workers`` applies whatever ran before in this process
        highspy.Highs.resetThreadScheduler(False)
        self._rot = 0  # the type an exact pricing round starts with
        self._partial = 0  # exact rounds in a row that stopped at a type with columns (no bound from them)
        self.slice = [1.0] * self.T  # seconds an exact pricing call of each type may take (see price)
        self._build_master(seed)

    # ---- master LP

    def _build_master(self, seed: int) -> None:
        hs = self.hs
        h = new_highs(self.prm.log)
        h.setOptionValue("output_flag", bool(self.prm.log))
        h.setOptionValue("threads", int(self.prm.workers))
        h.setOptionValue("random_seed", int(seed) % (2**31 - 1))
        h.changeObjectiveSense(hs.ObjSense.kMaximize)
        inf = hs.kHighsInf
        N, T = self.N, self.T
        lo = np.zeros(N + T)
        hi = np.concatenate([np.ones(N), [float(len(t.agents)) for t in self.types]])
        h.addRows(N + T, lo, hi, 0, np.zeros(0, dtype=np.int32), np.zeros(0, dtype=np.int32), np.zeros(0))
        if N:
            idx = np.arange(N, dtype=np.int32)
            h.addCols(N, np.full(N, -self.big), np.zeros(N), np.zeros(N), N, idx, idx, np.ones(N))
        self.h = h
        self.inf = inf

    def add_columns(self, t: int, routes: list[tuple[int, ...]], pi: np.ndarray | None = None,
                    mu: float = 0.0) -> int:
        """Add the checker-feasible, new routes of type ``t``; returns how many were added (with duals
        ``pi``, ``mu``: how many of them have a positive reduced cost there)."""
        ty = self.types[t]
        costs, starts, index, vals = [], [], [], []
        nnz = 0
        positive = 0
        for route in routes:
            key = (t, route)
            if not route or key in self.col_keys or len(set(route)) < len(route):
                continue  # a column is an elementary route (an ng-route with a cycle never enters the master)
            L = tour_length(self.inst, ty.agents[0], route)
            if not within_budget(L, ty.budget):
                continue  # only the relaxed budget admits it: it stays out (the bound counted it)
            self.col_keys[key] = self.n_art + len(self.col_type)
            self.col_type.append(t)
            self.col_route.append(route)
            rew = float(self.r[list(route)].sum())
            self.col_reward.append(rew)
            if pi is None or rew - float(pi[list(route)].sum()) - mu > RC_EPS * self.scale:
                positive += 1
            costs.append(rew)
            starts.append(nnz)
            index.extend(route)
            index.append(self.N + t)
            vals.extend([1.0] * (len(route) + 1))
            nnz += len(route) + 1
        if costs:
            k = len(costs)
            self.h.addCols(k, np.asarray(costs), np.zeros(k), np.full(k, self.inf), nnz,
                           np.asarray(starts, dtype=np.int32), np.asarray(index, dtype=np.int32),
                           np.asarray(vals))
        return positive

    def solve_lp(self, within: Deadline) -> bool:
        t0 = time.perf_counter()
        h = self.h
        rem = within.remaining()
        # HiGHS's time_limit counts the object's run time over every run so far
        h.setOptionValue("time_limit", h.getRunTime() + max(0.05, rem - 0.05) if math.isfinite(rem) else self.inf)
        h.run()
        self.stats["lp_solves"] += 1
        self.stats["time_master"] += time.perf_counter() - t0
        ms = h.getModelStatus()
        self.last_lp_status = h.modelStatusToString(ms)
        return ms == self.hs.HighsModelStatus.kOptimal

    # ---- node restrictions

    def restrictions(self, decisions: tuple) -> tuple[np.ndarray, list[set], np.ndarray]:
        """``(allowed (T, N) bool, forbidden arcs per type as {(u, v)} with -1 = depot, forced (N,) bool)``."""
        T, N = self.T, self.N
        allowed = np.array([ty.reach for ty in self.types], dtype=bool).reshape(T, N)
        forb: list[set] = [set() for _ in range(T)]
        forced = np.zeros(N, dtype=bool)
        for kind, t, a, b in decisions:
            if kind == "rm_node":
                allowed[t, a] = False
            elif kind == "only":
                keep = allowed[t, a]
                allowed[:, a] = False
                allowed[t, a] = keep
                forced[a] = True
            elif kind == "rm_arc":
                forb[t].add((a, b))
            elif kind == "force_arc":
                for k in range(-1, N):
                    if a >= 0 and k != b:
                        forb[t].add((a, k))
                    if b >= 0 and k != a:
                        forb[t].add((k, b))
                for i in (a, b):
                    if i >= 0:
                        keep = allowed[t, i]
                        allowed[:, i] = False
                        allowed[t, i] = keep
        return allowed, forb, forced

    def column_ok(self, allowed: np.ndarray, forb: list[set]) -> np.ndarray:
        ok = np.ones(len(self.col_type), dtype=bool)
        any_forb = any(forb)
        for c, (t, route) in enumerate(zip(self.col_type, self.col_route, strict=True)):
            if not allowed[t, list(route)].all():
                ok[c] = False
            elif any_forb and forb[t]:
                f = forb[t]
                prev = -1
                for i in (*route, -1):
                    if (prev, i) in f:
                        ok[c] = False
                        break
                    prev = i
        return ok

    def apply(self, decisions: tuple) -> tuple[np.ndarray, list[set], np.ndarray, np.ndarray]:
        allowed, forb, forced = self.restrictions(decisions)
        ok = self.column_ok(allowed, forb)
        self._set_bounds(ok, forced)
        return allowed, forb, forced, ok

    def _set_bounds(self, ok: np.ndarray, forced: np.ndarray) -> None:
        N = self.N
        h = self.h
        if N:
            idx = np.arange(N, dtype=np.int32)
            h.changeRowsBounds(N, idx, forced.astype(float), np.ones(N))
            h.changeColsBounds(N, idx, np.zeros(N), forced.astype(float))
        C = len(ok)
        if C:
            idx = np.arange(self.n_art, self.n_art + C, dtype=np.int32)
            h.changeColsBounds(C, idx, np.zeros(C), np.where(ok, self.inf, 0.0))

    # ---- pricing

    def price(self, t: int, allowed: np.ndarray, forb: set, pi: np.ndarray, mu: float, exact: bool,
              forced: np.ndarray, within: Deadline,
              lift: float | None = None) -> tuple[list[tuple[int, ...]], float, bool]:
        """Elementary routes of type ``t`` with reduced cost > 0 (prize above ``lift`` when given), and ``ub``
        (exact only: a bound on the best elementary route's prize, at least the threshold). The exact pricing
        runs over ng-routes: while it returns routes of positive reduced cost and none of them is elementary,
        the neighbourhoods grow on their cycles and it runs again (every run's ``ub`` is valid; the smallest is
        returned)."""
        prize_all = self.r - pi
        cand = allowed[t].copy()
        if self.metric:
            cand &= prize_all > 0
        nodes = np.flatnonzero(cand)
        thr = mu + RC_EPS * self.scale if lift is None else max(lift, mu + RC_EPS * self.scale)
        if len(nodes) == 0:
            return [], max(thr, 0.0), True
        rem = within.remaining()
        if rem < 0.05:
            return [], math.inf, False  # no time left: no route, the trivial bound
        graph = self._pricing_graph(t, nodes, forb, prize_all)
        deadline = time.perf_counter() + max(0.02, rem - 0.05)  # the heuristic pricing stops at the time limit
        if exact:
            # a time slice per type, doubled each time it ran out without a column, and at most half the time
            # left: a call cut short still bounds its type (ub) and returns the routes it found
            seconds = min(self.slice[t], 0.5 * rem, rem - 0.1)
            deadline = time.perf_counter() + max(0.02, seconds)
        best_ub = math.inf
        # the neighbourhoods this call grows: its own copy of the base ones (ng_memory "call"), or the solve's
        ng = None
        if exact and self.ng is not None:
            ng = self.ng.copy() if self.prm.ng_memory == "call" else self.ng
        while True:
            ngl = None if ng is None else ng[np.ix_(nodes, nodes)]
            routes, ub, complete = self._kernel(t, graph, thr, exact, ngl, deadline)
            best_ub = min(best_ub, ub)
            out = [r for r in routes if len(set(r)) == len(r)]
            cycles = len(out) < len(routes)
            if cycles:
                self.stats["ng_cyclic_routes"] = self.stats.get("ng_cyclic_routes", 0) + len(routes) - len(out)
                _grow_ng(ng, [r for r in routes if len(set(r)) < len(r)])
            if out or not cycles or time.perf_counter() > deadline:  # (a run cut short by cycles: again)
                proven = exact and complete and not (cycles and not out)  # no column and cycles left: unproven
                if exact and not proven and not out:
                    self.slice[t] *= 2.0
                return out, float(best_ub), proven
            self.stats["ng_reprice"] = self.stats.get("ng_reprice", 0) + 1

    def _pricing_graph(self, t: int, nodes: np.ndarray, forb: set, prize_all: np.ndarray) -> dict[str, Any]:
        """The local graph of type ``t`` on ``nodes`` (global indices), with the arcs in ``forb`` removed."""
        ty = self.types[t]
        locs = nodes + self.D
        cs = self.dist[ty.start, locs].copy()
        ce = self.dist[locs, ty.end].copy()
        cc = self.dist[np.ix_(locs, locs)].copy()
        np.fill_diagonal(cc, np.inf)
        if forb:
            pos = {int(i): k for k, i in enumerate(nodes)}
            for a, b in forb:
                if a == -1 and b in pos:
                    cs[pos[b]] = np.inf
                elif b == -1 and a in pos:
                    ce[pos[a]] = np.inf
                elif a in pos and b in pos:
                    cc[pos[a], pos[b]] = np.inf
        return {"nodes": nodes, "cs": cs, "ce": ce, "cc": cc,
                "sp": np.ascontiguousarray(self.sp[np.ix_(locs, locs)]),
                "tail": np.ascontiguousarray(self.sp[locs, ty.end]),
                "head": np.ascontiguousarray(self.sp[ty.start, locs]),
                "prize": np.ascontiguousarray(prize_all[nodes])}

    def _kernel(self, t: int, g: dict[str, Any], thr: float, exact: bool, ng: np.ndarray | None,
                deadline: float) -> tuple[list[tuple[int, ...]], float, bool]:
        """One labelling run on the local graph ``g``: exact (``ng``: the local neighbourhoods, None =
        elementary) or restricted to the nearest successors; ``(routes in global indices, ub, complete)``."""
        from ._pricing import bidir_pricing, label_pricing, ng_bits

        n = len(g["nodes"])
        ty = self.types[t]
        K = self.prm.columns_per_pricing
        bits = ng_bits(np.ones((n, n), dtype=bool) if ng is None else ng)
        skip = -1.0 if self.skip is None else float(self.skip)
        common = (g["cs"], g["cc"], g["ce"], g["sp"], g["tail"])
        if exact and self.prm.bidirectional:
            args = (*common, g["head"], g["prize"], float(ty.relaxed), float(thr), K, 2**62, self.prm.max_labels,
                    skip, bits)
            fn = bidir_pricing
            qb = int(self.prm.qpath_buckets)
        else:
            if exact:
                succ, nsucc, work_limit, max_labels = np.tile(np.arange(n), (n, 1)), n, 2**62, self.prm.max_labels
            else:
                nsucc = min(n, self.prm.heuristic_neighbours)
                succ = np.argsort(g["cc"], axis=1, kind="stable")[:, :nsucc]
                work_limit, max_labels = 2_000_000, 200_000
            args = (*common, g["prize"], float(ty.relaxed), float(thr), succ.astype(np.int64), nsucc, K,
                    work_limit, max_labels, skip, bits)
            fn = label_pricing
            qb = int(self.prm.qpath_buckets) if exact else 0  # the heuristic pricing: its cheap bound alone
        t0 = time.perf_counter()
        stop = np.zeros(1, dtype=np.int64)  # the kernel returns within milliseconds once stop[0] is set
        _, routes, m, ub, work, complete, _ = interruptible(
            lambda: fn(*args, stop, qb), lambda: stop.__setitem__(0, 1), deadline
        )
        self.stats["time_pricing"] += time.perf_counter() - t0
        self.stats["pricing_calls"] += 1
        self.stats["labels_work"] += int(work)
        if exact:
            self.stats["exact_pricing_calls"] += 1
            if not complete:
                self.stats["incomplete_pricing"] += 1
        nodes = g["nodes"]
        out = [tuple(int(nodes[v]) for v in routes[q][routes[q] >= 0]) for q in range(m)]
        return out, float(ub), bool(complete)

    # ---- incumbents

    def solution_of(self, chosen: list[int]) -> Solution:
        tours: list[list[int]] = [[] for _ in range(self.inst.num_agents)]
        used = [0] * self.T
        for c in chosen:
            t = self.col_type[c]
            ty = self.types[t]
            if used[t] < len(ty.agents):
                tours[ty.agents[used[t]]] = list(self.col_route[c])
                used[t] += 1
        return Solution(tours)

    def offer(self, state: Incumbent, sol: Solution) -> None:
        ev = evaluate(self.inst, sol)
        if ev.feasible:
            state.take(sol, ev.reward)

    def master_mip(self, state: Incumbent, seconds: float) -> None:
        """The restricted master over every pooled column as a MIP (incumbents only)."""
        if not self.col_type or seconds < 0.05:
            return
        t0 = time.perf_counter()
        hs = self.hs
        lp = self.h.getLp()
        m = new_highs(self.prm.log)
        m.setOptionValue("output_flag", bool(self.prm.log))
        m.setOptionValue("threads", int(self.prm.workers))
        m.passModel(lp)
        C = len(self.col_type)
        N = self.N
        if N:
            idx = np.arange(N, dtype=np.int32)
            m.changeRowsBounds(N, idx, np.zeros(N), np.ones(N))
            m.changeColsBounds(N, idx, np.zeros(N), np.zeros(N))
        idx = np.arange(self.n_art, self.n_art + C, dtype=np.int32)
        m.changeColsBounds(C, idx, np.zeros(C), np.ones(C))
        m.changeColsIntegrality(C, idx, np.array([hs.HighsVarType.kInteger] * C))
        m.setOptionValue("time_limit", float(seconds))
        m.setOptionValue("mip_rel_gap", 0.0)
        deadline = time.perf_counter() + seconds
        halt = {"now": False}

        def stop(e) -> None:
            if halt["now"] or time.perf_counter() > deadline:
                e.interrupt()

        def halt_now() -> None:
            halt["now"] = True

        m.cbMipInterrupt.subscribe(stop)
        m.cbSimplexInterrupt.subscribe(stop)
        if state.best is not None:
            start = np.zeros(self.n_art + C)
            ok = True
            for j, tour in enumerate(state.best.tours):
                if tour:
                    t = next(k for k, ty in enumerate(self.types) if j in ty.agents)
                    c = self.col_keys.get((t, tuple(tour)))
                    if c is None:
                        ok = False
                        break
                    start[c] = 1.0
            if ok:
                s = hs.HighsSolution()
                s.col_value = list(start)
                s.value_valid = True
                m.setSolution(s)
        interruptible(m.run, halt_now)  # Ctrl-C: HiGHS stops at its next callback, KeyboardInterrupt re-raised
        sol = m.getSolution()
        if sol.value_valid:
            x = np.asarray(sol.col_value)[self.n_art:]
            chosen = [self.n_art + int(c) for c in np.flatnonzero(x > 0.5)]
            self.offer(state, self.solution_of([c - self.n_art for c in chosen]))
        self.stats["time_mip"] += time.perf_counter() - t0
        self.stats["mip_solves"] = self.stats.get("mip_solves", 0) + 1

    def dive(self, state: Incumbent, allowed, forb, forced, ok: np.ndarray, seconds: float,
             within: Deadline) -> None:
        """Incumbent by diving: fix the largest fractional column to 1, re-solve with heuristic pricing, until
        the LP is integral (or ``seconds`` pass). The node's bounds are restored afterwards."""
        t_end = time.perf_counter() + seconds
        t0 = time.perf_counter()
        h = self.h
        fixed: list[int] = []
        try:
            for _ in range(4 * self.inst.num_agents + 4):
                if time.perf_counter() > t_end or within.remaining() < 0.2:
                    break
                for _round in range(3):
                    if not self.solve_lp(within):
                        return
                    sol = h.getSolution()
                    y = np.asarray(sol.row_dual)
                    pi = np.where(forced, y[: self.N], np.maximum(y[: self.N], 0.0))
                    mu = np.maximum(y[self.N:], 0.0)
                    improving = 0
                    if self.prm.heuristic_neighbours > 0:
                        for t in range(self.T):
                            routes, _, _ = self.price(t, allowed, forb[t], pi, float(mu[t]), False, forced, within)
                            improving += self.add_columns(t, routes, pi, float(mu[t]))
                    if not improving:
                        break
                x = np.asarray(h.getSolution().col_value)
                if np.any(x[: self.n_art] > 1e-9):
                    return
                lam = x[self.n_art:]
                frac = [(v, c) for c, v in enumerate(lam) if 1e-6 < v < 1 - 1e-6 and c not in fixed]
                if not frac:
                    self.offer(state, self.integral_solution(x))
                    return
                _, c = max(frac)
                fixed.append(c)
                h.changeColBounds(self.n_art + c, 1.0, self.inf)
        finally:
            for c in fixed:
                h.changeColBounds(self.n_art + c, 0.0, self.inf)
            self.stats["time_dive"] = self.stats.get("time_dive", 0.0) + time.perf_counter() - t0

    # ---- one node: column generation

    def lagrangian(self, pi: np.ndarray, forced: np.ndarray, ubs: list[float]) -> float:
        val = float(pi.sum()) + sum(len(ty.agents) * max(0.0, u) for ty, u in zip(self.types, ubs, strict=True))
        val += BOUND_MARGIN * (float(np.abs(pi).sum()) + float(self.r.sum()) + 1.0)
        if self.int_rewards and math.isfinite(val):
            val = math.floor(val + 1e-9)
        return val

    def column_generation(self, node: _Node, state: Incumbent, allowed, forb, forced, within: Deadline,
                          on_slow: Any = None, slow_at: float = math.inf) -> tuple[float, np.ndarray | None, bool]:
        """Returns ``(bound, lp solution or None, converged)``; the bound is valid for the node.

        Duals are smoothed (Wentges): pricing runs at ``alpha * center + (1 - alpha) * LP duals``, the center
        being the duals of the best Lagrangian bound so far; any ``pi >= 0`` gives a valid bound, so bounds at
        smoothed duals count too. A round that finds nothing improving the LP at smoothed duals (mispricing) is
        repeated at the LP's own duals, and only a round at the LP's duals ends the node's column generation.
        ``on_slow()`` (the root's incumbent search) runs once the moment ``slow_at`` (``perf_counter``) has passed;
        the search stops at ``within``.
        When the LP is already below what the incumbent prunes, exact pricing looks only for routes above the
        lifted thresholds of :meth:`_lift`; a lifted round that neither prunes nor finds a column is repeated at
        the plain thresholds, so only a plain round (or a prune) ends the node.
        """
        bound = node.bound
        x = None
        center: tuple[np.ndarray, np.ndarray] | None = None
        alpha = self.prm.smoothing
        plain = False  # True: exact pricing at the plain thresholds (see _lift)
        while True:
            if within.remaining() < 0.05:
                return bound, x, False
            if on_slow is not None and x is not None and time.perf_counter() > slow_at:
                on_slow(x)
                on_slow = None
            if not self.solve_lp(within):
                return bound, None, False
            sol = self.h.getSolution()
            x = np.asarray(sol.col_value)
            y = np.asarray(sol.row_dual)
            pi_lp = y[: self.N].copy()  # maximisation: HiGHS's duals of <= rows are >= 0
            pi_lp = np.where(forced, pi_lp, np.maximum(pi_lp, 0.0))
            # nodes in no type's graph: their dual plays no part in pricing (keep the bound tight)
            free = ~allowed.any(axis=0) & ~forced
            pi_lp[free] = 0.0
            mu_lp = np.maximum(y[self.N:], 0.0)
            a = alpha if center is not None else 0.0
            if a > 0.0:
                pi = a * center[0] + (1.0 - a) * pi_lp
                mu = a * center[1] + (1.0 - a) * mu_lp
            else:
                pi, mu = pi_lp, mu_lp
            lp_value = float(self.h.getInfo().objective_function_value)
            improving = 0  # new columns with a positive reduced cost at the LP's duals
            if self.prm.heuristic_neighbours > 0:
                for t in range(self.T):
                    routes, _, _ = self.price(t, allowed, forb[t], pi, float(mu[t]), False, forced, within)
                    improving += self.add_columns(t, routes, pi_lp, float(mu_lp[t]))
                if improving:
                    continue
            lift = None if plain else self._lift(state, pi, mu)
            improving, ubs, exact_all, full = self._exact_round(allowed, forb, forced, pi, mu, pi_lp, mu_lp, lift,
                                                                within)
            plain = plain and not improving
            if full:
                lag = self.lagrangian(pi, forced, ubs)  # valid even when a pricing was cut short (ub bounds it)
                if lag < bound or center is None:
                    center = (pi.copy(), mu.copy())
                bound = min(bound, lag)
                if bound <= self._prune_level(state) or (state.best is not None and meets(state.value, bound)):
                    return bound, x, True
                if exact_all and bound <= lp_value + BOUND_MARGIN * (abs(lp_value) + 1.0):
                    return bound, x, True  # the bound meets the LP: the LP is optimal for the node
            if not improving:
                if lift is not None:
                    plain = True  # the lifted thresholds did not prune the node: price at the plain ones
                    continue
                if a > 0.0:
                    alpha = 0.0  # mispricing: go on at the LP's own duals
                    continue
                if full and exact_all:
                    return bound, x, True
                # a pricing ran out of its time slice (now doubled) without a column: price again

    def _exact_round(self, allowed, forb, forced, pi, mu, pi_lp, mu_lp, lift,
                     within: Deadline) -> tuple[int, list, bool, bool]:
        """Exact pricing of every type, starting with the one after the last round's stop, at duals ``pi, mu``
        (thresholds ``lift`` when given); stops after the first type with columns, except every
        ``full_round_every``-th round in a row, which prices every type so that a Lagrangian bound exists
        (with many types, some type nearly always has columns, and the bound would never move). ``(improving
        columns at the LP's duals, ub per type, every pricing proven, every type priced)``."""
        ubs = [math.inf] * self.T
        improving, exact_all, full = 0, True, True
        for k in range(self.T):
            t = (self._rot + k) % self.T
            routes, ub, exact = self.price(t, allowed, forb[t], pi, float(mu[t]), True, forced, within,
                                           None if lift is None else lift[t])
            exact_all &= exact
            ubs[t] = ub
            improving += self.add_columns(t, routes, pi_lp, float(mu_lp[t]))
            if improving and k < self.T - 1 and self._partial < self.prm.full_round_every - 1:
                # columns found: re-solve the LP before pricing the other types (no bound this round)
                self._rot = (t + 1) % self.T
                full = False
                break
        self._partial = 0 if full else self._partial + 1
        self.stats["exact_rounds"] = self.stats.get("exact_rounds", 0) + 1
        return improving, ubs, exact_all, full

    def _lift(self, state: Incumbent, pi: np.ndarray, mu: np.ndarray) -> list[float] | None:
        """Pricing thresholds per type such that, if no type has a route above its threshold, the Lagrangian
        bound prunes the node: the slack between the prune level and the bound at the plain thresholds
        (``mu_t`` plus the column tolerance), shared over the agents. None when there is no slack."""
        if state.best is None:
            return None
        level = state.value + (1.0 - 1e-6) if self.int_rewards else state.value  # integer bounds are floored
        base = [float(m) + RC_EPS * self.scale for m in mu]
        val = float(pi.sum()) + sum(len(ty.agents) * max(0.0, b) for ty, b in zip(self.types, base, strict=True))
        val += BOUND_MARGIN * (float(np.abs(pi).sum()) + float(self.r.sum()) + 1.0)  # as in lagrangian
        slack = level - val
        if not slack > 1e-9 * self.scale:
            return None
        self.stats["lifted_rounds"] = self.stats.get("lifted_rounds", 0) + 1
        share = 0.999 * slack / sum(len(ty.agents) for ty in self.types)
        return [b + share for b in base]

    def _prune_level(self, state: Incumbent) -> float:
        """A node whose bound is at most this cannot hold a better solution than the incumbent."""
        if state.best is None:
            return -math.inf
        return state.value

    # ---- the tree

    def branch_candidates(self, x: np.ndarray, ok: np.ndarray) -> tuple | None:
        cols = np.flatnonzero(x[self.n_art:] > 1e-9)
        if len(cols) == 0:
            return None
        yt: dict[tuple[int, int], float] = {}
        xa: dict[tuple[int, int, int], float] = {}
        for c in cols:
            lam = float(x[self.n_art + c])
            t = self.col_type[c]
            route = self.col_route[c]
            prev = -1
            for i in route:
                yt[t, i] = yt.get((t, i), 0.0) + lam
                xa[t, prev, i] = xa.get((t, prev, i), 0.0) + lam
                prev = i
            xa[t, prev, -1] = xa.get((t, prev, -1), 0.0) + lam
        best, arg = 0.0, None
        for (t, i), v in yt.items():
            f = min(v - math.floor(v), math.ceil(v) - v)
            if f > FRAC_EPS and f + 1e-9 * self.r[i] > best:
                best, arg = f + 1e-9 * self.r[i], ("node", t, i)
        if arg is not None:
            return arg
        for (t, u, v), val in xa.items():
            f = min(val - math.floor(val), math.ceil(val) - val)
            if f > FRAC_EPS and f > best:
                best, arg = f, ("arc", t, u, v)
        return arg

    def integral_solution(self, x: np.ndarray) -> Solution:
        cols = [int(c) for c in np.flatnonzero(x[self.n_art:] > 0.5)]
        return self.solution_of(cols)


def _reach(bp: _BranchAndPrice) -> np.ndarray:
    """The nodes some agent type can reach at all."""
    reach = np.zeros(bp.N, dtype=bool)
    for ty in bp.types:
        reach |= ty.reach
    return reach


def _trivial_bound(bp: _BranchAndPrice) -> float:
    return float(bp.r[_reach(bp)].sum())


def _may_hand_over(reachable: int, longest: int, compact_nodes: int) -> bool:
    """Whether an instance of ``reachable`` nodes whose warm start's longest route has ``longest`` nodes may go
    to the compact MILP (``compact_nodes``; :data:`COMPACT_LONG_NODES`, :data:`COMPACT_LONG_ROUTE`)."""
    if compact_nodes <= 0 or reachable <= 0:
        return False
    return reachable <= compact_nodes or (reachable <= COMPACT_LONG_NODES and longest >= COMPACT_LONG_ROUTE)


def _hand_over(root_converged: bool, nodes_done: int) -> bool:
    """Whether an instance still open after :data:`COMPACT_SHARE` goes to the compact MILP: its root's pricing
    has not converged, or its tree is slow (fewer than :data:`COMPACT_MIN_NODES` nodes solved)."""
    return not root_converged or nodes_done < COMPACT_MIN_NODES


def _compact(instance: Instance, deadline: Deadline, workers: int, state: Incumbent, bound: float,
             stats: dict[str, Any], hand_over: Any) -> float:
    """The hand-over: ``hand_over`` (the pipeline's hook that runs the compact MILP for the time left); returns the
    smaller bound (both are certified for the float instance) and keeps the better solution. Without the hook,
    or when it cannot run (cvxpy missing), ``bound`` as it is."""
    at = deadline.elapsed()
    # from its own warm start, not the incumbent: reduced-cost fixing against a (near-)optimal incumbent removes
    # that incumbent's own arcs, HiGHS then has no start, and p3.2.p stayed open in 42 s where a cold start
    # proves it in 12-30 s; the better of the two solutions is kept below
    out = None if hand_over is None else hand_over(None, workers=workers)
    if out is None:  # the compact model needs cvxpy
        stats["compact"] = "unavailable"
        return bound
    stats.update(compact="milp", compact_start=round(at, 3), compact_bound=out.bound,
                 compact_status=Status(out.status).value)
    if out.solution is not None:
        ev = evaluate(instance, out.solution)
        if ev.feasible:
            state.take(out.solution, ev.reward)
    if out.bound is not None and math.isfinite(out.bound):
        bound = min(bound, float(out.bound))
        state.trace.append((deadline.elapsed(), bound))
    return bound


def _improve(instance: Instance, state: Incumbent, improve: Any) -> None:
    """Improve the incumbent with ``improve`` (the pipeline's hook running ``pyvrp`` for min(10 s, 5% of the time
    left)); without the hook, or when it cannot run, nothing happens."""
    if improve is None:
        return
    try:
        out = improve(state.best)
    except (ImportError, MssbcrError):  # a reference heuristic that cannot run here only costs the warm start
        return
    if out is not None and out.solution is not None:
        ev = evaluate(instance, out.solution)
        if ev.feasible:
            state.take(out.solution, ev.reward)


def run(instance: Instance, *, time_limit: float | Deadline | None = None, seed: int = 0,
        improve: Any = None, hand_over: Any = None, **params: Any) -> Outcome:
    """Branch-and-price from ``initial`` (see the module docstring). ``improve(solution)`` and
    ``hand_over(None, workers=...)`` are the pipeline's hooks (:mod:`solvers.compose.exact`): PyVRP after a root
    that leaves a gap, and the compact MILP; without them both steps are skipped."""
    deadline = Deadline.after(time_limit)
    prm: BnpParams = make_params(BnpParams, "bnp", params)
    N, M = instance.num_nodes, instance.num_agents
    state, start = Incumbent.warm(instance, prm, deadline)
    bp = _BranchAndPrice(instance, prm, deadline, seed)
    root_bound = _trivial_bound(bp)
    stats = bp.stats
    if N == 0 or root_bound == 0.0:
        if state.best is None:
            state.take(Solution.empty(M), 0.0)
        return Outcome(state.best, Status.OPTIMAL, objective=state.value, bound=state.value,
                       incumbents=state.incumbents, stats=stats)
    # initial columns: the warm start's tours and every reachable single node
    for t, ty in enumerate(bp.types):
        routes = [(int(i),) for i in np.flatnonzero(ty.reach)]
        if start is not None:
            routes += [tuple(start.tours[j]) for j in ty.agents if start.tours[j]]
        bp.add_columns(t, routes)
    tree = _Tree(instance, prm, deadline, bp, state, root_bound, improve)
    reachable = int(_reach(bp).sum())
    longest = max((len(t) for t in state.best.tours), default=0) if state.best is not None else 0
    handover = deadline.limited and _may_hand_over(reachable, longest, prm.compact_nodes)
    # branch-and-price alone for a share of the limit (a child deadline) before a hand-over
    tree.run(deadline.share(COMPACT_SHARE) if handover else deadline)
    final = tree.final_bound()
    if handover and not (state.best is not None and meets(state.value, final)) and deadline.remaining() > 0.5:
        if _hand_over(bool(stats.get("root_converged", False)), tree.nodes_done):
            final = _compact(instance, deadline, prm.workers, state, final, stats, hand_over)
        else:
            tree.resume(deadline)  # the pricing is tractable and the tree moves: branch-and-price goes on alone
            final = tree.final_bound()
    stats.update({
        "nodes": tree.nodes_done, "open_nodes": tree.open_nodes, "columns": len(bp.col_type),
        "warm_start": None if start is None else float(evaluate(instance, start).reward),
    })
    if "root_bound" in stats and state.best is not None and stats["root_bound"] > 0:
        stats["root_gap"] = (stats["root_bound"] - state.value) / stats["root_bound"]
    return state.outcome(final, stats)


class _Tree:
    """The branch-and-bound tree over :class:`_BranchAndPrice` nodes, best bound first: the heap of open
    nodes, the incumbent search at the root, the branching, and the bound of what is left open."""

    def __init__(self, instance: Instance, prm: BnpParams, deadline: Deadline, bp: _BranchAndPrice,
                 state: Incumbent, root_bound: float, improve: Any = None) -> None:
        self.instance, self.prm, self.deadline, self.bp, self.state = instance, prm, deadline, bp, state
        self.improve = improve
        self.within = deadline  # the deadline of the current run (a share of the call's before a hand-over)
        self.root_bound = root_bound
        state.trace.append((deadline.elapsed(), root_bound))
        self.heap: list[tuple[float, int, _Node]] = []
        self.counter = 0
        heapq.heappush(self.heap, (-root_bound, self.counter, _Node(root_bound, ())))
        self.tol_pruned = -math.inf  # largest bound of a node pruned only because it met the incumbent within tol.
        self.nodes_done = 0
        self.open_nodes = 0
        self.root_done = False
        self.incumbent_search_done = False
        self.last_mip_pool = 0
        self.global_bound = root_bound
        self.current: _Node | None = None

    def run(self, within: Deadline) -> None:
        """Solve open nodes, best bound first, until none is left or ``within`` is (nearly) spent."""
        self.within = within
        while self.heap:
            if within.remaining() < 0.1:
                break
            _negb, _, node = heapq.heappop(self.heap)
            self.current = node
            if self._pruned(node.bound) or not self._process(node):
                if self.current is not None:  # the search stops at this node
                    break
            self.current = None

    def resume(self, within: Deadline) -> None:
        """Go on after :meth:`run` stopped for time: the node it was solving goes back on the heap (its columns
        stay in the pool), then :meth:`run` again, until ``within``."""
        if self.current is not None:
            self.counter += 1
            heapq.heappush(self.heap, (-self.current.bound, self.counter, self.current))
            self.current = None
        self.run(within)

    def _pruned(self, bound: float) -> bool:
        """Whether the incumbent prunes a node of ``bound`` (within the optimality tolerance: the bound still
        counts for the final bound)."""
        state = self.state
        if state.best is not None and bound <= state.value:
            self.current = None
            return True
        if state.best is not None and meets(state.value, bound):
            self.tol_pruned = max(self.tol_pruned, bound)
            self.current = None
            return True
        return False

    def _process(self, node: _Node) -> bool:
        """Solve ``node`` by column generation, then prune it, take its integral solution or branch. False when
        the search must stop here (time, or a pricing that could not finish with nothing to branch on; the node
        stays open with its bound)."""
        bp, state, within = self.bp, self.state, self.within
        allowed, forb, forced, ok = bp.apply(node.decisions)

        def search(x_now: np.ndarray | None, b: float = node.bound) -> None:
            self._incumbent_search(b, x_now, allowed, forb, forced, ok, node)

        # the root's incumbent search runs at the latest a third of the way from the call's start to ``within``
        slow_at = self.deadline.start + (within.end - self.deadline.start) / 3
        bound, x, converged = bp.column_generation(node, state, allowed, forb, forced, within,
                                                   None if self.root_done else search, slow_at)
        node.bound = bound
        self.nodes_done += 1
        if not self.root_done:
            self._root_done(bound, x, converged)
            if not self.incumbent_search_done:
                self._incumbent_search(bound, x, allowed, forb, forced, ok, node)
        if x is not None and converged and state.best is not None and bound <= state.value:
            self.current = None
            return True
        if x is None or not converged:
            # interrupted (time) or a pricing that could not finish: keep the node open with its bound
            if within.remaining() < 0.1:
                return False
            if x is None:
                raise SolverError(f"bnp: HiGHS could not solve the restricted master LP ({bp.last_lp_status})")
        cand = bp.branch_candidates(x, ok)
        if cand is None:
            # integral LP optimum: a solution (artificials at 0 unless the node is infeasible)
            if np.all(x[: bp.n_art] < 1e-9):
                bp.offer(state, bp.integral_solution(x))
            if converged:
                if state.best is not None and not bound <= state.value and meets(state.value, bound):
                    self.tol_pruned = max(self.tol_pruned, bound)
                self.current = None
                return True
            return False  # pricing could not finish and nothing to branch on: stop with the node's bound
        if meets(max(state.value, 0.0), bound) and state.best is not None:
            self.tol_pruned = max(self.tol_pruned, bound)
            self.current = None
            return True
        self._branch(node, cand, bound)
        return True

    def _root_done(self, bound: float, x: np.ndarray | None, converged: bool) -> None:
        self.root_done = True
        stats = self.bp.stats
        stats["root_bound"] = bound
        stats["root_lp"] = float(self.bp.h.getInfo().objective_function_value) if x is not None else None
        stats["root_converged"] = converged
        stats["root_time"] = self.deadline.elapsed()
        stats["root_columns"] = len(self.bp.col_type)

    def _open_gap(self, bound_now: float) -> bool:
        state = self.state
        return state.best is None or not (bound_now <= state.value or meets(state.value, bound_now))

    def _incumbent_search(self, bound_now: float, x_now: np.ndarray | None, allowed, forb, forced, ok,
                          node: _Node) -> None:
        """The root's incumbent search: master MIP, then pyvrp and a dive while a gap remains."""
        bp, prm, within, state = self.bp, self.prm, self.within, self.state
        self.incumbent_search_done = True
        if prm.root_mip and within.remaining() > 0.3:
            bp.master_mip(state, within.share(0.25, 20.0).seconds)
            self.last_mip_pool = len(bp.col_type)
        if prm.warm_start and self.instance.num_nodes >= 15 and self._open_gap(bound_now):
            _improve(self.instance, state, self.improve)  # only when the root left a gap
            if state.best is not None:  # its routes join the pool (the tree's later MIPs can use them)
                for t, ty in enumerate(bp.types):
                    bp.add_columns(t, [tuple(state.best.tours[j]) for j in ty.agents if state.best.tours[j]])
        if x_now is not None and prm.dive and self._open_gap(bound_now) and within.remaining() > 0.5:
            bp.dive(state, allowed, forb, forced, ok, within.share(0.1, 10.0).seconds, within)
            bp.apply(node.decisions)  # the dive changed column bounds: the node's own come back

    def _branch(self, node: _Node, cand: tuple, bound: float) -> None:
        """Push the two children of ``node`` on candidate ``cand``; the master MIP again when the pool has grown;
        the global bound lowered when the open nodes allow."""
        bp, prm, within, state, stats = self.bp, self.prm, self.within, self.state, self.bp.stats
        key = f"branch_{cand[0]}"
        stats[key] = stats.get(key, 0) + 1
        if cand[0] == "node":
            _, t, i = cand
            kids = [("rm_node", t, i, -1), ("only", t, i, -1)]
        else:
            _, t, u, v = cand
            kids = [("rm_arc", t, u, v), ("force_arc", t, u, v)]
        for d in kids:
            self.counter += 1
            heapq.heappush(self.heap, (-bound, self.counter, _Node(bound, (*node.decisions, d), node.depth + 1)))
        self.current = None
        if prm.root_mip and len(bp.col_type) > 1.5 * self.last_mip_pool + 50 and within.remaining() > 1.0:
            bp.master_mip(state, within.share(0.05, 5.0).seconds)
            self.last_mip_pool = len(bp.col_type)
        open_b = max([-b for b, _, _ in self.heap], default=-math.inf)
        gb = max(open_b, self.tol_pruned, state.value)
        if gb < self.global_bound:
            self.global_bound = gb
            state.trace.append((self.deadline.elapsed(), gb))

    def final_bound(self) -> float:
        """The largest bound left: open nodes (the one being solved included), tolerance-pruned ones and the
        incumbent, at most the root's trivial bound, raised to the incumbent when it meets it."""
        state = self.state
        open_bounds = [nd.bound for _, _, nd in self.heap]
        if self.current is not None:
            open_bounds.append(self.current.bound)
        self.open_nodes = len(open_bounds)
        final = max([*open_bounds, self.tol_pruned, state.value if state.best is not None else 0.0])
        final = min(final, self.root_bound)
        if state.best is not None and meets(state.value, final):
            final = max(final, state.value)
        return final


def warm_up() -> None:
    """Compile the pricing kernels: branch-and-price alone on the tiny warm-up instance (the warm-up of the
    ``bnp`` method, its pipeline's stages included, is :func:`solvers.compose.exact.warm_up_bnp`)."""
    from solvers.routing.warmup import tiny_instance

    run(tiny_instance(), time_limit=None, seed=0, warm_start=False)
