"""The primal heuristics of branch-and-price, for incumbents: the restricted master over every pooled column
as a MIP, and a dive (fix the largest fractional column, re-price heuristically, repeat)."""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Solution, evaluate

from .._skeleton import Incumbent, new_highs, run_highs
from .params import BnpParams
from .problem import _Type


class Primal:
    """The primal heuristics' part of :class:`~solvers.exact.bnp.core._BranchAndPrice`."""

    hs: Any
    h: Any
    inf: float
    inst: Instance
    prm: BnpParams
    types: list[_Type]
    N: int
    T: int
    n_art: int
    col_type: list[int]
    col_keys: dict[tuple[int, tuple[int, ...]], int]
    col_cyclic: list[int]
    stats: dict[str, Any]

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
        run_highs(m, seconds)
        sol = m.getSolution()
        if sol.value_valid:
            x = np.asarray(sol.col_value)[self.n_art :]
            chosen = [self.n_art + int(c) for c in np.flatnonzero(x > 0.5)]
            self.offer(state, self.solution_of([c - self.n_art for c in chosen]))
        self.stats["time_mip"] += time.perf_counter() - t0
        self.stats["mip_solves"] = self.stats.get("mip_solves", 0) + 1

    def dive(self, state: Incumbent, allowed, forb, forced, ok: np.ndarray, seconds: float, within: Deadline) -> None:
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
                    mu = np.maximum(y[self.N :], 0.0)
                    improving = 0
                    if self.prm.heuristic_neighbours > 0:
                        for t in range(self.T):
                            sig = mu[self.T :]
                            routes, _, _ = self.price(
                                t, allowed, forb[t], pi, float(mu[t]), False, forced, within, None, sig
                            )
                            improving += self.add_columns(t, routes, pi, float(mu[t]), sig)
                    if not improving:
                        break
                x = np.asarray(h.getSolution().col_value)
                if np.any(x[: self.n_art] > 1e-9):
                    return
                lam = x[self.n_art :]
                cyclic = set(self.col_cyclic)  # (ng_columns) never part of an integral solution: never fixed
                frac = [(v, c) for c, v in enumerate(lam) if 1e-6 < v < 1 - 1e-6 and c not in fixed and c not in cyclic]
                if not frac and any(lam[c] > 1e-6 for c in cyclic if c < len(lam)):
                    return  # fractional on cyclic columns alone: nothing the dive may fix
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
