"""The branch-and-price solver of one call: the problem data, the column pool and the master LP
(:class:`~.master.Master`), pricing (:class:`~.pricing.Pricing`), column generation
(:class:`~.colgen.ColumnGeneration`), the primal heuristics (:class:`~.primal.Primal`) and the root's route
enumeration (:class:`~.enumeration.Enumeration`) on one object, which
the tree (:mod:`.tree`) drives node by node."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance

from .._common import reward_unit, shortest_paths
from .._skeleton import Incumbent
from .branching import Candidate, Decision, candidate, candidates
from .colgen import ColumnGeneration
from .enumeration import Enumeration
from .fixing import ArcFixing
from .master import Master
from .params import BnpParams
from .pricing import Pricing
from .primal import Primal
from .problem import _ng_neighbourhoods, _skip_margin, _types


class _BranchAndPrice(Master, Pricing, ColumnGeneration, Primal, Enumeration, ArcFixing):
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
        self.unit = reward_unit(self.r)  # every solution's value is a multiple of it (0: rewards not integer)
        self.scale = max(1.0, float(self.r.max()) if N else 1.0)
        self.big = float(self.r.sum()) + 1.0
        # column pool
        self.col_type: list[int] = []
        self.col_route: list[tuple[int, ...]] = []
        self.col_reward: list[float] = []
        self.col_keys: dict[tuple[int, tuple[int, ...]], int] = {}
        self.col_cyclic: list[int] = []
        self.col_dead: list[int] = []
        self.cuts: list[tuple[int, int, int]] = []  # subset-row cuts (:mod:`.cuts`), rows N + T + k of the master
        self.node_cuts: dict[int, list[int]] = {}
        self.cut_mem: list[frozenset[int] | None] = []  # each cut's limited memory (None: full)
        self.cut_limited = False  # the solve's cuts get limited memories (sr_memory, decided at the first root)
        self.separating = False  # the tree sets it while a node may separate cuts (the root)
        self.allow_cuts = True  # False: none this solve (an instance the compact MILP may take over)
        self.cut_at: float | None = None  # the solve's seconds when the root's latest cuts went in (sr_patience)
        self.n_art = N  # columns 0..N-1 are the artificial columns of the node rows
        # reduced-cost fixing (:mod:`.fixing`): each type's arc bounds at the root's duals, and the threshold
        self.node_lag: tuple[float, np.ndarray, list[float]] | None = None  # a node's best Lagrangian (L, pi, ubs)
        self.node_center: tuple[np.ndarray, np.ndarray] | None = None  # a node's smoothing center at its end
        self.arc_bound: list[np.ndarray | None] = [None] * self.T
        self.arc_need = [math.inf] * self.T
        self.fix_state: Incumbent | None = None
        self._fixed_cache: dict[int, tuple[float, np.ndarray | None]] = {}
        self.stats: dict[str, Any] = {
            "types": self.T,
            "metric": self.metric,
            "lp_solves": 0,
            "pricing_calls": 0,
            "exact_pricing_calls": 0,
            "incomplete_pricing": 0,
            "time_pricing": 0.0,
            "time_master": 0.0,
            "time_mip": 0.0,
            "labels_work": 0,
        }
        # HiGHS keeps one thread scheduler per process, sized by the first run: start a fresh one so that
        # ``workers`` applies whatever ran before in this process
        highspy.Highs.resetThreadScheduler(False)
        self._rot = 0  # the type an exact pricing round starts with
        self._partial = 0  # exact rounds in a row that stopped at a type with columns (no bound from them)
        # seconds (or labelling work, slice_work) an exact pricing call of each type may take (see price)
        self.slice = [float(prm.slice_work) if prm.slice_work > 0 else 1.0] * self.T
        self._build_master(seed)

    def branch_candidates(
        self, x: np.ndarray, decisions: tuple[Decision, ...] = (), within: Deadline | None = None
    ) -> Candidate | None:
        """What the node's LP solution ``x`` (the LP just solved, at the node of ``decisions``) branches on; None:
        integral. With ``strong_branching`` of k > 1 (and ``within``), the k most fractional quantities
        (:func:`~.branching.candidates`) are tried on the column pool: each child's restricted master LP,
        re-solved without pricing, and the candidate whose two children lose the most (the product of the two
        losses) wins; else the most fractional (:func:`~.branching.candidate`). The pool's LP values only rank
        the candidates: no bound is taken from them."""
        k = int(self.prm.strong_branching)
        if k <= 1 or within is None:
            return candidate(x, self.n_art, self.col_type, self.col_route, self.r)
        ranked = candidates(x, self.n_art, self.col_type, self.col_route, self.r, k)
        if len(ranked) <= 1:
            return ranked[0] if ranked else None
        lam = x[self.n_art :]
        lp = float(np.dot(self.col_reward[: len(lam)], lam)) - self.big * float(x[: self.n_art].sum())  # x's value
        tiny = 1e-6 * self.scale
        best, arg = -1.0, ranked[0]
        for cand in ranked:
            if within.remaining() < 0.5:
                break
            score = 1.0
            for d in cand.children():
                self.apply((*decisions, d))
                value = self.lp_value if self.solve_lp(within) else lp
                score *= max(lp - value, tiny)
            self.stats["strong_lps"] = self.stats.get("strong_lps", 0) + 2
            if score > best:
                best, arg = score, cand
        self.apply(decisions)  # the node's own column bounds again
        return arg
