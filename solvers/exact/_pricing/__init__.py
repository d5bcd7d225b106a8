"""Pricing of the branch-and-price backend: an elementary orienteering problem on reduced prizes (numba), in
:mod:`.bounds` (completion bounds), :mod:`.labels` (the label store, dominance) and :mod:`.search` (the
labelling searches).

One call prices one agent type on a *local* graph of ``n`` vertices (the type's candidate nodes), a
:class:`Graph` of arrays:

- ``cs[v]``: cost start depot -> v, ``ce[v]``: cost v -> end depot, ``cc[u, v]``: cost u -> v; an arc that
  branching removed is ``inf`` (so is the diagonal). These are the instance's direct distances: no triangle
  inequality is assumed anywhere.
- ``sp[u, v]`` and ``tail[v]``: *lower bounds* on the length of any walk u ~> v and v ~> end (shortest paths
  of the full matrix); used only to prune and to declare nodes unreachable.
- ``prize[v]``: reward minus dual, any sign.
- ``budget``: the budget *relaxed* beyond the checker's tolerance (the caller adds a margin covering any
  difference between the checker's float summation and this code's left-to-right sums), so every route the
  checker accepts is generated or dominated here.

Labels ``(vertex, length, prize, U)`` grow from the start depot, where ``U`` holds the visited nodes plus
every node that can no longer be reached within the budget (Feillet et al. 2004). Label A dominates B at the
same vertex iff ``L_A <= L_B``, ``P_A >= P_B`` and ``U_A`` is a subset of ``U_B`` (float sums are monotone, so
every completion of B is a completion of A). A label is dropped when an upper bound on any of its completions,
``P + knapsack``, cannot beat ``thr`` (the fractional knapsack over unreached positive-prize nodes, each
weighing half its two cheapest arcs to distinct neighbours (:func:`_weights`), a lower bound on the length it
adds, with capacity
``budget - L - (min out-arc of the vertex + min in-arc of the end) / 2``), or, when smaller, ``P + F[v, s, k]``:
the best prize of a walk from the label's vertex to the end depot within the remaining length, free of 2-cycles
and an ng-walk over each vertex's three nearest ng-neighbours (``s``: those of them the label remembers), from a
table over length buckets (:func:`_ngpath_table`, ``qbuckets``; the knapsack is loose where the remaining budget
is short and the reachable prizes lie apart, the walk bound there; without memory it is the q-path bound,
:func:`_qpath_table`, and the memory is what keeps a long walk from circling a few close prizes). Both count
every ng-route completion, so either bounds it; a relative margin of 1e-11 covers their other summation order.
The bidirectional search cuts its backward labels by a third bound, the best forward label each could still be
joined with after a walk of what is left of its half (:func:`.bounds._join_table`).

**ng-route relaxation** (Baldacci, Mingozzi & Roberti 2011). ``ng[x]`` is a bitset over the local vertices,
holding ``x`` (its *neighbourhood*): a label extended to ``x`` keeps only the part of its set inside ``ng[x]``,
``U' = (U & ng[x]) | {x} | unreachable``, so it forgets the visits to vertices far from ``x`` and may visit them
again later. With every ``ng[x]`` full this is the elementary labelling above. Otherwise the search runs over a
superset of the elementary routes (the ng-routes): the sets are small, dominance prunes far more, and ``ub``
still bounds the best *elementary* route. The argument is the elementary one with "visited" replaced by
"remembered": every label admits, as a completion, any sequence of distinct vertices outside its ``U`` that
fits the budget (the mask never removes a vertex that such a completion could meet), dominance (``U_A`` within
``U_B``, or the skip rule) keeps a label admitting a completion at least as good, and the knapsack bound
counts exactly the vertices outside ``U``. Returned routes may repeat a vertex: the caller keeps only the
elementary ones as columns and grows the neighbourhoods on the cycles found (decremental state-space
relaxation), then prices again. :func:`ng_bits` packs a boolean neighbourhood matrix.

**Subset-row cuts** (Jepsen, Petersen, Spoorendonk & Pisinger 2008; rank-1 cuts with multiplier 1/2 on three
nodes, full memory). A cut on a node set ``S`` is ``sum_r floor(|r & S| / 2) lambda_r <= 1`` (``|r & S|``
counting repeated visits); its dual ``sigma >= 0`` costs a route ``sigma`` at every second visit to ``S``. Each
label keeps the parity of its visits to each cut's set (``cuts = (cS, sig)``: the bitset of the cuts holding
each vertex and their duals; :func:`cut_bits`) and pays ``sigma`` when a visit makes the parity even. Label A
dominates B when, besides the above, ``P_A`` minus the duals of the cuts where A's parity is odd and B's even is
still ``>= P_B`` (with the skip rule: that difference is the slack): a completion costs A at most one more
payment per such cut than it costs B. A joined pair pays once more for each cut odd on both halves. Full memory
is what keeps two rules of the pricing valid: dropping a vertex from a route never raises its cut payments (the
counts only fall), so the skip dominance and the metric pricing's removal of non-positive prizes stand; the
completion bounds ignore the cuts (payments only lower a route's prize).

``stop`` is a one-element int64 array polled between labels: another thread sets it to end the search early
(the kernels release the GIL, so the caller's thread stays responsive to Ctrl-C and its clock).

The return value ``ub`` is a valid upper bound on the best route's prize whenever every successor was allowed
(``succ`` complete): ``max(thr, best found, the bounds of labels left unexpanded when the work limit hit)``.
With a reduced ``succ`` (the heuristic pricing) ``ub`` means nothing.
"""

from .bounds import _QPATH_EPS, QPATH_BUCKETS, _qpath_table
from .labels import cut_bits, ng_bits
from .search import Graph, bidir_pricing, label_pricing, no_cuts

__all__ = [
    "QPATH_BUCKETS",
    "_QPATH_EPS",
    "Graph",
    "_qpath_table",
    "bidir_pricing",
    "cut_bits",
    "label_pricing",
    "ng_bits",
    "no_cuts",
]
