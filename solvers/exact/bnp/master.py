"""The restricted master LP of branch-and-price in HiGHS: its rows (one per node, ``<= 1`` or ``= 1`` where
branching forces the node, one per agent type, ``<= m_t``, then the subset-row cuts of :mod:`.cuts`), the
column pool (elementary, checker-feasible
routes; columns ``0..N-1`` are the artificial columns of the node rows), a node's column bounds, and reading
solutions back."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Solution
from mssbcr.solution import within_budget

from .._common import tour_length
from .._skeleton import new_highs
from .branching import Decision, restrictions
from .cuts import Cuts
from .params import RC_EPS, BnpParams
from .problem import _grow_ng, _Type, ng_route


class Master(Cuts):
    """The master's part of :class:`~solvers.exact.bnp.core._BranchAndPrice` (its attributes are set there)."""

    hs: Any
    inst: Instance
    prm: BnpParams
    types: list[_Type]
    N: int
    T: int
    r: np.ndarray
    scale: float
    big: float
    stats: dict[str, Any]
    ng: np.ndarray | None
    col_cyclic: list[int]  # pooled ng-routes with a cycle that are still ng-routes (ng_columns)
    col_dead: list[int]  # pooled columns that are no longer ng-routes (out of every LP)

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

    def add_columns(
        self,
        t: int,
        routes: list[tuple[int, ...]],
        pi: np.ndarray | None = None,
        mu: float = 0.0,
        sigma: np.ndarray | None = None,
    ) -> int:
        """Add the checker-feasible, new routes of type ``t``; returns how many were added (with duals
        ``pi``, ``mu`` and the cuts' ``sigma``: how many of them have a positive reduced cost there)."""
        ty = self.types[t]
        costs, starts, index, vals = [], [], [], []
        nnz = 0
        positive = 0
        for route in routes:
            key = (t, route)
            if not route or key in self.col_keys:
                continue
            cyclic = len(set(route)) < len(route)
            if cyclic and not (self.ng_live and ng_route(route, self.ng)):
                if self.ng_live:  # (a pricing route that is no ng-route: counted, the tests want none)
                    self.stats["ng_rejected"] = self.stats.get("ng_rejected", 0) + 1
                continue  # a column is elementary, or (ng_columns) an ng-route of the current neighbourhoods
            L = tour_length(self.inst, ty.agents[0], route)
            if not within_budget(L, ty.budget):
                continue  # only the relaxed budget admits it: it stays out (the bound counted it)
            self.col_keys[key] = self.n_art + len(self.col_type)
            self.col_type.append(t)
            self.col_route.append(route)
            if cyclic:
                self.col_cyclic.append(len(self.col_type) - 1)
                self.stats["ng_cyclic_columns"] = self.stats.get("ng_cyclic_columns", 0) + 1
            rew = float(self.r[list(route)].sum())  # a node visited twice counts twice (as in pricing)
            self.col_reward.append(rew)
            coefs = self.cut_coefficients(route)
            if pi is None:
                positive += 1
            else:
                pay = sum(float(sigma[k]) * a for k, a in coefs) if sigma is not None and len(sigma) else 0.0
                if rew - float(pi[list(route)].sum()) - mu - pay > RC_EPS * self.scale:
                    positive += 1
            rows, counts = np.unique(np.asarray(route, dtype=np.int64), return_counts=True)
            costs.append(rew)
            starts.append(nnz)
            index.extend(rows.tolist())
            index.append(self.N + t)
            vals.extend([*counts.astype(float).tolist(), 1.0])
            index.extend(self.N + self.T + k for k, _ in coefs)
            vals.extend(a for _, a in coefs)
            nnz += len(rows) + 1 + len(coefs)
        if costs:
            k = len(costs)
            self.h.addCols(
                k,
                np.asarray(costs),
                np.zeros(k),
                np.full(k, self.inf),
                nnz,
                np.asarray(starts, dtype=np.int32),
                np.asarray(index, dtype=np.int32),
                np.asarray(vals),
            )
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
        # the value, kept: HiGHS's info does not survive a column added after the run
        self.lp_value = float(h.getInfo().objective_function_value)
        return ms == self.hs.HighsModelStatus.kOptimal

    @property
    def ng_live(self) -> bool:
        """Whether ng-route columns are in use: ``ng_columns`` and neighbourhoods smaller than the graph."""
        return self.prm.ng_columns and self.ng is not None

    def drop_cycles(self, x: np.ndarray) -> int:
        """``ng_columns``: grow the neighbourhoods on the cycles of the columns that ``x`` uses, and take every
        pooled column that is no longer an ng-route out of the LP (for good: neighbourhoods only grow); how many
        columns of ``x`` had a cycle (0: ``x`` uses elementary routes alone)."""
        lam = x[self.n_art :]
        used = [c for c in self.col_cyclic if c < len(lam) and lam[c] > 1e-9]  # (x may predate columns)
        if not used:
            return 0
        _grow_ng(self.ng, [self.col_route[c] for c in used])
        alive = [ng_route(self.col_route[c], self.ng) for c in self.col_cyclic]
        dead = [c for c, a in zip(self.col_cyclic, alive, strict=True) if not a]
        self.col_cyclic = [c for c, a in zip(self.col_cyclic, alive, strict=True) if a]
        self.col_dead.extend(dead)
        idx = np.asarray(dead, dtype=np.int32) + self.n_art
        self.h.changeColsBounds(len(dead), idx, np.zeros(len(dead)), np.zeros(len(dead)))
        self.stats["ng_dropped_columns"] = self.stats.get("ng_dropped_columns", 0) + len(dead)
        return len(used)

    # ---- node restrictions

    def restrictions(self, decisions: tuple[Decision, ...]) -> tuple[np.ndarray, list[set], np.ndarray]:
        """``(allowed (T, N) bool, forbidden arcs per type as {(u, v)} with -1 = depot, forced (N,) bool)``."""
        return restrictions([ty.reach for ty in self.types], self.N, decisions)

    def _incidence(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The pool's routes as flat arrays ``(type of each visit, node of each visit, first visit of each
        column)``, rebuilt when the pool has grown (every column is a non-empty route)."""
        C = len(self.col_type)
        cached = getattr(self, "_inc", None)
        if cached is None or cached[0] != C:
            lengths = np.fromiter((len(r) for r in self.col_route), dtype=np.int64, count=C)
            nodes = np.fromiter((i for r in self.col_route for i in r), dtype=np.int64, count=int(lengths.sum()))
            types = np.repeat(np.asarray(self.col_type, dtype=np.int64), lengths)
            starts = np.concatenate(([0], np.cumsum(lengths)[:-1])) if C else np.zeros(0, dtype=np.int64)
            self._inc = cached = (C, types, nodes, starts)
        return cached[1], cached[2], cached[3]

    def column_ok(self, allowed: np.ndarray, forb: list[set]) -> np.ndarray:
        """Which pool columns a node with ``allowed`` nodes per type and forbidden arcs ``forb`` admits."""
        C = len(self.col_type)
        if C == 0:
            return np.ones(0, dtype=bool)
        types, nodes, starts = self._incidence()
        ok = ~np.logical_or.reduceat(~allowed[types, nodes], starts)
        if self.col_dead:
            ok[self.col_dead] = False
        if any(forb):
            for c in np.flatnonzero(ok):
                f = forb[self.col_type[c]]
                if not f:
                    continue
                prev = -1
                for i in (*self.col_route[c], -1):
                    if (prev, i) in f:
                        ok[c] = False
                        break
                    prev = i
        return ok

    def apply(self, decisions: tuple[Decision, ...]) -> tuple[np.ndarray, list[set], np.ndarray, np.ndarray]:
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

    def integral_solution(self, x: np.ndarray) -> Solution:
        """The elementary columns at 1 in ``x`` (a cyclic ng-route column is at most 1/2, within tolerances)."""
        cyclic = set(self.col_cyclic)
        cols = [int(c) for c in np.flatnonzero(x[self.n_art :] > 0.5) if int(c) not in cyclic]
        return self.solution_of(cols)
