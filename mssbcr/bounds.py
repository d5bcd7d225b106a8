"""Certified upper bounds that need no exact solver and no dense matrix (city scale).

:func:`knapsack_bound` relaxes the problem to one fractional knapsack. In any tour every visited node has an
edge in and an edge out, so a tour's length is at least the sum over its nodes of a per-node least share:

- symmetric distances (Euclidean, an undirected street network, a symmetric matrix): half the two smallest
  of the node's distances to its two nearest other nodes and to the agent's start and end depots (the two
  depots count separately even when they are one place: a tour ``s -> i -> s`` uses that leg twice);
- otherwise: the smallest distance out of the node (to another node or to the agent's end depot), since the
  out-edges of a tour's nodes are distinct edges of the tour.

A node's weight is its least share over the agents that can reach it at all (``d(start, i) + d(i, end)``
within the budget); the capacity is the sum of the budgets (with the checker's tolerance). The fractional
knapsack over the reachable nodes, by reward per weight, bounds the total reward of any feasible solution;
it is also at most the reachable nodes' total reward. ``O(M * N)`` time, ``O(N)`` memory besides the
instance's depot rows; valid for any distance data the instance accepts (depot rows are shortest paths, and
every tour leg is at least the least leg out of its node).
"""

from __future__ import annotations

import numpy as np

from .instance import Instance
from .solution import budget_limit

#: Relative slack added to a computed bound, far above the floating-point error of its sums.
BOUND_SLACK = 1e-9


def _symmetric(instance: Instance) -> bool:
    if instance.metric == "euclidean":
        return True
    if instance.metric == "network":
        return not instance.network.directed
    d = instance.dist
    return bool(np.array_equal(d, d.T))


def node_weights(instance: Instance) -> tuple[np.ndarray, np.ndarray]:
    """``(weight, reachable)``, each ``(N,)``: every node's least share of a tour length (see the module
    docstring) and whether any agent can reach it within its budget."""
    N, M = instance.num_nodes, instance.num_agents
    out, back = instance.depot_distances()
    limits = budget_limit(np.asarray(instance.budgets, dtype=np.float64))
    sym = _symmetric(instance)
    if N >= 3:
        _, nd = instance.neighbours(2)
        d1, d2 = nd[:, 0], nd[:, 1]
    elif N == 2:
        _, nd = instance.neighbours(1)
        d1, d2 = nd[:, 0], np.full(N, np.inf)
    else:
        d1 = d2 = np.full(N, np.inf)
    weight = np.full(N, np.inf)
    reachable = np.zeros(N, dtype=bool)
    for j in range(M):
        s, e = int(instance.starts[j]), int(instance.ends[j])
        a, b = out[s], back[e]
        reach = a + b <= limits[j]
        reachable |= reach
        if sym:
            four = np.stack([d1, d2, a, b])
            four.sort(axis=0)
            share = 0.5 * (four[0] + four[1])
        else:
            share = np.minimum(d1, b)
        weight = np.where(reach, np.minimum(weight, share), weight)
    return weight, reachable


def knapsack_bound(instance: Instance) -> float:
    """A certified upper bound on the optimum reward (see the module docstring)."""
    if instance.num_nodes == 0:
        return 0.0
    weight, reachable = node_weights(instance)
    r = np.asarray(instance.rewards, dtype=np.float64)
    keep = reachable & (r > 0)
    w, r = weight[keep], r[keep]
    if r.size == 0:
        return 0.0
    total_reward = float(r.sum())
    cap = float(budget_limit(np.asarray(instance.budgets, dtype=np.float64)).sum())
    free = w <= 0.0
    value = float(r[free].sum())
    w, r = w[~free], r[~free]
    order = np.argsort(-(r / w), kind="stable")
    w, r = w[order], r[order]
    cw = np.cumsum(w)
    full = int(np.searchsorted(cw, cap, side="right"))
    value += float(r[:full].sum())
    if full < r.size:
        left = cap - (float(cw[full - 1]) if full else 0.0)
        value += float(r[full]) * max(0.0, left) / float(w[full])
    value = min(value, total_reward)
    return value * (1.0 + BOUND_SLACK) + BOUND_SLACK
