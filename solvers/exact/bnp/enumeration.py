"""Route enumeration (Baldacci, Christofides & Mingozzi 2008), the step that closes a small gap: at the root, and at
the tree's nodes whose gap is smaller still.

At duals ``pi >= 0`` with per-type bounds ``ub_t`` on the best route's reduced prize, the Lagrangian bound is
``L = sum_i pi_i + sum_t m_t max(0, ub_t)``, and a solution ``S`` is worth at most
``sum_i pi_i + sum_{c in S} (r_c - pi . a_c)``. Each type's other ``m_t - 1`` routes are worth at most
``max(0, ub_t)``, so a route ``c`` of type ``t`` in a solution better than the incumbent ``z`` has reduced prize
above ``max(0, ub_t) - (L - z)`` (with integer rewards, ``>= max(0, ub_t) - (L - z - 1)``: better means by
at least one). :func:`~solvers.exact._pricing.enumeration.enumerate_routes` lists every such elementary route
of every type; the set packing over them (node rows ``<= 1``, type rows ``<= m_t``) solved by HiGHS as a MIP
holds every solution better than ``z``, so ``max(z, its dual bound)`` is a certified bound on the whole problem
and, once HiGHS proves its MIP, the optimum. The enumeration gives up past ``enumeration_labels`` labels (then
nothing is concluded and the tree goes on); it runs when the root's relative gap is at most
``enumeration_gap``, and at a tree node when the node's is at most ``node_enumeration``.

At a tree node the same holds for the node's subtree: its duals are free at its forced nodes (whose rows the
node's solutions meet with equality, so ``pi . a`` sums to ``sum pi`` there as above), its routes walk only the
vertices and arcs it allows, and the MIP's forced rows are ``= 1``; its bound then replaces the node's. Cut duals
``sigma >= 0`` only lower a route's reduced prize, so listing by the prize without them lists a superset.
Valid for any matrix: the labelling walks the direct arcs, keeps every vertex the type may
visit (whatever its reduced prize), and only the checker's budget admits a route.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Solution
from mssbcr.solution import within_budget

from .._common import floor_to_unit, tour_length
from .._skeleton import Incumbent, interruptible, new_highs, run_highs
from .params import BnpParams
from .problem import _Type

#: Routes one type's enumeration may list (the MIP's columns) before it gives up.
MAX_ROUTES = 500_000


class Enumeration:
    """The root enumeration's part of :class:`~solvers.exact.bnp.core._BranchAndPrice`."""

    N: int
    T: int
    types: list[_Type]
    r: np.ndarray
    unit: float
    scale: float
    hs: Any
    inst: Instance
    prm: BnpParams
    stats: dict[str, Any]

    def enumerate_node(
        self,
        state: Incumbent,
        lag: tuple[float, np.ndarray, list[float]],
        allowed: np.ndarray,
        within: Deadline,
        forb: list[set] | None = None,
        forced: np.ndarray | None = None,
        max_labels: int | None = None,
        packing: Callable[[], Deadline] | None = None,
        level: float | None = None,
    ) -> float | None:
        """The certified bound after enumerating at a node's Lagrangian ``lag`` (``(L, pi, ubs)``, L unrounded:
        the column generation's best, :attr:`~.colgen.ColumnGeneration.node_lag`; an improving solution found is
        offered to ``state``), or None when the enumeration could not finish. The root's by default; a tree
        node's with its forbidden arcs ``forb`` (per type) and ``forced`` nodes, its labels capped at
        ``max_labels`` (default ``enumeration_labels``). The listing runs within ``within``, the packing within
        the deadline ``packing()`` gives once the listing is done (default: ``within`` too). With ``level`` above
        the incumbent's, only the solutions better than ``level`` are listed: the bound is then ``level`` where
        none is found, and the best of them, proven, where one is."""
        t0 = time.perf_counter()
        if state.best is None:
            self.offer(state, Solution.empty(self.inst.num_agents))  # worth 0: the threshold below starts there
        z = state.level if level is None else max(state.level, level)  # (the cutoff's when higher)
        L, pi, ubs = lag[0], lag[1], [max(0.0, float(u)) for u in lag[2]]
        if self.unit:  # better: worth a multiple of the unit above the incumbent's (or the cutoff's) floor
            z = floor_to_unit(z, self.unit, 1e-9)
        slack = (L - z - self.unit) if self.unit else (L - z)
        if not math.isfinite(slack):
            return None
        if slack < 0:
            return z
        tol = 1e-9 * self.scale * (self.N + 1)
        columns: dict[tuple[int, frozenset], tuple[float, tuple[int, ...]]] = {}
        for t in range(self.T):
            arcs = set() if forb is None else forb[t]
            found = self._enumerate_type(t, allowed, pi, ubs[t] - slack - tol, within, arcs, max_labels)
            if found is None:
                self.stats["enumeration_time"] = time.perf_counter() - t0
                return None
            for length, route in found:
                key = (t, frozenset(route))
                if key not in columns or length < columns[key][0]:
                    columns[key] = (length, route)
        self.stats["enumerated_routes"] = len(columns)
        window = within if packing is None else packing()
        if window.limited and window.remaining() < 0.2:
            self.stats["enumeration_time"] = time.perf_counter() - t0
            return None
        cols = [(t, route) for (t, _), (_, route) in columns.items()]
        bound = self._packing_mip(state, cols, window, forced, z)
        self.stats["enumeration_time"] = time.perf_counter() - t0
        return None if bound is None else max(bound, z)

    def _enumerate_type(
        self,
        t: int,
        allowed: np.ndarray,
        pi: np.ndarray,
        thr: float,
        within: Deadline,
        forb: set,
        max_labels: int | None,
    ) -> list[tuple[float, tuple[int, ...]]] | None:
        """Every checker-feasible elementary route of type ``t`` with reduced prize ``>= thr`` that avoids the arcs
        ``forb``: ``(length, route)`` pairs; None when the enumeration gave up."""
        from .._pricing.enumeration import enumerate_routes

        ty = self.types[t]
        nodes = np.flatnonzero(allowed[t])
        if nodes.size == 0:
            return []
        g = self._pricing_graph(t, nodes, forb, self.r - pi, nodes)  # (without the arcs the root fixed)
        stop = np.zeros(1, dtype=np.int64)
        cap = int(self.prm.enumeration_labels if max_labels is None else max_labels)
        args = (g, float(ty.relaxed), float(thr), cap, MAX_ROUTES, stop)
        starts, verts, _, lengths, complete, labels = interruptible(
            lambda: enumerate_routes(*args, int(self.prm.qpath_buckets)),
            lambda: stop.__setitem__(0, 1),
            time.perf_counter() + max(0.0, within.remaining() - 0.1),
        )
        self.stats["enumeration_labels"] = self.stats.get("enumeration_labels", 0) + int(labels)
        if not complete:
            self.stats["enumeration_gave_up"] = True
            return None
        out = []
        for q in range(len(starts) - 1):
            if q % 4096 == 0 and within.expired():
                return None
            route = tuple(int(v) for v in nodes[verts[starts[q] : starts[q + 1]]])
            length = float(lengths[q])
            if length + 1e-9 * (1.0 + abs(length)) > ty.budget:  # near the budget: the checker's own sum decides
                length = tour_length(self.inst, ty.agents[0], route)
                if not within_budget(length, ty.budget):
                    continue
            out.append((length, route))
        return out

    def _packing_mip(
        self,
        state: Incumbent,
        cols: list[tuple[int, tuple[int, ...]]],
        within: Deadline,
        forced: np.ndarray | None,
        z: float,
    ) -> float | None:
        """The set packing over ``cols`` (the ``forced`` nodes' rows ``= 1``), reduced by its LP and solved as a
        MIP (:mod:`.packing`); its best solution offered to ``state``. Returns the bound on every solution better
        than ``z`` (the incumbent's level or above; ``-inf``: there is none among the listed routes), or None
        when nothing could be concluded in time."""
        from .packing import pool_matrix, reduce_pool, with_cuts

        N, T, unit = self.N, self.T, self.unit
        if not cols:
            return -math.inf
        target = unit * (math.floor(z / unit + 1e-9) + 1) if unit else z  # (a better solution reaches it)
        A = pool_matrix(cols, N, T)
        cost = np.asarray(A[:N].T @ self.r, dtype=float)
        hi = np.concatenate([np.ones(N), [float(len(ty.agents)) for ty in self.types]])
        lo = np.zeros(N + T)
        if forced is not None:
            lo[:N] = forced.astype(float)
        tol = 1e-9 * self.scale * (N + 1)
        M = self.inst.num_agents
        reduced = reduce_pool(A, cost, lo, hi, N, M, target, tol, within, bool(self.prm.log), int(self.prm.workers))
        if reduced is None:
            return None
        pool_bound, keep, cliques = reduced
        self.stats["enumeration_kept"] = int(keep.sum())
        self.stats["enumeration_cliques"] = len(cliques)
        if pool_bound < target - tol or not keep.any():
            self.stats["enumeration_mip"] = "reduced"
            return -math.inf
        idx = np.flatnonzero(keep)
        cols = [cols[c] for c in idx]
        A, cost = A[:, idx], cost[idx]
        cliques = [np.searchsorted(idx, q) for q in cliques]  # (their columns are kept ones)
        weights = np.rint(cost / unit) if unit else cost
        if unit and np.abs(weights * unit - cost).max() <= 1e-6 * unit:
            bound = self._packing_cpsat(state, cols, A, weights, lo, hi, cliques, round(target / unit), within)
        else:
            bound = self._packing_highs(state, cols, with_cuts(A, cliques), cost, lo, hi, len(cliques), within)
        if bound is not None:
            bound = min(bound, pool_bound)
        return None if bound is None else floor_to_unit(bound, unit, 1e-6)  # the optimum is a multiple of the unit

    def _packing_cpsat(self, state, cols, A, weights, lo, hi, cliques, target: int, within: Deadline) -> float | None:
        """:meth:`_packing_mip` by CP-SAT (every reward a multiple of the unit): the bound, in rewards."""
        from .packing import solve_cpsat

        workers = int(self.prm.workers)
        status, chosen, bound = solve_cpsat(A, weights, lo, hi, self.N, target, workers, within, cliques)
        self.stats["enumeration_mip"] = status
        if chosen is not None:
            self._offer_columns(state, cols, chosen)
        if status == "infeasible":
            return -math.inf
        return None if status == "invalid" or not math.isfinite(bound) else bound * self.unit

    def _packing_highs(self, state, cols, A, cost, lo, hi, cuts: int, within: Deadline) -> float | None:
        """:meth:`_packing_mip` by HiGHS, its presolve and sub-MIP heuristics off (its presolve of a large pool
        runs minutes past its time limit, out of reach of the interrupt callbacks): the bound."""
        hs = self.hs
        m = new_highs(self.prm.log)
        m.setOptionValue("output_flag", bool(self.prm.log))
        m.setOptionValue("threads", int(self.prm.workers))
        m.setOptionValue("presolve", "off")
        m.setOptionValue("mip_heuristic_effort", 0.0)
        m.setOptionValue("mip_rel_gap", 0.0)
        m.setOptionValue("mip_abs_gap", 1e-9 * self.scale)
        m.setOptionValue("time_limit", max(0.05, within.remaining() - 0.1))
        m.changeObjectiveSense(hs.ObjSense.kMaximize)
        lo, hi = np.concatenate([lo, np.zeros(cuts)]), np.concatenate([hi, np.ones(cuts)])  # (the clique rows)
        m.addRows(lo.size, lo, hi, 0, np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0))
        K = len(cols)
        built = m.addCols(K, cost, np.zeros(K), np.ones(K), A.nnz, A.indptr[:-1].astype(np.int32),
                          A.indices.astype(np.int32), A.data)  # fmt: skip
        if built != hs.HighsStatus.kOk or m.getNumCol() != K:  # (a route through a node twice would do it)
            self.stats["enumeration_mip"] = "not built"
            return None
        m.changeColsIntegrality(K, np.arange(K, dtype=np.int32), np.array([hs.HighsVarType.kInteger] * K))
        run_highs(m, max(0.05, within.remaining() - 0.1) if within.limited else None)
        sol = m.getSolution()
        if sol.value_valid:
            self._offer_columns(state, cols, np.flatnonzero(np.asarray(sol.col_value) > 0.5))
        info, status = m.getInfo(), m.getModelStatus()
        self.stats["enumeration_mip"] = m.modelStatusToString(status)
        if status == hs.HighsModelStatus.kInfeasible:
            return -math.inf  # (only with forced rows: no listed solution serves them, none better than z does)
        stopped = (hs.HighsModelStatus.kTimeLimit, hs.HighsModelStatus.kInterrupt)
        if status != hs.HighsModelStatus.kOptimal and status not in stopped:
            return None  # (only a proof, or a dual bound where it was stopped, concludes anything)
        bound = float(info.mip_dual_bound)
        if status == hs.HighsModelStatus.kOptimal:
            bound = max(float(info.objective_function_value), bound)
        return bound if math.isfinite(bound) else None

    def _offer_columns(self, state: Incumbent, cols: list[tuple[int, tuple[int, ...]]], chosen) -> None:
        """The solution made of the columns ``chosen`` of ``cols``, offered to ``state``."""
        tours: list[list[int]] = [[] for _ in range(self.inst.num_agents)]
        used = {t: list(ty.agents) for t, ty in enumerate(self.types)}
        for c in chosen:
            t, route = cols[int(c)]
            tours[used[t].pop(0)] = list(route)
        self.offer(state, Solution(tours))
