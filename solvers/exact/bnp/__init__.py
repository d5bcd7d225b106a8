"""Exact solver ``bnp``: branch-and-price on the set-packing formulation (Boussier, Feillet & Gendreau 2007).

**Master.** Agents with the same start, end and budget form one *type* ``t`` with ``m_t`` copies. A column is
``(t, route)``: a route that an agent of type ``t`` can drive within its budget, measured as the checker
measures it (:func:`mssbcr.within_budget`); its value is the route's reward. Routes are elementary, or
(``ng_columns``, the default) ng-routes that pass a node twice: such a column has coefficient 2 in that node's
row (and its reward twice), so it is never part of an integral solution. The LP ``max sum r_c l_c`` s.t.
``sum_{c ni i} a_ic l_c <= 1`` per node (``= 1`` where branching forces the node), ``sum_{c in t} l_c <= m_t``
per type, ``l >= 0`` is solved by HiGHS (highspy), columns added with ``addCols`` and every re-solve
warm-started from the previous basis.

**Pricing** (:mod:`.pricing`, kernels in :mod:`solvers.exact._pricing`) per type on prizes ``r_i - pi_i``:
first a restricted labelling (each vertex
extends only to its nearest successors), then the exact labelling, which returns a valid upper bound ``ub_t``
on the best elementary route's prize whatever stopped it. The exact labelling runs over *ng-routes*
(``ng_size``): a label remembers its visits only within each vertex's neighbourhood, so it prices a superset
of the elementary routes (its ``ub_t`` is still a bound) with far fewer labels. With ``ng_columns`` (default)
its routes enter the master as they are, cycles included, and the node's LP is the ng-route relaxation; the
neighbourhoods, kept for the solve, grow (DSSR) only on the cycles of the columns a converged LP uses, which then
leave the pool with every pooled route that is no longer an ng-route, and column generation goes on: a node
converges on elementary routes alone (TOP p4.2.k at 60 s: a root bound of 1,028 against 1,071 with pricing until
elementary; the optimum is 1,022; ``solvers/exact/FORMULATION.md``). Without it, only elementary routes
become columns; when every route it returns repeats a node, each cycle's node joins the neighbourhoods along the
cycle and the type is priced again, so column generation ends only when no ng-route, hence no elementary
route, has a positive reduced cost. The grown neighbourhoods belong to that one pricing call (``ng_memory``):
every call starts again from the base ones. Kept for the rest of the solve (and shared by the types), they
collect the cycles of every dual point and type, and where routes are long the labelling then explodes (uniform
<10,100> s5: an agent with budget 1.82 went from a complete pricing in 0.5-2 s to incomplete after 20 s).
Labels are pruned by the smaller of two completion bounds: a fractional knapsack over the unvisited prizes and
the best 2-cycle-free walk to the end within the remaining length (``qpath_buckets``). No triangle inequality is
assumed: the labelling walks the direct arcs; shortest paths serve only as lower bounds on lengths. Only when
the matrix is metric (checked, to a tolerance that the relaxed budget covers) are nodes of non-positive prize
left out.

**Cuts** (:mod:`.cuts`, ``sr_cuts``; where every reward is an integer, unless ``sr_fractional``): each time the
root's column generation converges, subset-row cuts (three nodes, multiplier 1/2, full memory: ``sum_r floor(|r &
S| / 2) l_r <= 1``) that its LP violates join the master as rows, up to ``sr_per_round`` a round and ``sr_cuts``
in all, within the first half of the time limit, and column generation goes on; they stay for the whole tree,
unless the root's column generation after a round takes longer than ``sr_patience`` times the root before them:
then their rows are relaxed (duals 0) and the solve goes on without them. Their duals ``sigma >= 0`` enter pricing
(a label keeps the parity of its visits to each cut's set and pays ``sigma`` at every second visit; dominance
accounts for the parities) and the bound. With integer rewards the bound is floored, so a root they bring within
one unit of the incumbent is a proof; with real rewards the tree has the last word anyway and their costlier
pricing slows it, so they stay off there.

**Bounds.** For any duals ``pi`` (``>= 0`` on ``<=`` rows, free on forced rows) and cut duals ``sigma >= 0``
the Lagrangian bound ``sum_i pi_i + sum_k sigma_k + sum_t m_t max(0, ub_t)`` is valid for the node's integer
problem, so it is computed from
HiGHS's duals at every pricing round with exact pricing of every type, in floats plus a relative margin of 1e-9
(floored to a multiple of the rewards' greatest common divisor when all are integers: every solution's value is one).
A round stops at the first type with columns, except every fourth in a
row (:data:`FULL_ROUND_EVERY`), which prices them all: with many types some type nearly always has columns.
The bound is never the LP value itself. When the LP is already below what the incumbent prunes, exact pricing
looks only for routes above thresholds lifted so that finding none prunes the node.

**Branching** (:mod:`.branching`, :mod:`.tree`; best bound first), in this order, each child pair covering the
parent's solutions:
node-type ``y_ti`` (``i`` not served by ``t`` | ``i`` served by ``t``: removed from the other types, its row
forced to 1 with an artificial column so the LP stays feasible), then arcs ``x_tuv`` (removed | the only arc
out of ``u`` and into ``v`` for ``t``). An LP optimum with every ``y`` and ``x`` integral is integral. Of the
8 most fractional quantities of the kind in turn (``strong_branching``), the node branches on the one whose
two children lose the most restricted-master LP value on the column pool (LPs re-solved without pricing; they
rank, they bound nothing).

**Heuristic pricing** (:mod:`.colgen`): the LP's own routes filled up by cheapest insertion on the reduced
prizes (``improve_columns``, :mod:`solvers.exact._pricing.improve`), then, where they give no column, the
labelling restricted to each vertex's nearest successors; exact pricing alone ends a node.

**Incumbents** (:mod:`.primal`): ``initial`` (the ``bnp`` pipeline's warm start, :mod:`solvers.compose.exact`),
the pipeline's ``improve`` hook (``pyvrp``) after a root that leaves a gap, the restricted master solved as a
MIP at the root (and again when the pool has grown), a dive, and integral node LPs. The time limit covers the
call; at a time-out the best incumbent returns with the largest bound of the open nodes.

**Hand-over to the compact model** (``compact_nodes``, :mod:`.solver`): on an instance with at most that many
reachable nodes (or up to :data:`COMPACT_LONG_NODES` whose start has a route of :data:`COMPACT_LONG_ROUTE` nodes
or more), branch-and-price first gets :data:`COMPACT_SHARE` of the time left (a child deadline). If by then its
root's pricing has not converged, or the tree has solved fewer than :data:`COMPACT_MIN_NODES` nodes, the rest
of the time goes to the pipeline's ``hand_over`` hook (the ``milp`` method, when cvxpy is installed, from its
own warm start); the answer is the better solution and the smaller of the two certified bounds. Otherwise
branch-and-price goes on alone. Why these numbers (TOP files measured): ``solvers/exact/FORMULATION.md``,
"Branch-and-price: the hand-over".
"""

from .branching import Candidate, Decision, Kind
from .params import (
    BOUND_MARGIN,
    COMPACT_LONG_NODES,
    COMPACT_LONG_ROUTE,
    COMPACT_MIN_NODES,
    COMPACT_SHARE,
    FULL_ROUND_EVERY,
    RC_EPS,
    SR_PATIENCE_FLOOR,
    SR_TIME_SHARE,
    BnpParams,
)
from .solver import run, warm_up

__all__ = [
    "BOUND_MARGIN",
    "COMPACT_LONG_NODES",
    "COMPACT_LONG_ROUTE",
    "COMPACT_MIN_NODES",
    "COMPACT_SHARE",
    "FULL_ROUND_EVERY",
    "RC_EPS",
    "SR_PATIENCE_FLOOR",
    "SR_TIME_SHARE",
    "BnpParams",
    "Candidate",
    "Decision",
    "Kind",
    "run",
    "warm_up",
]
