"""Column generation at one node of branch-and-price: Wentges-smoothed duals, heuristic then exact pricing
rounds, the Lagrangian bound, and lifted thresholds once the incumbent could prune the node."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from mssbcr import Deadline
from mssbcr.metrics import meets

from .._common import floor_to_unit
from .._skeleton import Incumbent
from .params import BOUND_MARGIN, RC_EPS, SR_LIMITED_ROUTE, SR_PATIENCE_FLOOR, SR_TIME_SHARE, BnpParams
from .problem import _Type


class ColumnGeneration:
    """Column generation's part of :class:`~solvers.exact.bnp.core._BranchAndPrice`."""

    h: Any
    prm: BnpParams
    types: list[_Type]
    N: int
    T: int
    r: np.ndarray
    unit: float
    scale: float
    stats: dict[str, Any]
    _rot: int
    _partial: int
    ng_live: bool
    lp_value: float
    separating: bool
    allow_cuts: bool
    cut_at: float | None
    inf: float
    deadline: Deadline
    cuts: list[tuple[int, int, int]]
    add_cuts: Any
    cut_limited: bool
    n_art: int
    col_route: list[tuple[int, ...]]
    node_lag: tuple[float, np.ndarray, list[float]] | None
    node_center: tuple[np.ndarray, np.ndarray] | None

    def lagrangian(
        self, pi: np.ndarray, forced: np.ndarray, ubs: list[float], sigma: np.ndarray | None = None
    ) -> float:
        """The Lagrangian bound at node duals ``pi`` and cut duals ``sigma`` (every row's right side is 1) with
        ``ubs`` bounding each type's best route there."""
        return floor_to_unit(self._lagrangian_raw(pi, ubs, sigma), self.unit, 1e-9)  # (solutions: multiples of it)

    def _lagrangian_raw(self, pi: np.ndarray, ubs: list[float], sigma: np.ndarray | None) -> float:
        """:meth:`lagrangian` before it is rounded down to the reward unit (its margin included)."""
        val = float(pi.sum()) + sum(len(ty.agents) * max(0.0, u) for ty, u in zip(self.types, ubs, strict=True))
        if sigma is not None:
            val += float(sigma.sum())
        return val + BOUND_MARGIN * (float(np.abs(pi).sum()) + float(self.r.sum()) + 1.0)

    def column_generation(
        self,
        bound: float,
        state: Incumbent,
        allowed,
        forb,
        forced,
        within: Deadline,
        on_slow: Any = None,
        slow_at: float = math.inf,
        center0: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> tuple[float, np.ndarray | None, bool]:
        """Returns ``(bound, lp solution or None, converged)`` for a node of ``bound``; the bound is valid for it.

        Duals are smoothed (Wentges): pricing runs at ``alpha * center + (1 - alpha) * LP duals``, the center
        being the duals of the best Lagrangian bound so far; any ``pi >= 0`` gives a valid bound, so bounds at
        smoothed duals count too. A round that finds nothing improving the LP at smoothed duals (mispricing) is
        repeated at the LP's own duals, and only a round at the LP's duals ends the node's column generation.
        ``on_slow()`` (the root's incumbent search) runs once the moment ``slow_at`` (``perf_counter``) has passed;
        the search stops at ``within``. ``center0``: the first center (the parent's, :attr:`node_center` at its end).
        When the LP is already below what the incumbent prunes, exact pricing looks only for routes above the
        lifted thresholds of :meth:`_lift`; a lifted round that neither prunes nor finds a column is repeated at
        the plain thresholds, so only a plain round (or a prune) ends the node.
        """
        x, self.node_lag = None, None
        center = self.node_center = center0
        alpha = self.prm.smoothing
        plain = False  # True: exact pricing at the plain thresholds (see _lift)
        while True:
            if within.remaining() < 0.05:
                return bound, x, False
            if on_slow is not None and x is not None and time.perf_counter() > slow_at:
                on_slow(x)
                on_slow = None
            if self._cuts_overdue():
                center = self.node_center = None  # the cuts' duals are 0 from here: smoothing starts again
            if not self.solve_lp(within):
                return bound, None, False
            x, pi_lp, mu_lp = self._lp_solution(allowed, forced)
            a = alpha if center is not None else 0.0
            pi, mu = _smoothed(center, a, pi_lp, mu_lp, ~allowed.any(axis=0) & ~forced)
            lp_value = self.lp_value
            if self.prm.heuristic_neighbours > 0 and self._heuristic_round(
                allowed, forb, forced, pi, mu, pi_lp, mu_lp, within, x
            ):
                continue  # heuristic columns improve the LP: re-solve it before exact pricing
            lift = None if plain else self._lift(state, pi, mu)
            improving, ubs, exact_all, full = self._exact_round(
                allowed, forb, forced, pi, mu, pi_lp, mu_lp, lift, self._cut_within(within)
            )
            plain = plain and not improving
            if full:
                lag = self.lagrangian(pi, forced, ubs, mu[self.T :])  # valid even when a pricing was cut short
                if lag < bound or center is None:
                    center = self.node_center = (pi.copy(), mu.copy())
                self._keep_lag(lag, bound, pi, mu, ubs, forced)
                bound = min(bound, lag)
                if bound <= self._prune_level(state) or (math.isfinite(state.level) and meets(state.level, bound)):
                    return bound, x, True
                if exact_all and bound <= lp_value + BOUND_MARGIN * (abs(lp_value) + 1.0):
                    if self._cycles_out(x):
                        continue
                    if self._cuts_in(x):
                        center = self.node_center = None  # smoothing starts again in the duals' new space
                        continue
                    return bound, x, True  # the bound meets the LP: the LP is optimal for the node
            if not improving:
                if lift is not None:
                    plain = True  # the lifted thresholds did not prune the node: price at the plain ones
                    continue
                if a > 0.0:
                    alpha = 0.0  # mispricing: go on at the LP's own duals
                    continue
                if full and exact_all:
                    if self._cycles_out(x):
                        continue
                    if self._cuts_in(x):
                        center = self.node_center = None
                        continue
                    return bound, x, True
                # a pricing ran out of its time slice (now doubled) without a column: price again

    def _keep_lag(self, lag: float, bound: float, pi: np.ndarray, mu: np.ndarray, ubs: list, forced) -> None:
        """Keep ``(L unrounded, pi, ubs)`` as :attr:`node_lag` when ``lag`` is the node's best Lagrangian so far,
        even where it is above the bound the node inherited (the root's: reduced-cost fixing, :mod:`.fixing`, takes
        it; any node's: the enumeration; at forced nodes ``pi`` is free, which bounds the node's solutions, all of
        which serve them)."""
        raw = self._lagrangian_raw(pi, ubs, mu[self.T :])
        if self.node_lag is None or raw <= self.node_lag[0] or (lag <= bound and not forced.any()):
            self.node_lag = (raw, pi.copy(), list(ubs))

    def _cycles_out(self, x: np.ndarray) -> bool:
        """``ng_columns``: whether the converged LP ``x`` used columns with a cycle, now out of the pool (the
        neighbourhoods grew on their cycles: pricing goes on); a node converges on elementary routes alone."""
        if not self.ng_live:
            return False
        used = self.drop_cycles(x)
        if used:
            self.stats["ng_grow_rounds"] = self.stats.get("ng_grow_rounds", 0) + 1
        return used > 0

    def _cuts_in(self, x: np.ndarray) -> bool:
        """Whether subset-row cuts that the converged LP ``x`` violates were added (only while the tree lets this
        node separate, with integer rewards unless ``sr_fractional``, not on an instance the compact MILP may take
        over nor where the first converged root's fractional routes average over ``sr_max_route`` nodes, up to
        ``sr_cuts`` in all, ``sr_per_round`` a round, and only in the first :data:`~.params.SR_TIME_SHARE` of
        the time limit): column generation goes on."""
        room = int(self.prm.sr_cuts) - len(self.cuts)
        if not (self.separating and self.allow_cuts) or room <= 0 or not (self.unit or self.prm.sr_fractional):
            return False
        dl = self.deadline
        if dl.seconds is not None and dl.elapsed() > SR_TIME_SHARE * dl.seconds:
            return False  # the rest of the time is the tree's (each cut makes every later pricing costlier)
        from .cuts import memories, route_nodes, separate

        if not self.cuts:  # the first converged root decides for the solve: long routes, no cuts
            self.stats["sr_route_nodes"] = nodes = round(route_nodes(self.col_route, x[self.n_art :]), 2)
            if nodes > self.prm.sr_max_route:
                self.allow_cuts = False
                return False
            mode = self.prm.sr_memory
            self.cut_limited = mode == "limited" or (mode == "auto" and nodes >= SR_LIMITED_ROUTE)
            self.stats["sr_memory"] = "limited" if self.cut_limited else "full"
        t0 = time.perf_counter()
        found = separate(self.col_route, x[self.n_art :], set(self.cuts), min(room, int(self.prm.sr_per_round)))
        self.add_cuts(found, memories(self.col_route, x[self.n_art :], found) if self.cut_limited else None)
        self.stats["time_separation"] = self.stats.get("time_separation", 0.0) + time.perf_counter() - t0
        if found:
            self.stats["sr_rounds"] = self.stats.get("sr_rounds", 0) + 1
            self.cut_at = self.deadline.elapsed()
        return bool(found)

    def _cut_due(self) -> float:
        """The solve's seconds at which :meth:`_cuts_overdue` relaxes the root's cuts (inf: never)."""
        at = self.cut_at
        if at is None or not self.separating:
            return math.inf
        return at + float(self.prm.sr_patience) * max(at, SR_PATIENCE_FLOOR)

    def _cut_within(self, within: Deadline) -> Deadline:
        """``within``, ending no later than the cuts are due to be relaxed (an exact pricing call under them can
        take many seconds: it stops there, and the next round runs without them)."""
        due = self._cut_due()
        if not math.isfinite(due):
            return within
        return within.share(1.0, max(0.0, due - self.deadline.elapsed()) + 0.01)

    def _cuts_overdue(self) -> bool:
        """``sr_patience``: whether the root's column generation since its latest cuts went in has taken longer
        than ``sr_patience`` times the solve's seconds until then (at least :data:`~.params.SR_PATIENCE_FLOOR`;
        so each round may take longer than the last, as the root's time grows with every round); if so, the
        cuts' rows are relaxed (no upper bound: their duals are 0, so the pricing runs without their parities
        again) and no more are separated this solve. Relaxing rows only relaxes the LP, so every bound stays
        valid; the columns priced meanwhile stay in the pool."""
        elapsed = self.deadline.elapsed()
        if elapsed <= self._cut_due():
            return False
        k = len(self.cuts)
        rows = np.arange(self.N + self.T, self.N + self.T + k, dtype=np.int32)
        self.h.changeRowsBounds(k, rows, np.full(k, -self.inf), np.full(k, self.inf))
        self.cut_at = None
        self.allow_cuts = False
        self.stats["sr_relaxed"] = round(elapsed, 3)
        return True

    def _lp_solution(self, allowed, forced) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(x, pi, mu)`` of the LP just solved: its solution, its node duals (made ``>= 0`` except at forced nodes,
        0 at nodes in no type's graph) and its type duals (``>= 0``)."""
        sol = self.h.getSolution()
        x = np.asarray(sol.col_value)
        y = np.asarray(sol.row_dual)
        pi_lp = y[: self.N].copy()  # maximisation: HiGHS's duals of <= rows are >= 0
        pi_lp = np.where(forced, pi_lp, np.maximum(pi_lp, 0.0))
        # nodes in no type's graph: their dual plays no part in pricing (keep the bound tight)
        free = ~allowed.any(axis=0) & ~forced
        pi_lp[free] = 0.0
        mu_lp = np.maximum(y[self.N :], 0.0)  # the types' duals, then the cuts' (>= 0)
        return x, pi_lp, mu_lp

    def _heuristic_round(self, allowed, forb, forced, pi, mu, pi_lp, mu_lp, within: Deadline, x=None) -> int:
        """Heuristic pricing of every type at duals ``pi, mu``: first the LP solution ``x``'s routes filled up
        (:meth:`~.pricing.Pricing.improve`), then, where they give nothing, the restricted labelling, then
        (``relaxed_pricing``) the bidirectional labelling under the heuristic dominance, type by type until one
        gives columns; the number of new columns with a positive reduced cost at the LP's duals ``pi_lp,
        mu_lp``."""
        improving = 0
        if x is not None and self.prm.improve_columns:
            for t in range(self.T):
                routes = self.improve(t, allowed, forb[t], pi, float(mu[t]), x)
                improving += self.add_columns(t, routes, pi_lp, float(mu_lp[t]), mu_lp[self.T :])
            if improving:
                self.stats["improve_rounds"] = self.stats.get("improve_rounds", 0) + 1
                return improving
        for t in range(self.T):
            routes, _, _ = self.price(t, allowed, forb[t], pi, float(mu[t]), False, forced, within, None, mu[self.T :])
            improving += self.add_columns(t, routes, pi_lp, float(mu_lp[t]), mu_lp[self.T :])
        if improving or not self.prm.relaxed_pricing:
            return improving
        sig = mu[self.T :]
        for k in range(self.T):  # the heuristic dominance, from the type after the last exact round's stop
            t = (self._rot + k) % self.T
            routes, _, _ = self.price(t, allowed, forb[t], pi, float(mu[t]), False, forced, within, None, sig, True)
            improving += self.add_columns(t, routes, pi_lp, float(mu_lp[t]), mu_lp[self.T :])
            if improving:
                self.stats["relaxed_rounds"] = self.stats.get("relaxed_rounds", 0) + 1
                break
        return improving

    def _exact_round(
        self, allowed, forb, forced, pi, mu, pi_lp, mu_lp, lift, within: Deadline
    ) -> tuple[int, list, bool, bool]:
        """Exact pricing of every type, starting with the one after the last round's stop, at duals ``pi, mu``
        (thresholds ``lift`` when given); stops after the first type with columns, except every
        ``full_round_every``-th round in a row, which prices every type so that a Lagrangian bound exists
        (with many types, some type nearly always has columns, and the bound would never move). ``(improving
        columns at the LP's duals, ub per type, every pricing proven, every type priced)``."""
        ubs = [math.inf] * self.T
        improving, exact_all, full = 0, True, True
        for k in range(self.T):
            t = (self._rot + k) % self.T
            routes, ub, exact = self.price(
                t,
                allowed,
                forb[t],
                pi,
                float(mu[t]),
                True,
                forced,
                within,
                None if lift is None else lift[t],
                mu[self.T :],
            )
            exact_all &= exact
            ubs[t] = ub
            improving += self.add_columns(t, routes, pi_lp, float(mu_lp[t]), mu_lp[self.T :])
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
        if not math.isfinite(state.level):
            return None
        level = state.level + (self.unit - 1e-6) if self.unit else state.level  # bounds are floored to the unit
        base = [float(m) + RC_EPS * self.scale for m in mu[: self.T]]
        val = float(pi.sum()) + float(mu[self.T :].sum())  # (the cuts' duals, as in lagrangian)
        val += sum(len(ty.agents) * max(0.0, b) for ty, b in zip(self.types, base, strict=True))
        val += BOUND_MARGIN * (float(np.abs(pi).sum()) + float(self.r.sum()) + 1.0)  # as in lagrangian
        slack = level - val
        if not slack > 1e-9 * self.scale:
            return None
        self.stats["lifted_rounds"] = self.stats.get("lifted_rounds", 0) + 1
        share = 0.999 * slack / sum(len(ty.agents) for ty in self.types)
        return [b + share for b in base]

    def _prune_level(self, state: Incumbent) -> float:
        """A node whose bound is at most this cannot hold a better solution than the incumbent (or than the
        ``cutoff``: :attr:`~solvers.exact._skeleton.Incumbent.level`)."""
        return state.level


def _smoothed(
    center: tuple[np.ndarray, np.ndarray] | None, a: float, pi_lp: np.ndarray, mu_lp: np.ndarray, free: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Wentges-smoothed duals ``a * center + (1 - a) * LP duals``; the LP's own duals when ``a`` is 0. At the
    ``free`` nodes (in no type's graph, not forced) the dual is 0, as in the LP's: a center inherited from a parent
    node may hold one there, which would only loosen the bound."""
    if a > 0.0 and center is not None and len(center[1]) == len(mu_lp):
        pi = a * center[0] + (1.0 - a) * pi_lp
        pi[free] = 0.0
        return pi, a * center[1] + (1.0 - a) * mu_lp
    return pi_lp, mu_lp
