"""Parameters and constants of the branch-and-price backend."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mssbcr import InvalidParameterError
from mssbcr.params import check_bool, check_int

from .._common import ExactParams

#: Relative margin added to every Lagrangian bound (covers float error in duals and prize sums).
BOUND_MARGIN = 1e-9
#: A column enters the master when its reduced cost exceeds this (relative to the largest reward).
RC_EPS = 1e-9
#: Default of ``full_round_every``: every this many exact rounds in a row, one prices every type even after
#: columns were found (so a Lagrangian bound exists).
FULL_ROUND_EVERY = 4
#: The share of the time left that branch-and-price has alone before a hand-over (``compact_nodes``; measured on
#: TOP: ``FORMULATION.md``, "Branch-and-price: the hand-over").
COMPACT_SHARE = 0.15
#: A tree that has solved fewer nodes than this in that share is slow (each node's pricing is expensive).
COMPACT_MIN_NODES = 20
#: Instances of up to this many reachable nodes qualify too when the warm start has a route of at least
#: :data:`COMPACT_LONG_ROUTE` nodes (long routes are where the labelling explodes and the MILP does well).
COMPACT_LONG_NODES = 64
COMPACT_LONG_ROUTE = 20
#: Subset-row cuts are separated only in this share of the time limit (the rest is the tree's).
SR_TIME_SHARE = 0.5
#: ``sr_memory="auto"``: limited memory where the first converged root's fractional routes average this many nodes.
SR_LIMITED_ROUTE = 17.0
#: ``sr_patience`` counts in multiples of the solve's seconds until a round of cuts, but of no fewer than these.
SR_PATIENCE_FLOOR = 5.0
#: Labels one type's enumeration at a tree node (``node_enumeration``) may store before it gives up.
NODE_ENUMERATION_LABELS = 400_000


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
    - ``inherit_duals``: a child node's smoothing starts from its parent's center (the duals of the parent's best
      Lagrangian bound) rather than from its own first LP's duals (default True).
    - ``dive``: after the root, dive for an incumbent (fix the largest fractional column, re-price, repeat).
    - ``ng_size``: exact pricing over ng-routes whose neighbourhoods start as each node and its
      ``ng_size - 1`` nearest (by ``d(i, j) + d(j, i)``) and grow on the cycles that pricing returns (default
      8); 0 (or ``>= N``): elementary labelling throughout.
    - ``ng_memory`` (with ``ng_columns=False`` only): ``"call"`` (default): the neighbourhoods one pricing call
      grew are dropped when it returns; ``"solve"``: they are kept for the rest of the solve and shared by all
      agent types.
    - ``qpath_buckets``: length buckets of the exact pricing's second completion bound, the best 2-cycle-free
      walk to the end depot (:func:`~solvers.exact._pricing._qpath_table`; default 256); 0: the knapsack bound
      alone.
    - ``join_bound``: the bidirectional pricing joins each backward label with the forward labels it already has
      as soon as it is stored, so the threshold of the K best rises during the backward search, and cuts the
      backward labels by a third bound: the best forward label each one could still be joined with, after an
      ng-walk of at most what is left of its half (:func:`~solvers.exact._pricing.bounds._join_table`; the bound
      needs ``qpath_buckets > 0``; default True; False: one join of all pairs at the end, as before).
    - ``full_round_every``: every this many exact rounds in a row, one prices every agent type even after a
      type returned columns (only such a round gives a Lagrangian bound; default 4, 1 = every round).
    - ``enumeration_gap``: at a converged root whose relative gap to the incumbent is at most this, list every
      route that could be in a better solution (within 45% of the time left) and solve the set packing over them
      (within 70% of what is then left): its LP priced by inspection, reduced by its central duals and clique
      cuts, then CP-SAT where rewards are integers, else HiGHS (:mod:`.enumeration`, :mod:`.packing`). The listing
      runs at levels above the incumbent's in turn (each finished one certifies a bound or proves the optimum;
      :meth:`~.tree._Tree._first_level`) and is tried again after a better incumbent where it gave up. Default 0
      = never: with 0.03, TOP set 4 at 60 s has 39 proofs against 38 (``bnp_v13_top4.md``), but sets 1-3, 6 and
      ⟨5,50⟩ lose one proof (a ⟨5,50⟩ instance of float rewards) and take 207.4 s against 170.8 s
      (``bnp_v13_regression.md``).
    - ``node_enumeration``: at a converged tree node whose relative gap to the incumbent is at most this, the
      same enumeration over the node's graph (its forced nodes' rows ``= 1``) at the node's best Lagrangian, at
      most :data:`NODE_ENUMERATION_LABELS` labels a type, within 15% of the time left; where it finishes, its
      bound is the node's whole subtree's (so a node it proves is pruned); each node whose enumeration gives up
      halves the gap at which the next may start; the window is also at most twice the mean seconds of a tree
      node (``tree.NODE_ENUMERATION_NODES``). Default 0 = never: with 0.006, TOP set 4 at 60 s has 38 proofs as
      without it, 14 of its 23 tries give up where routes are long, and the summed time grows from 1,638.7 s to
      1,663.4 s (``bnp_v11_top4.md``).
    - ``enumeration_labels``: labels one type's enumeration may store before it gives up (default 2,000,000;
      about 40 bytes each).
    - ``enumeration_wait``: the root's enumeration (``enumeration_gap``) waits until this share of the time from
      the call's start to the limit has passed, the tree going on meanwhile (it closes many gaps sooner, and the
      incumbent it finds shortens the listing); 0: at once (default 0.3).
    - ``arc_fixing``: reduced-cost fixing of arcs (:mod:`.fixing`): at the root's best Lagrangian duals, each arc
      gets a bound on the prize of every route through it (from the walk tables of the graph and of its reverse),
      and every node after the root prices without the arcs whose bound shows that no route through them is in a
      solution better than the incumbent (more of them as the incumbent improves). Default False: it fixes
      55-80% of the arcs of the TOP set-4 files left open, but the pricing on such a graph runs without the skip
      dominance (the fixed arcs break the triangle inequality it rests on), and at 60 s a file set 4 has 36
      proofs with it against 38 without (p4.2.j, p4.3.j lost) and set 7 41 against 40, where sets 1, 2, 3, 6 and
      ⟨5,50⟩ take 169.6 s against 179.8 s (``bnp_v9_top4.md``, ``bnp_v9_top7.md``, ``bnp_v9_regression.md``).
    - ``improve_columns``: heuristic pricing starts from the LP solution's routes, filled up on the reduced
      prizes by cheapest insertion (:mod:`solvers.exact._pricing.improve`; default True), before the
      restricted labelling.
    - ``improve_moves``: each filled route is then searched on for at most this many rounds of 2-opt, insertion
      and the best exchange of a vertex for one outside of larger reduced prize, and proposed too (default 10;
      0: the filled routes alone). Where routes are long the exact pricing takes seconds a call and these
      columns carry the column generation between calls (TOP set 4 at 60 s, with ``sr_cuts=150``: 35 proven against
      34, p4.4.o in 14 s against 34 s, ``bnp_v7_top4.md``; ``FORMULATION.md``, "Searched columns").
    - ``relaxed_pricing``: where the filled routes and the restricted labelling give no column, the
      bidirectional labelling runs with elementary memory under the heuristic dominance (a label of no greater
      length and no smaller prize dominates, whatever the visited sets), which keeps a few labels per vertex and
      finds elementary routes at a fraction of an exact call's time; its ``ub`` bounds nothing, so only exact
      rounds move the bound. Default False: a call takes a fifth of an exact one's time on TOP p4.2.k
      (``benchmarks.probes.heuristic_dominance``) but in the tree, where lifted exact calls are cheap, it costs
      more than it saves (``bnp_v10_relaxed.md``).
    - ``strong_branching``: a node branches on the best of this many most fractional quantities, each tried on
      the column pool (its two children's restricted master LPs, without pricing; default 8); 1 (or 0): the
      most fractional.
    - ``ng_columns``: the exact pricing's ng-routes enter the master as they are (a route through a node twice
      has coefficient 2 in its row, so it is never part of an integral solution): no re-pricing on cycles; the
      neighbourhoods (kept for the solve) grow only on the cycles of the columns a converged LP uses, whose
      columns then leave the pool, until a node's LP uses elementary routes alone (default True; False: every
      pricing call grows its neighbourhoods until its routes are elementary).
    - ``slice_work``: an exact pricing call of a type may do this much labelling work (the kernel's count of
      label extensions and dominance checks; about 1.4e8 per second on the development machine) before it
      returns with the routes it has and a valid ``ub``, doubled each time a call ran out without a column; 0
      (default): the slice is 1 second of wall-clock time, doubled the same way. With work slices the column
      generation's path no longer depends on the machine's load (the time limit, the master MIP's and the
      dive's seconds and the incumbent search's start still do).
    - ``sr_cuts``: subset-row cuts (rank-1, three nodes, multiplier 1/2, full memory; :mod:`.cuts`) the root may add
      to the master, separated each time its column generation converges, at most ``sr_per_round`` a time, until
      none is violated by 0.05 or this many are in, within the first half of the time limit (:data:`SR_TIME_SHARE`;
      default 150: with ``improve_moves`` TOP p6.3.m's root needs more than the 100 of before); 0: none. Not on an
      instance that may go to the compact MILP (``compact_nodes``: the cuts' re-convergence runs past its share; TOP
      p3.2.m, p3.3.o/s/t were lost that way). Only where every reward is an integer, unless ``sr_fractional``: there
      the bound is floored, so a root the cuts bring within one unit of the incumbent is a proof (TOP set 4 at 60 s:
      35 proven against 32); with real rewards the tree must close the gap anyway and every cut makes its pricing
      costlier (⟨5,50⟩: summed time 75 s to 156 s, one proof lost; ``FORMULATION.md``, "subset-row cuts").
    - ``sr_fractional``: separate the cuts also when some reward is not an integer (default False).
    - ``sr_max_route``: no cuts in a solve whose first converged root LP's fractional routes visit more than this
      many nodes on average (default 20): a cut's parity, once odd, splits the labels for the rest of a route, so
      the pricing's cost grows with the routes' length (TOP p4.2.h, routes of 27 nodes: a call 5 times slower,
      the proof lost; p5.2.t, p5.3.z lost too).
    - ``sr_per_round``: most cuts one separation adds (default 20).
    - ``sr_memory``: ``"full"`` (default): every route counts all its visits (Jepsen et al. 2008); ``"auto"``:
      ``"limited"`` where the first converged root's fractional routes
      average at least :data:`SR_LIMITED_ROUTE` nodes, else ``"full"`` (measured: limited memory proves TOP
      p4.4.p, 19 nodes a route, in 11 s and p4.4.o, 18, in 11.5 s against 43 s, but loses p6.3.k, 13, and
      slows p6.3.m, p5.4.x and p5.3.t, 13-16: on short routes full memory is cheap and each cut stronger);
      ``"limited"``: each cut has a limited memory (Pecin, Pessoa, Poggi & Uchoa 2017),
      its nodes and those the LP's routes visit between their visits to it (:func:`.cuts.memories`); a route's
      count of visits to the set restarts at every node outside the memory, so the pricing's labels forget the
      cut's parity there and dominate each other far more often. Limited memory is not the default: on TOP set 7
      at 60 s it left p7.4.m, p7.4.o and p7.4.q one unit open (proven with full memory), and ``"auto"`` was
      not measured as a whole (``docs/exact.md``).
    - ``sr_patience``: when the root's column generation after a round of cuts has run longer than this many
      times the solve's seconds until that round went in (at least :data:`SR_PATIENCE_FLOOR`), the cuts are
      relaxed (their rows lose their bound, so their duals are 0 and the pricing runs without them) and no more
      are separated (default 1.5; ``inf``: never). TOP p7.4.o and p7.4.q, proven without cuts in 46 s and 37 s,
      were lost to one round's re-convergence (49 s after a root of 4.9 s; none in the 47 s after 12.9 s),
      where p4.3.j's four rounds took 1.4, 2.0, 6.8 and 6.2 s after 1.8, 3.2, 5.2 and 12.1 s and proved it
      (a patience counted from the first round alone, 7.5 s a round, lost it under load).
    - ``cutoff``: a value the caller already has (a known solution's reward, the literature's best-known value):
      only solutions worth more are searched for, so every node whose bound is at most it is pruned, as a MIP
      solver's objective cutoff (default None: none). The certified bound is then the larger of the cutoff and
      what is left open: with a cutoff below the optimum a search that ends finds and proves the optimum as
      without it (the path differs: the lifted pricing thresholds start at the cutoff, so within a time limit
      the proofs may differ); one at or above it ends with the bound at the cutoff and whatever the search
      found, never a wrong certificate. The branch-cut-and-price anchor of TOP set 4 runs so, with the optimum
      minus one (``benchmarks.bnp --cutoff best-known``; at 60 s it proves 35 of the 60 files against 36
      without, ``bnp_v6_cutoff_top4.md``).
    - ``compact_nodes``: instances with at most this many reachable nodes (or up to
      :data:`COMPACT_LONG_NODES` with a warm-start route of :data:`COMPACT_LONG_ROUTE` nodes or more) hand the
      rest of the time to the compact MILP when, after :data:`COMPACT_SHARE` of the limit, the root's pricing
      has not converged or the tree is slow (default 40; 0 = never; only with a time limit).
    """

    columns_per_pricing: int = 30
    heuristic_neighbours: int = 6
    improve_columns: bool = True
    improve_moves: int = 10
    relaxed_pricing: bool = False
    strong_branching: int = 8
    ng_columns: bool = True
    slice_work: int = 0
    root_mip: bool = True
    max_labels: int = 3_000_000
    bidirectional: bool = True
    smoothing: float = 0.5
    inherit_duals: bool = True
    dive: bool = True
    ng_size: int = 8
    qpath_buckets: int = 256
    join_bound: bool = True
    full_round_every: int = FULL_ROUND_EVERY
    compact_nodes: int = 40
    ng_memory: str = "call"
    enumeration_gap: float = 0.0
    node_enumeration: float = 0.0
    enumeration_labels: int = 2_000_000
    enumeration_wait: float = 0.3
    arc_fixing: bool = False
    sr_cuts: int = 150
    sr_per_round: int = 20
    sr_fractional: bool = False
    sr_max_route: float = 20.0
    sr_patience: float = 1.5
    sr_memory: str = "full"
    cutoff: float | None = None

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
        check_bool("join_bound", self.join_bound)
        check_int("full_round_every", self.full_round_every, 1, 10**6, numpy=True)
        check_int("compact_nodes", self.compact_nodes, 0, 10**6, numpy=True)
        check_int("enumeration_labels", self.enumeration_labels, 1000, 10**9, numpy=True)
        check_bool("arc_fixing", self.arc_fixing)
        check_int("strong_branching", self.strong_branching, 0, 10_000, numpy=True)
        check_bool("improve_columns", self.improve_columns)
        check_bool("inherit_duals", self.inherit_duals)
        check_bool("relaxed_pricing", self.relaxed_pricing)
        check_int("improve_moves", self.improve_moves, 0, 10_000, numpy=True)
        check_bool("ng_columns", self.ng_columns)
        check_int("slice_work", self.slice_work, 0, 2**60, numpy=True)
        check_int("sr_cuts", self.sr_cuts, 0, 100_000, numpy=True)
        check_int("sr_per_round", self.sr_per_round, 1, 100_000, numpy=True)
        check_bool("sr_fractional", self.sr_fractional)
        mr = self.sr_max_route
        if isinstance(mr, bool) or not isinstance(mr, int | float) or not mr >= 0:
            raise InvalidParameterError(f"sr_max_route must be a number >= 0, got {mr!r}")
        pat = self.sr_patience
        if isinstance(pat, bool) or not isinstance(pat, int | float) or not pat >= 0:
            raise InvalidParameterError(f"sr_patience must be a number >= 0 (inf: never), got {pat!r}")
        cut = self.cutoff
        if cut is not None and (isinstance(cut, bool) or not isinstance(cut, int | float) or not math.isfinite(cut)):
            raise InvalidParameterError(f"cutoff must be a finite number or None, got {cut!r}")
        for name in ("enumeration_gap", "node_enumeration", "enumeration_wait"):
            gap = getattr(self, name)
            if isinstance(gap, bool) or not isinstance(gap, int | float) or not 0.0 <= gap <= 1.0:
                raise InvalidParameterError(f"{name} must be a number in [0, 1], got {gap!r}")
        if self.sr_memory not in ("auto", "limited", "full"):
            raise InvalidParameterError(f"sr_memory must be 'auto', 'limited' or 'full', got {self.sr_memory!r}")
        if self.ng_memory not in ("call", "solve"):
            raise InvalidParameterError(f"ng_memory must be 'call' or 'solve', got {self.ng_memory!r}")
        number = isinstance(self.smoothing, int | float) and not isinstance(self.smoothing, bool)
        if not (number and 0.0 <= self.smoothing < 1.0):
            raise InvalidParameterError(f"smoothing must be a number in [0, 1), got {self.smoothing!r}")
