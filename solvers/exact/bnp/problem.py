"""The problem as branch-and-price sees it: agent types (agents with one start, end and budget), the metric
test that lets pricing skip nodes, and the ng-neighbourhoods of the pricing and their growth (DSSR)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mssbcr import Instance
from mssbcr.solution import budget_limit


@dataclass
class _Type:
    agents: list[int]
    start: int
    end: int
    budget: float
    relaxed: float  # the pricing's budget: checker tolerance plus float margin (and metric slack)
    reach: np.ndarray  # (N,) bool: sp(s, i) + sp(i, e) <= relaxed


def _types(instance: Instance, sp: np.ndarray, metric_slack: float) -> list[_Type]:
    D, N = instance.num_depots, instance.num_nodes
    groups: dict[tuple[int, int, float], list[int]] = {}
    for j, a in enumerate(instance.agents):
        groups.setdefault((int(a.start), int(a.end), float(a.budget)), []).append(j)
    out = []
    for (s, e, b), agents in groups.items():
        relaxed = float(budget_limit(b)) + 1e-11 * max(1.0, b) + metric_slack
        locs = np.arange(D, D + N)
        reach = sp[s, locs] + sp[locs, e] <= relaxed
        out.append(_Type(agents, s, e, b, relaxed, reach))
    return out


def _skip_margin(dist: np.ndarray, sp: np.ndarray, budgets: np.ndarray) -> float | None:
    """``None`` if the matrix is not metric; else ``delta``, a bound on how much *longer* a route gets when one
    node is skipped (``dist <= sp + delta0`` plus the float error of the running sums)."""
    scale = float(dist.max()) if dist.size else 0.0
    delta0 = 1e-12 * max(1.0, scale)
    if np.all(dist <= sp + delta0):
        return delta0 + 1e-15 * max(1.0, float(budgets.max()) if budgets.size else 1.0)
    return None


def _ng_neighbourhoods(dist: np.ndarray, D: int, N: int, size: int) -> np.ndarray | None:
    """``(N, N)`` bool: row ``i`` holds ``i`` and its ``size - 1`` nearest nodes by ``d(i, j) + d(j, i)``;
    None (elementary pricing) when ``size`` is 0 or covers every node."""
    if size <= 0 or size >= N:
        return None
    block = dist[D:, D:]
    sym = block + block.T
    np.fill_diagonal(sym, -np.inf)  # each node first in its own list
    near = np.argsort(sym, axis=1, kind="stable")[:, :size]
    ng = np.zeros((N, N), dtype=bool)
    ng[np.repeat(np.arange(N), size), near.ravel()] = True
    return ng


def _grow_ng(ng: np.ndarray, routes: list[tuple[int, ...]]) -> None:
    """Decremental state-space relaxation: for each cycle ``i, v_1, ..., v_k, i`` of a route, ``i`` joins
    the neighbourhoods ``ng`` (``(N, N)`` bool, in place) of ``v_1..v_k``, so no later ng-route repeats that
    cycle."""
    for route in routes:
        last: dict[int, int] = {}
        for q, i in enumerate(route):
            p = last.get(i)
            if p is not None:
                ng[list(route[p + 1 : q]), i] = True
            last[i] = q


def ng_route(route: tuple[int, ...], ng: np.ndarray) -> bool:
    """Whether ``route`` is an ng-route of the neighbourhoods ``ng`` (``ng[v, u]``: ``u`` is in ``v``'s): no
    node repeats while it is in the memory, which after ``v`` keeps ``v`` and the remembered nodes in ``v``'s
    neighbourhood."""
    memory: set[int] = set()
    for v in route:
        if v in memory:
            return False
        memory = {u for u in memory if ng[v, u]}
        memory.add(v)
    return True


def reach(types: list[_Type], N: int) -> np.ndarray:
    """The nodes some agent type can reach at all."""
    out = np.zeros(N, dtype=bool)
    for ty in types:
        out |= ty.reach
    return out
