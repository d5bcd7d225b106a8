"""Root cuts shared by ``cpsat`` and ``milp``: pair conflicts, connectivity cuts (GSECs) and clique cuts
from an LP loop.

All three are valid for *any* tour of the (relaxed) instance, whatever model they are added to:

- **Pair conflicts**: agent ``k`` cannot serve both ``i`` and ``j`` when every tour through both is longer
  than its budget: ``min(head_i + c_ij + tail_j, head_j + c_ji + tail_i) > B_k`` (``head``/``tail``:
  shortest-path lower bounds from the start / to the end depot). Cut: ``y_ki + y_kj <= 1``.
- **GSECs**: a tour that visits ``v`` enters every node set ``S`` that contains ``v`` but not the depot:
  ``sum_{a in delta^-(S)} x_ka >= y_kv``. Separated by max-flow on the LP solution of the length-flow
  relaxation (``FORMULATION.md``), solved with SciPy's HiGHS LP (``scipy.optimize.linprog``), for a few
  rounds within a time budget.
- **Clique cuts**: no route serves two nodes of a clique ``K`` of the pair-conflict graph, so a graph with
  ``m`` routes (1 per agent; ``m`` for ``m`` aggregated identical agents) has ``sum_{i in K} y_ki <= m``;
  separated greedily on the LP's ``y`` in the same loop.

A cut is returned as ``(agent, frozenset S of node indices, node v)``; a model adds the sum of *its own*
arc variables entering ``S`` (any superset of the LP's arcs keeps the cut valid).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from ._common import AgentGraph


@dataclass(frozen=True)
class RootCuts:
    pairs: list[tuple[int, int, int]]  # (agent, node i, node j): y_ki + y_kj <= 1
    gsecs: list[tuple[int, frozenset[int], int]]  # (agent, S, v): x(delta^-(S)) >= y_kv
    lp_bound: float | None  # the LP bound after the cuts (reward), None if not computed
    lp_bound_before: float | None
    rounds: int
    # reduced-cost fixing against ``incumbent``: arcs (agent, tail node, head node; -1 = depot) and
    # (agent, node) pairs that no solution better than ``incumbent`` can use
    fixed_arcs: frozenset[tuple[int, int, int]] = frozenset()
    fixed_pairs: frozenset[tuple[int, int]] = frozenset()
    incumbent: float = 0.0
    # (graph, K, m): sum_{i in K} y_ki <= m for a clique K of pairwise conflicting nodes, m = routes of the graph
    cliques: list[tuple[int, frozenset[int], int]] = field(default_factory=list)

    @property
    def safe_bound(self) -> float | None:
        """``lp_bound`` plus a margin for the LP solver's tolerances (1e-7 relative and absolute)."""
        return None if self.lp_bound is None else self.lp_bound * (1 + 1e-7) + 1e-7


def conflict_matrix(g: AgentGraph) -> np.ndarray:
    """``(n, n)`` bool: vertices ``a + 1`` and ``b + 1`` cannot lie on one tour of ``g`` (every tour through
    both is longer than the budget, by the ``head``/``tail`` bounds)."""
    c, H, T = g.cost[1:, 1:], g.head[1:], g.tail[1:]
    one = H[:, None] + c + T[None, :]
    bad = np.minimum(one, one.T) > g.budget
    np.fill_diagonal(bad, False)
    return bad


def pair_conflicts(graphs: list[AgentGraph]) -> list[tuple[int, int, int]]:
    """Every ``(k, i, j)`` (``i < j`` node indices) that agent ``k`` cannot serve together."""
    out = []
    for k, g in enumerate(graphs):
        n = len(g.nodes)
        if n < 2:
            continue
        bad = conflict_matrix(g)
        iu, ju = np.triu_indices(n, 1)
        sel = bad[iu, ju]
        for a, b in zip(iu[sel], ju[sel], strict=True):
            out.append((k, int(g.nodes[a]), int(g.nodes[b])))
    return out


def _clique_cuts(adj: np.ndarray, yv: np.ndarray, m: int, seen: set[frozenset[int]]) -> list[list[int]]:
    """Greedy cliques ``K`` of the conflict graph (vertices ``0..n-1``) with ``sum y_K > m`` (each route
    serves at most one node of ``K``), one grown from each vertex in decreasing ``y``; new ones only."""
    order = np.argsort(-yv, kind="stable")
    out = []
    for seed in order:
        if yv[seed] < 1e-3:
            break
        K, cand = [int(seed)], adj[seed].copy()
        for w in order:
            if cand[w] and yv[w] > 1e-6:
                K.append(int(w))
                cand &= adj[w]
        key = frozenset(K)
        if len(K) > m and yv[K].sum() > m + 1e-4 and key not in seen:
            seen.add(key)
            out.append(K)
    return out


def root_cuts(
    graphs: list[AgentGraph],
    rewards: np.ndarray,
    num_nodes: int,
    classes: list[list[int]],
    seconds: float,
    max_rounds: int = 30,
    incumbent: float | None = None,
    int_rewards: bool = False,
    caps: list[int] | None = None,
    cliques: bool = True,
) -> RootCuts:
    """Pair conflicts plus GSECs separated on the length-flow LP for at most ``seconds`` (and ``max_rounds``).

    With ``incumbent`` (the reward of a feasible solution), also *reduced-cost fixing* on the last LP: a
    column at 0 with reduced cost ``d`` bounds every solution that uses it by ``LP - d``; when that cannot
    beat the incumbent (integer rewards: ``floor(LP - d) <= incumbent``; else ``LP - d`` plus a 1e-7 margin
    ``<= incumbent``) the arc or agent–node pair is fixed to 0. A model restricted so keeps every solution
    better than the incumbent, so ``max(its bound, incumbent)`` is a valid bound.

    ``caps``: routes per graph (default 1 each). A graph with ``caps[k] = m > 1`` stands for ``m`` identical
    agents aggregated into one two-index model (``milp``): its depot degree is at most ``m``, its arcs'
    total length at most ``m B``, and it gets no pair conflicts (two routes may serve the pair).

    **Clique cuts** are separated with the GSECs: for a clique ``K`` of pairwise conflicting nodes of graph
    ``k`` (no route serves two of them), ``sum_{i in K} y_ki <= caps[k]``; found greedily on the LP's ``y``
    (``cliques=False``: none).
    """
    import scipy.sparse as sp
    from scipy.optimize import linprog
    from scipy.sparse.csgraph import breadth_first_order, maximum_flow

    t_end = time.perf_counter() + seconds
    M = len(graphs)
    routes = [1] * M if caps is None else [int(c) for c in caps]
    pairs = [p for p in pair_conflicts(graphs) if routes[p[0]] == 1]
    # columns: x (A) | y (P) | z (M) | f (A)
    au, av, ak, cost, lo, hi = [], [], [], [], [], []
    ycol: list[dict[int, int]] = []
    yk, yn = [], []
    for k, g in enumerate(graphs):
        ycol.append({v: len(yk) + v - 1 for v in range(1, len(g.nodes) + 1)})
        yk += [k] * len(g.nodes)
        yn += [int(i) for i in g.nodes]
        for u, v in g.arcs:
            au.append(u)
            av.append(v)
            ak.append(k)
            cost.append(float(g.cost[u, v]))
            lo.append(float((g.head[u] if u else 0) + g.cost[u, v]))
            hi.append(float(g.budget - (g.tail[v] if v else 0)))
    A, P = len(au), len(yk)
    if A == 0 or P == 0:
        return RootCuts(pairs, [], None, None, 0)
    X, Y, Z, F = 0, A, A + P, A + P + M
    ncol = F + A
    eq_r, eq_c, eq_v, eq_b = [], [], [], []
    row = 0

    def vrow(k: int, v: int) -> int:
        return ycol[k][v] if v else P + k

    # degrees: in(v) - y_v = 0, out(v) - y_v = 0 (depot: z_k)
    for which in (av, au):
        for a in range(A):
            eq_r.append(row + vrow(ak[a], which[a]))
            eq_c.append(X + a)
            eq_v.append(1.0)
        for p in range(P):
            eq_r.append(row + p)
            eq_c.append(Y + p)
            eq_v.append(-1.0)
        for k in range(M):
            eq_r.append(row + P + k)
            eq_c.append(Z + k)
            eq_v.append(-1.0)
        eq_b += [0.0] * (P + M)
        row += P + M
    # flow conservation at nodes: out_f - in_f - sum_out c x = 0; depot: f_0v - c x = 0
    for a in range(A):
        k, u, v = ak[a], au[a], av[a]
        if u:
            eq_r += [row + ycol[k][u], row + ycol[k][u]]
            eq_c += [F + a, X + a]
            eq_v += [1.0, -cost[a]]
        if v:
            eq_r.append(row + ycol[k][v])
            eq_c.append(F + a)
            eq_v.append(-1.0)
    eq_b += [0.0] * P
    row += P
    for a in range(A):
        if au[a] == 0:
            eq_r += [row, row]
            eq_c += [F + a, X + a]
            eq_v += [1.0, -cost[a]]
            eq_b.append(0.0)
            row += 1
    A_eq = sp.csr_array((eq_v, (eq_r, eq_c)), shape=(row, ncol))
    ub_r, ub_c, ub_v, ub_b = [], [], [], []
    r2 = 0
    for a in range(A):  # lo x - f <= 0 ; f - hi x <= 0
        ub_r += [r2, r2, r2 + 1, r2 + 1]
        ub_c += [X + a, F + a, F + a, X + a]
        ub_v += [lo[a], -1.0, 1.0, -hi[a]]
        ub_b += [0.0, 0.0]
        r2 += 2
    for k in range(M):  # budget
        for a in range(A):
            if ak[a] == k:
                ub_r.append(r2)
                ub_c.append(X + a)
                ub_v.append(cost[a])
        ub_b.append(float(routes[k] * graphs[k].budget))
        r2 += 1
    for p in range(P):  # y <= z
        ub_r += [r2, r2]
        ub_c += [Y + p, Z + yk[p]]
        ub_v += [1.0, -1.0]
        ub_b.append(0.0)
        r2 += 1
    for i in range(num_nodes):  # each node at most once
        cols = [Y + p for p in range(P) if yn[p] == i]
        if len(cols) > 1:
            ub_r += [r2] * len(cols)
            ub_c += cols
            ub_v += [1.0] * len(cols)
            ub_b.append(1.0)
            r2 += 1
    for k, i, j in pairs:
        pi = next(p for v, p in ycol[k].items() if yn[p] == i)
        pj = next(p for v, p in ycol[k].items() if yn[p] == j)
        ub_r += [r2, r2]
        ub_c += [Y + pi, Y + pj]
        ub_v += [1.0, 1.0]
        ub_b.append(1.0)
        r2 += 1
    base_ub = (ub_r, ub_c, ub_v, ub_b, r2)
    obj = np.zeros(ncol)
    obj[Y : Y + P] = -np.asarray(rewards, dtype=float)[np.array(yn)]
    bounds = np.zeros((ncol, 2))
    bounds[:, 1] = 1.0
    bounds[Z : Z + M, 1] = routes
    bounds[F:, 1] = None
    bounds_list = [(float(a), None if np.isnan(b) else float(b)) for a, b in bounds]
    del classes  # symmetry constraints are not needed for separation

    gsecs: list[tuple[int, frozenset[int], int]] = []
    cut_rows: list[tuple[list[int], int]] = []
    clique_cuts: list[tuple[int, frozenset[int], int]] = []
    clique_rows: list[tuple[list[int], int]] = []
    seen = [set() for _ in range(M)]
    adjs = [conflict_matrix(g) if len(g.nodes) > 1 else None for g in graphs]
    first = last = None
    last_res = None
    rounds = 0
    arc_by_agent = [np.flatnonzero(np.asarray(ak) == k) for k in range(M)]
    au_, av_ = np.asarray(au), np.asarray(av)
    while time.perf_counter() < t_end and rounds < max_rounds:
        ur, uc, uv, ub, nr = [list(v) if isinstance(v, list) else v for v in base_ub]
        for cols, p in cut_rows:  # -x(delta^-(S)) + y <= 0
            ur += [nr] * (len(cols) + 1)
            uc += [X + a for a in cols] + [Y + p]
            uv += [-1.0] * len(cols) + [1.0]
            ub.append(0.0)
            nr += 1
        for ps, m in clique_rows:  # sum y_K <= m
            ur += [nr] * len(ps)
            uc += [Y + p for p in ps]
            uv += [1.0] * len(ps)
            ub.append(float(m))
            nr += 1
        A_ub = sp.csr_array((uv, (ur, uc)), shape=(nr, ncol))
        left = t_end - time.perf_counter()
        if left <= 0.01:
            break
        res = linprog(obj, A_ub=A_ub, b_ub=ub, A_eq=A_eq, b_eq=eq_b, bounds=bounds_list, method="highs",
                      options={"time_limit": left})
        if res.status != 0:
            break
        last = -float(res.fun)
        last_res = res
        if first is None:
            first = last
        sol = res.x
        added = 0
        for k in range(M):
            g = graphs[k]
            n = len(g.nodes)
            sel = arc_by_agent[k]
            cap = np.floor(sol[X + sel] * 1e6).astype(np.int32)
            keep = cap > 0
            if not keep.any():
                continue
            graph = sp.csr_array((cap[keep], (au_[sel][keep], av_[sel][keep])), shape=(n + 1, n + 1))
            for v in range(1, n + 1):
                p = ycol[k][v]
                if sol[Y + p] < 1e-3 or time.perf_counter() > t_end:
                    continue
                mf = maximum_flow(graph, 0, v)
                if mf.flow_value / 1e6 >= sol[Y + p] - 1e-3:
                    continue
                # source side: reachable from the depot in the residual graph
                resid = (graph - mf.flow).tocsr()
                resid.data[resid.data < 0] = 0
                resid.eliminate_zeros()
                src_side = set(breadth_first_order(resid, 0, directed=True, return_predecessors=False).tolist())
                S = [w for w in range(1, n + 1) if w not in src_side]
                if v not in S:
                    continue
                Sset = set(S)
                cols = [int(a) for a in sel if au_[a] not in Sset and av_[a] in Sset]
                cut_rows.append((cols, p))
                gsecs.append((k, frozenset(int(g.nodes[w - 1]) for w in S), int(g.nodes[v - 1])))
                added += 1
            if cliques and adjs[k] is not None:
                yv = np.array([sol[Y + ycol[k][v]] for v in range(1, n + 1)])
                for K in _clique_cuts(adjs[k], yv, routes[k], seen[k]):
                    clique_rows.append(([ycol[k][w + 1] for w in K], routes[k]))
                    clique_cuts.append((k, frozenset(int(g.nodes[w]) for w in K), routes[k]))
                    added += 1
        rounds += 1
        if not added:
            break
    fixed_arcs: set[tuple[int, int, int]] = set()
    fixed_pairs: set[tuple[int, int]] = set()
    if incumbent is not None and last is not None:
        rc = np.asarray(last_res.lower.marginals)
        cap = last - rc  # bound on the reward of any solution that sets the column to 1
        beaten = np.floor(cap + 1e-6) <= incumbent if int_rewards else cap * (1 + 1e-7) + 1e-7 <= incumbent
        nodes_of = [np.asarray(g.nodes) for g in graphs]
        for a in np.flatnonzero(beaten[X : X + A] & (last_res.x[X : X + A] < 1e-9)):
            k = ak[a]
            u = -1 if au[a] == 0 else int(nodes_of[k][au[a] - 1])
            v = -1 if av[a] == 0 else int(nodes_of[k][av[a] - 1])
            fixed_arcs.add((k, u, v))
        for p in np.flatnonzero(beaten[Y : Y + P] & (last_res.x[Y : Y + P] < 1e-9)):
            fixed_pairs.add((yk[p], yn[p]))
    return RootCuts(pairs, gsecs, last, first, rounds, frozenset(fixed_arcs), frozenset(fixed_pairs),
                    float(incumbent or 0.0), clique_cuts)


def restrict(graphs: list[AgentGraph], cuts: RootCuts | None) -> list[AgentGraph]:
    """The graphs without the arcs that reduced-cost fixing removed (arcs at a fixed agent–node pair too)."""
    if cuts is None or not (cuts.fixed_arcs or cuts.fixed_pairs):
        return graphs
    out = []
    for k, g in enumerate(graphs):
        node = [-1, *(int(i) for i in g.nodes)]
        keep = [
            (u, v) for u, v in g.arcs
            if (k, node[u], node[v]) not in cuts.fixed_arcs
            and (k, node[u]) not in cuts.fixed_pairs and (k, node[v]) not in cuts.fixed_pairs
        ]
        out.append(AgentGraph(g.nodes, keep, g.cost, g.budget, g.head, g.tail))
    return out
