"""Pricing orchestration of branch-and-price: one agent type's local graph on the reduced prizes, the
restricted (heuristic) or exact labelling kernel on it (:mod:`solvers.exact._pricing`), and the ng-route loop
that grows the neighbourhoods on the cycles it returns (DSSR)."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from mssbcr import Deadline

from .._pricing import Graph
from .._skeleton import interruptible
from .params import RC_EPS, BnpParams
from .problem import _grow_ng, _Type

#: Seeds of the local-search pricing (:meth:`Pricing.improve`): the LP's routes of a type, largest value first.
IMPROVE_SEEDS = 40
#: The label store limit of a pricing call under the heuristic dominance (``relaxed_pricing``).
RELAXED_LABELS = 400_000


class Pricing:
    """The pricing's part of :class:`~solvers.exact.bnp.core._BranchAndPrice`."""

    prm: BnpParams
    types: list[_Type]
    D: int
    dist: np.ndarray
    sp: np.ndarray
    skip: float | None
    metric: bool
    ng: np.ndarray | None
    r: np.ndarray
    scale: float
    slice: list[float]
    stats: dict[str, Any]
    n_art: int
    ng_live: bool
    col_type: list[int]
    col_route: list[tuple[int, ...]]
    local_cuts: Any
    reset_cost: Any
    fixed_graph: Any
    fixed_arcs: Any

    def improve(
        self, t: int, allowed: np.ndarray, forb: set, pi: np.ndarray, mu: float, x: np.ndarray
    ) -> list[tuple[int, ...]]:
        """Heuristic columns of type ``t``: the routes of type ``t`` in the LP solution ``x`` (at most
        :data:`IMPROVE_SEEDS`, largest value first) filled up on the reduced prizes ``r - pi`` by
        :func:`~solvers.exact._pricing.improve.improve_routes`; those of reduced cost above ``mu`` (a
        proposal: :meth:`add_columns` keeps the elementary ones that fit the checker's budget)."""
        from .._pricing.improve import improve_routes

        prize_all, nodes = self._candidates(t, allowed, pi)
        lam = x[self.n_art :]
        cols = [int(c) for c in np.flatnonzero(lam > 1e-9) if self.col_type[c] == t]
        if len(nodes) == 0 or not cols:
            return []
        cols = sorted(cols, key=lambda c: -lam[c])[:IMPROVE_SEEDS]
        local = np.full(self.N, -1, dtype=np.int32)
        local[nodes] = np.arange(len(nodes), dtype=np.int32)
        seeds = np.full((len(cols), max(len(self.col_route[c]) for c in cols)), -1, dtype=np.int32)
        for row, c in enumerate(cols):
            mapped = [int(local[i]) for i in dict.fromkeys(self.col_route[c]) if local[i] >= 0]  # (ng: a cycle)
            seeds[row, : len(mapped)] = mapped
        g = self._pricing_graph(t, nodes, forb, prize_all)
        thr = mu + RC_EPS * self.scale
        t0 = time.perf_counter()
        budget, moves = float(self.types[t].budget), int(self.prm.improve_moves)
        out, _vals, m = improve_routes(g.cs, g.cc, g.ce, g.prize, budget, seeds, thr, moves)
        self.stats["time_improve"] = self.stats.get("time_improve", 0.0) + time.perf_counter() - t0
        return [tuple(int(nodes[v]) for v in out[q][out[q] >= 0]) for q in range(m)]

    def price(
        self,
        t: int,
        allowed: np.ndarray,
        forb: set,
        pi: np.ndarray,
        mu: float,
        exact: bool,
        forced: np.ndarray,
        within: Deadline,
        lift: float | None = None,
        sigma: np.ndarray | None = None,
        relaxed: bool = False,
    ) -> tuple[list[tuple[int, ...]], float, bool]:
        """Elementary routes of type ``t`` with reduced cost > 0 (prize above ``lift`` when given), and ``ub``
        (exact only: a bound on the best elementary route's prize, at least the threshold). Not ``exact``: the
        restricted labelling, or with ``relaxed`` the bidirectional one under the heuristic dominance (on length
        and prize alone, :data:`~solvers.exact._pricing.labels.RELAXED`). The exact pricing
        runs over ng-routes: while it returns routes of positive reduced cost and none of them is elementary,
        the neighbourhoods grow on their cycles and it runs again (every run's ``ub`` is valid; the smallest is
        returned). ``sigma``: the subset-row cuts' duals (:mod:`.cuts`; None: priced without them, which only
        overestimates a route's reduced cost)."""
        prize_all, nodes = self._candidates(t, allowed, pi, sigma)
        thr = mu + RC_EPS * self.scale if lift is None else max(lift, mu + RC_EPS * self.scale)
        if len(nodes) == 0:
            return [], max(thr, 0.0), True
        rem = within.remaining()
        if rem < 0.05:
            return [], math.inf, False  # no time left: no route, the trivial bound
        graph = self._pricing_graph(t, nodes, forb, prize_all, np.flatnonzero(allowed[t]))
        cuts = self.local_cuts(nodes, sigma)
        deadline = time.perf_counter() + max(0.02, rem - 0.05)  # the heuristic pricing stops at the time limit
        work = 2**62
        if exact:
            # a slice per type (seconds, or labelling work with slice_work), doubled each time it ran out without
            # a column, and at most half the time left: a call cut short still bounds its type (ub) and returns
            # the routes it found
            seconds = min(0.5 * rem, rem - 0.1)
            if self.prm.slice_work > 0:
                work = int(self.slice[t])
            else:
                seconds = min(self.slice[t], seconds)
            deadline = time.perf_counter() + max(0.02, seconds)
        best_ub = math.inf
        if exact and self.ng_live:
            # ng-routes enter the master as they are: one run at the solve's neighbourhoods, cycles included
            ngl = self.ng[np.ix_(nodes, nodes)]
            routes, ub, complete = self._kernel(t, nodes, graph, thr, exact, ngl, deadline, work, cuts)
            if not complete and not routes:
                self.slice[t] *= 2.0
            return routes, float(ub), complete
        # the neighbourhoods this call grows: its own copy of the base ones (ng_memory "call"), or the solve's
        ng = None
        if exact and self.ng is not None:
            ng = self.ng.copy() if self.prm.ng_memory == "call" else self.ng
        while True:
            ngl = None if ng is None else ng[np.ix_(nodes, nodes)]
            routes, ub, complete = self._kernel(t, nodes, graph, thr, exact, ngl, deadline, work, cuts, relaxed)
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

    def _candidates(
        self, t: int, allowed: np.ndarray, pi: np.ndarray, sigma: np.ndarray | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """``(reduced prizes r - pi of every node, the nodes type t may visit)``; on a metric matrix only those of
        positive reduced prize (skipping one never lengthens a route), or, under limited-memory cuts of duals
        ``sigma``, of positive prize plus :meth:`~.cuts.Cuts.reset_cost` (skipping one may join two parts of a
        route that pay a cut apart)."""
        prize_all = self.r - pi
        cand = allowed[t].copy()
        if self.metric:
            reset = self.reset_cost(sigma)
            cand &= prize_all + (0.0 if reset is None else reset) > 0
        return prize_all, np.flatnonzero(cand)

    def _pricing_graph(
        self, t: int, nodes: np.ndarray, forb: set, prize_all: np.ndarray, through: np.ndarray | None = None
    ) -> Graph:
        """The local graph of type ``t`` on ``nodes`` (global indices), with the arcs in ``forb`` removed; with
        ``through`` (the vertices the type may visit), also without the arcs the root fixed
        (:meth:`~.fixing.ArcFixing.fixed_graph`: each with its detour through the vertices of ``through`` left
        out of ``nodes``)."""
        ty = self.types[t]
        locs = nodes + self.D
        fixed = None if through is None else self.fixed_graph(t, nodes, through, forb)
        if fixed is not None:
            cs, cc, ce = fixed
            forb = set()  # (applied before the detours)
        else:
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
        return Graph(
            cs,
            cc,
            ce,
            np.ascontiguousarray(self.sp[np.ix_(locs, locs)]),
            np.ascontiguousarray(self.sp[locs, ty.end]),
            np.ascontiguousarray(self.sp[ty.start, locs]),
            np.ascontiguousarray(prize_all[nodes]),
        )

    def _kernel(
        self,
        t: int,
        nodes: np.ndarray,
        g: Graph,
        thr: float,
        exact: bool,
        ng: np.ndarray | None,
        deadline: float,
        work: int = 2**62,
        cuts: tuple[np.ndarray, np.ndarray] | None = None,
        relaxed: bool = False,
    ) -> tuple[list[tuple[int, ...]], float, bool]:
        """One labelling run on the local graph ``g`` of ``nodes`` (global indices): exact (``ng``: the local
        neighbourhoods, None = elementary; at most ``work`` labelling work) or restricted to the nearest
        successors, or (``relaxed``) bidirectional under the heuristic dominance, with the subset-row cuts ``cuts``
        (:meth:`~.cuts.Cuts.local_cuts`); ``(routes in global indices, ub, complete)``; ``ub`` bounds nothing
        unless ``exact``."""
        from .._pricing import bidir_pricing, label_pricing, ng_bits
        from .._pricing.labels import RELAXED

        n = len(nodes)
        ty = self.types[t]
        K = self.prm.columns_per_pricing
        bits = ng_bits(np.ones((n, n), dtype=bool) if ng is None else ng)
        # (the skip dominance assumes that skipping a vertex never lengthens a route: not so without fixed arcs)
        skip = -1.0 if self.skip is None or self.fixed_arcs(t) is not None else float(self.skip)
        if relaxed and not exact:
            args = (g, float(ty.relaxed), float(thr), K, 2**62, RELAXED_LABELS, RELAXED, bits)
            fn = bidir_pricing
            qb = int(self.prm.qpath_buckets)
        elif exact and self.prm.bidirectional:
            args = (g, float(ty.relaxed), float(thr), K, work, self.prm.max_labels, skip, bits)
            fn = bidir_pricing
            qb = int(self.prm.qpath_buckets)
        else:
            if exact:
                succ, nsucc, work_limit, max_labels = np.tile(np.arange(n), (n, 1)), n, work, self.prm.max_labels
            else:
                nsucc = min(n, self.prm.heuristic_neighbours)
                succ = np.argsort(g.cc, axis=1, kind="stable")[:, :nsucc]
                work_limit, max_labels = 2_000_000, 200_000
            args = (
                g,
                float(ty.relaxed),
                float(thr),
                succ.astype(np.int64),
                nsucc,
                K,
                work_limit,
                max_labels,
                skip,
                bits,
            )
            fn = label_pricing
            qb = int(self.prm.qpath_buckets) if exact else 0  # the heuristic pricing: its cheap bound alone
        t0 = time.perf_counter()
        stop = np.zeros(1, dtype=np.int64)  # the kernel returns within milliseconds once stop[0] is set
        extra = (self.prm.join_bound,) if fn is bidir_pricing else ()
        _, routes, m, ub, work, complete, _ = interruptible(
            lambda: fn(*args, stop, qb, cuts, *extra), lambda: stop.__setitem__(0, 1), deadline
        )
        self.stats["time_pricing"] += time.perf_counter() - t0
        self.stats["pricing_calls"] += 1
        self.stats["labels_work"] += int(work)
        if exact:
            self.stats["exact_pricing_calls"] += 1
            if not complete:
                self.stats["incomplete_pricing"] += 1
        out = [tuple(int(nodes[v]) for v in routes[q][routes[q] >= 0]) for q in range(m)]
        return out, float(ub), bool(complete)
