"""The branch-and-bound tree of branch-and-price, best bound first: the open nodes, the root's incumbent
search, branching (:mod:`.branching`) and the bound of what is left open."""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, MssbcrError, SolverError, evaluate
from mssbcr.metrics import meets

from .._skeleton import Incumbent
from .branching import Candidate, Decision
from .core import _BranchAndPrice
from .params import NODE_ENUMERATION_LABELS, BnpParams

#: The share of the time left that the root's route listing may take, and then its packing (:mod:`.packing`):
#: a finished listing is the shortest way to the proof, so its packing gets most of what is left.
ENUMERATION_SHARE, PACKING_SHARE = 0.45, 0.7
#: The root's enumeration that gave up is tried again once the gap to the incumbent is this share of the gap it
#: gave up at, or less.
ENUMERATION_RETRY = 0.8
#: The root's enumeration lists first above its Lagrangian bound less this share of its gap to the incumbent,
#: then one unit below the bound that proved, then two, four, ... (:meth:`_Tree._first_level`).
ENUMERATION_FIRST = 0.25
#: The share of the time left that a tree node's route enumeration (and its MIP) may take, and at most the seconds
#: of this many tree nodes (the mean since the root): where nodes are cheap, branching is the better bet.
NODE_ENUMERATION_SHARE, NODE_ENUMERATION_NODES = 0.15, 2.0


@dataclass
class _Node:
    bound: float
    decisions: tuple[Decision, ...]
    depth: int = 0
    center: tuple[np.ndarray, np.ndarray] | None = None  # the parent's smoothing center (inherit_duals)


def improve(instance: Instance, state: Incumbent, hook: Any, within: Deadline) -> None:
    """Improve the incumbent with ``hook`` (the pipeline's ``improve``: ``pyvrp`` for min(10 s, 5% of the time
    left in ``within``, the current run's window)); without the hook, or when it cannot run, nothing happens."""
    if hook is None:
        return
    try:
        out = hook(state.best, deadline=within)
    except (ImportError, MssbcrError):  # a reference heuristic that cannot run here only costs the warm start
        return
    if out is not None and out.solution is not None:
        ev = evaluate(instance, out.solution)
        if ev.feasible:
            state.take(out.solution, ev.reward)


class _Tree:
    """The branch-and-bound tree over :class:`_BranchAndPrice` nodes, best bound first: the heap of open
    nodes, the incumbent search at the root, the branching, and the bound of what is left open."""

    def __init__(
        self,
        instance: Instance,
        prm: BnpParams,
        deadline: Deadline,
        bp: _BranchAndPrice,
        state: Incumbent,
        root_bound: float,
        improve: Any = None,
    ) -> None:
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
        self.node_enumeration = prm.node_enumeration  # (halved below the gap of a node whose enumeration gave up)
        self.tree_start = 0.0  # when the root's processing (its incumbent search included) ended
        # the root's (allowed, Lagrangian, bound, gap of the last try that gave up) until it enumerates
        self.deferred: tuple[Any, Any, float, float] | None = None

    def run(self, within: Deadline) -> None:
        """Solve open nodes, best bound first, until none is left or ``within`` is (nearly) spent."""
        self.within = within
        while self.heap:
            if within.remaining() < 0.1:
                break
            if self.deferred is not None and self._enumeration_due():
                self._deferred_enumeration()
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
        level = state.level  # the incumbent's value, or the cutoff when higher
        if bound <= level:
            self.current = None
            return True
        if math.isfinite(level) and meets(level, bound):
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
        bp.separating = not self.root_done  # subset-row cuts at the root (valid at every node after it)
        bound, x, converged = bp.column_generation(
            node.bound, state, allowed, forb, forced, within, None if self.root_done else search, slow_at, node.center
        )
        node.bound, node.center = bound, bp.node_center if self.prm.inherit_duals else None
        bp.separating = False
        self.nodes_done += 1
        if self.root_done and x is not None and converged:
            bound = node.bound = self._node_enumeration(bound, allowed, forb, forced, bp.node_lag)
        elif not self.root_done:
            root_lag = bp.node_lag  # (before the incumbent search's dive re-prices)
            self._root_done(bound, x, converged)
            if not self.incumbent_search_done:
                self._incumbent_search(bound, x, allowed, forb, forced, ok, node)
            elif converged and self._open_gap(bound):
                # the search ran early (a slow root): again from the converged root's LP and pool
                self._incumbent_search(bound, x, allowed, forb, forced, ok, node, mip=self._pool_grew(1.2))
            bp.fix_arcs(state, allowed, root_lag)  # the nodes after the root price without the fixed arcs
            if x is not None and converged:
                if self.prm.enumeration_gap > 0:  # (run from :meth:`run` once due: at once when it is)
                    self.deferred = (allowed, root_lag, bound, math.inf)
                    if self._enumeration_due():
                        bound = node.bound = min(bound, self._deferred_enumeration())
            self.tree_start = self.deadline.elapsed()
        if x is not None and converged and bound <= state.level:
            self.current = None
            return True
        if x is None or not converged:
            # interrupted (time) or a pricing that could not finish: keep the node open with its bound
            if within.remaining() < 0.1:
                return False
            if x is None:
                raise SolverError(f"bnp: HiGHS could not solve the restricted master LP ({bp.last_lp_status})")
        cand = bp.branch_candidates(x, node.decisions, within)
        if cand is None:
            # integral LP optimum: a solution (artificials at 0 unless the node is infeasible)
            if np.all(x[: bp.n_art] < 1e-9):
                bp.offer(state, bp.integral_solution(x))
            if converged:
                if math.isfinite(state.level) and not bound <= state.level and meets(state.level, bound):
                    self.tol_pruned = max(self.tol_pruned, bound)
                self.current = None
                return True
            return False  # pricing could not finish and nothing to branch on: stop with the node's bound
        if math.isfinite(state.level) and meets(max(state.level, 0.0), bound):
            self.tol_pruned = max(self.tol_pruned, bound)
            self.current = None
            return True
        self._branch(node, cand, bound)
        return True

    def _root_done(self, bound: float, x: np.ndarray | None, converged: bool) -> None:
        self.root_done = True
        stats = self.bp.stats
        stats["root_bound"] = bound
        stats["root_lp"] = self.bp.lp_value if x is not None else None
        stats["root_converged"] = converged
        stats["root_time"] = self.deadline.elapsed()
        stats["root_columns"] = len(self.bp.col_type)

    def _root_enumeration(self, allowed, lag, root_bound: float) -> tuple[float, bool]:
        """The root's bound after route enumeration (:mod:`.enumeration`) at its best Lagrangian ``lag`` where the
        root's relative gap (of ``root_bound``) is at most ``enumeration_gap`` (inf where it does not run or no
        listing finishes), and whether it reached the incumbent's own level (or proved the optimum)."""
        bp, state, within = self.bp, self.state, self.within
        if lag is None or not self._open_gap(root_bound) or not self._within_enumeration_gap(root_bound):
            return math.inf, False
        best, level, step, complete = math.inf, self._first_level(float(lag[0])), 1.0, False
        while within.remaining() >= 0.5:
            enumerated = bp.enumerate_node(
                state,
                lag,
                allowed,
                within.share(ENUMERATION_SHARE),
                packing=lambda: within.share(PACKING_SHARE),
                level=level,
            )
            bp.stats["enumeration_levels"] = bp.stats.get("enumeration_levels", 0) + 1
            if enumerated is None:
                break
            best = min(best, enumerated)
            if level is None or best <= state.level:  # (at the incumbent's own level, or proven)
                complete = True
                break
            level, step = self._next_level(best, level, step), 2.0 * step
        if best < min(root_bound, self.global_bound):
            state.trace.append((self.deadline.elapsed(), best))
        return best, complete

    def _first_level(self, L: float) -> float | None:
        """The level the root's enumeration lists above first: its Lagrangian bound ``L`` less
        :data:`ENUMERATION_FIRST` of its gap to the incumbent (None: the incumbent's own, where that is as close).
        Each listing ends with a bound (the level, where no solution beats it) or the proven optimum (one does),
        and the lists grow steeply with the gap: the first levels are cheap bounds, and where the incumbent is far
        below the optimum, the list above the optimum is much shorter than the incumbent's."""
        return self._level_or_none(L - max(ENUMERATION_FIRST * (L - max(self.state.level, 0.0)), 2.0 * self.bp.unit))

    def _next_level(self, bound: float, level: float, step: float) -> float | None:
        """The level after one whose listing proved ``bound`` (a multiple of the unit, where there is one): ``step``
        units below the bound (the caller doubles it: one, two, four, ...); without a unit, twice as far below the
        bound as ``level``."""
        unit = self.bp.unit
        if not unit:
            return self._level_or_none(bound - 2.0 * max(bound - level, 1e-9 * max(abs(bound), 1.0)))
        return self._level_or_none(bound - step * unit)

    def _level_or_none(self, level: float) -> float | None:
        """``level``, or None where it is not above the incumbent's by a unit (then the incumbent's is listed)."""
        return level if level > max(self.state.level, 0.0) + self.bp.unit else None

    def _enumeration_due(self) -> bool:
        """Whether the root's enumeration may run now: once ``enumeration_wait`` of the time from the call's start
        to the current run's end has passed (the tree closes many gaps before that, and the incumbent it finds
        shrinks the listing); at once without a time limit."""
        within = self.within
        if not within.limited:
            return True
        return self.deadline.elapsed() >= self.prm.enumeration_wait * (within.end - self.deadline.start)

    def _within_enumeration_gap(self, root_bound: float) -> bool:
        """Whether the root's relative gap to the incumbent (the empty solution's 0 without one) is at most
        ``enumeration_gap`` (never where that is 0)."""
        gap = self.prm.enumeration_gap
        z = max(self.state.level, 0.0)
        return gap > 0 and root_bound - z <= gap * max(abs(root_bound), 1e-9)

    def _deferred_enumeration(self) -> float:
        """The root's enumeration, run from the tree at its due time once the root's gap to the incumbent is
        within ``enumeration_gap`` (until then it waits): its bound holds for every solution, so it caps every
        open node's (and is returned; inf where it did not run or gave up). One that gives up is tried again once
        a better incumbent has shrunk the gap to :data:`ENUMERATION_RETRY` of the gap it gave up at (the listing
        grows steeply with the gap)."""
        assert self.deferred is not None
        allowed, lag, root_bound, failed = self.deferred
        gap = root_bound - max(self.state.level, 0.0)
        if not self._within_enumeration_gap(root_bound) or gap > ENUMERATION_RETRY * failed:
            return math.inf
        self.deferred = None
        enumerated, complete = self._root_enumeration(allowed, lag, root_bound)
        if not complete:  # (gave up, or too little time was left: again after a better incumbent)
            self.deferred = (allowed, lag, root_bound, gap)
        if enumerated == math.inf:
            return enumerated
        capped = [(-min(-nb, enumerated), c, nd) for nb, c, nd in self.heap]
        for _, _, nd in capped:
            nd.bound = min(nd.bound, enumerated)
        self.heap = capped
        heapq.heapify(self.heap)
        return enumerated

    def _node_enumeration(self, bound: float, allowed, forb, forced, lag) -> float:
        """A converged tree node's bound after route enumeration at its best Lagrangian ``lag`` (its subtree's:
        :mod:`.enumeration`) where its relative gap to the incumbent is at most ``node_enumeration`` (halved
        below the gap of each node whose enumeration gave up); ``bound`` itself where it does not run or cannot
        finish: at most :data:`~.params.NODE_ENUMERATION_LABELS` labels a type, within
        :data:`NODE_ENUMERATION_SHARE` of the time left and :data:`NODE_ENUMERATION_NODES` times the mean
        seconds of a tree node."""
        bp, state, within = self.bp, self.state, self.within
        z = max(state.level, 0.0)
        gap = (bound - z) / max(abs(bound), 1e-9)
        if lag is None or not self._open_gap(bound) or gap > self.node_enumeration or within.remaining() < 0.5:
            return bound
        stats = bp.stats
        stats["node_enumerations"] = stats.get("node_enumerations", 0) + 1
        labels = min(int(self.prm.enumeration_labels), NODE_ENUMERATION_LABELS)
        t0 = self.deadline.elapsed()
        per_node = (t0 - self.tree_start) / max(1, self.nodes_done - 1)  # (this node's own time included)
        window = within.share(NODE_ENUMERATION_SHARE, max(0.5, NODE_ENUMERATION_NODES * per_node))
        done = bp.enumerate_node(state, lag, allowed, window, forb, forced, labels)
        stats["node_enumeration_s"] = stats.get("node_enumeration_s", 0.0) + self.deadline.elapsed() - t0
        if done is None:
            stats["node_enumerations_open"] = stats.get("node_enumerations_open", 0) + 1
            self.node_enumeration = min(self.node_enumeration, gap / 2)
            return bound
        return min(bound, done)

    def _open_gap(self, bound_now: float) -> bool:
        state = self.state
        level = state.level
        return not math.isfinite(level) or not (bound_now <= level or meets(level, bound_now))

    def _incumbent_search(
        self, bound_now: float, x_now: np.ndarray | None, allowed, forb, forced, ok, node: _Node, mip: bool = True
    ) -> None:
        """The root's incumbent search: master MIP (``mip``), then pyvrp and a dive while a gap remains."""
        bp, prm, within, state = self.bp, self.prm, self.within, self.state
        self.incumbent_search_done = True
        if mip and prm.root_mip and within.remaining() > 0.3:
            bp.master_mip(state, within.share(0.25, 20.0).seconds)
            self.last_mip_pool = len(bp.col_type)
        if prm.warm_start and self.instance.num_nodes >= 15 and self._open_gap(bound_now):
            improve(self.instance, state, self.improve, within)  # only when the root left a gap
            if state.best is not None:  # its routes join the pool (the tree's later MIPs can use them)
                for t, ty in enumerate(bp.types):
                    bp.add_columns(t, [tuple(state.best.tours[j]) for j in ty.agents if state.best.tours[j]])
        if x_now is not None and prm.dive and self._open_gap(bound_now) and within.remaining() > 0.5:
            bp.dive(state, allowed, forb, forced, ok, within.share(0.1, 10.0).seconds, within)
            bp.apply(node.decisions)  # the dive changed column bounds: the node's own come back

    def _branch(self, node: _Node, cand: Candidate, bound: float) -> None:
        """Push the two children of ``node`` on candidate ``cand``; the master MIP again when the pool has grown;
        the global bound lowered when the open nodes allow."""
        bp, prm, within, state, stats = self.bp, self.prm, self.within, self.state, self.bp.stats
        key = f"branch_{cand.name}"
        stats[key] = stats.get(key, 0) + 1
        for d in cand.children():
            self.counter += 1
            child = _Node(bound, (*node.decisions, d), node.depth + 1, node.center)
            heapq.heappush(self.heap, (-bound, self.counter, child))
        self.current = None
        if prm.root_mip and self._pool_grew(1.5) and within.remaining() > 1.0:
            bp.master_mip(state, within.share(0.05, 5.0).seconds)
            self.last_mip_pool = len(bp.col_type)
        open_b = max([-b for b, _, _ in self.heap], default=-math.inf)
        gb = max(open_b, self.tol_pruned, state.value, state.cutoff)
        if gb < self.global_bound:
            self.global_bound = gb
            state.trace.append((self.deadline.elapsed(), gb))

    def _pool_grew(self, factor: float) -> bool:
        """Whether the pool has grown past ``factor`` times (plus 50) its size at the last master MIP."""
        return len(self.bp.col_type) > factor * self.last_mip_pool + 50

    def final_bound(self) -> float:
        """The largest bound left: open nodes (the one being solved included), tolerance-pruned ones and the
        incumbent, at most the root's trivial bound, raised to the incumbent when it meets it."""
        state = self.state
        open_bounds = [nd.bound for _, _, nd in self.heap]
        if self.current is not None:
            open_bounds.append(self.current.bound)
        self.open_nodes = len(open_bounds)
        # (nodes the cutoff pruned had bounds of at most it)
        final = max([*open_bounds, self.tol_pruned, state.value if state.best is not None else 0.0, state.cutoff])
        final = min(final, self.root_bound)
        if state.best is not None and meets(state.value, final):
            final = max(final, state.value)
        return final
