"""Granular routing kernels: distances without a dense matrix, moves only along candidate lists.

The city-scale counterpart of :mod:`solvers.routing.kernel`. An instance above
:data:`mssbcr.instance.DENSE_LIMIT` locations has no ``dist`` matrix; its distances reach the kernels as a
*space* built by :func:`make_space`: the candidate lists ``nbr`` (int64) and one float64 array ``geo`` that
packs everything a distance needs behind a header of :data:`HEADER` entries (one array, so that numba can
inline the distance function without reference-counting five arrays at every call):

- ``xy`` ``(L, 2)``: location coordinates (depots first); ``flags[1] == 1`` (Euclidean) computes every
  distance from them as ``sqrt(dx*dx + dy*dy)``, exactly as :meth:`mssbcr.Instance.legs` does.
- ``nbr``, ``nd`` ``(N, k)``: each node's ``k`` nearest other nodes (node indices) and the exact distances
  to them (:meth:`mssbcr.Instance.neighbours`): the candidate lists.
- ``dep_out``, ``dep_back`` ``(D, N)``: depot-to-node and node-to-depot distances (for a street network;
  empty for a Euclidean space).
- ``flags``: ``[D, euclidean, symmetric]``.

On a street network only the legs in those tables are known (exactly: they are shortest paths); a move that
needs any other leg sees ``inf`` and is never taken, so every tour the kernels build has only known legs,
and its length is the network's shortest-path length. Insertion positions are the two sides of each
candidate neighbour already in a tour, plus the empty tours; re-evaluation after a change touches only the
nodes that have a changed node among their candidates (the reverse lists ``rptr``, ``ridx``). A tour is
re-optimised with the kernel's 2-opt + or-opt (:func:`solvers.routing.kernel.improve_route_nb`) on the small
dense matrix of its own locations.

The kernels live in four modules: :mod:`.space` (the space, pricing, heap), :mod:`.ls` (granular 2-opt and
or-opt), :mod:`.fill` (the lazy insertion) and :mod:`.lns` (ruin and recreate); their names are re-exported here.
"""

from .fill import far_sweep_nb, fill_nb, improve_tour_nb, push_all_nb, push_nodes_nb, refresh_edges_nb, seed_for_nb
from .lns import lns_nb, remove_nodes_nb, restore_best_nb
from .ls import local_search_nb
from .space import (
    DEFAULT_K,
    HEADER,
    LS_K,
    NEAR_AGENTS,
    RATIO_REWARD,
    RATIO_REWARD_PER_LENGTH,
    REFILL_K,
    best_for_nb,
    depots_of,
    dist_nb,
    heap_pop_nb,
    heap_push_nb,
    make_space,
    nearest_agents,
    reverse_lists,
    tour_len_nb,
)

__all__ = [
    "DEFAULT_K",
    "HEADER",
    "LS_K",
    "NEAR_AGENTS",
    "RATIO_REWARD",
    "RATIO_REWARD_PER_LENGTH",
    "REFILL_K",
    "best_for_nb",
    "depots_of",
    "dist_nb",
    "far_sweep_nb",
    "fill_nb",
    "heap_pop_nb",
    "heap_push_nb",
    "improve_tour_nb",
    "lns_nb",
    "local_search_nb",
    "make_space",
    "nearest_agents",
    "push_all_nb",
    "push_nodes_nb",
    "refresh_edges_nb",
    "remove_nodes_nb",
    "restore_best_nb",
    "reverse_lists",
    "seed_for_nb",
    "tour_len_nb",
]
