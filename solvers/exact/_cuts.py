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
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mssbcr.params import check_bool

from ._common import LB_MARGIN, AgentGraph, ExactParams


@dataclass(frozen=True)
class CutParams(ExactParams):
    """:class:`~solvers.exact._common.ExactParams` plus the root cuts' options (``cpsat`` and ``milp``):

    - ``root_cuts``: add pair conflicts and the GSECs of an LP cutting-plane loop (:func:`root_cuts`).
    - ``clique_cuts``: separate clique cuts on the pair-conflict graph in that loop too.
    - ``reduced_cost_fixing``: drop arcs and agent–node pairs whose root-LP reduced cost shows they cannot
      beat the warm start.
    """

    root_cuts: bool = True
    clique_cuts: bool = True
    reduced_cost_fixing: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        for name in ("root_cuts", "clique_cuts", "reduced_cost_fixing"):
            check_bool(name, getattr(self, name))


@dataclass(frozen=True)
class RootCuts:
    pairs: np.ndarray  # (p, 3) int rows (agent, node i, node j): y_ki + y_kj <= 1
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

    def fixing_floor(self, bound: float, scale: float = 1.0) -> float:
        """``bound`` of a model restricted by reduced-cost fixing: what was fixed cannot beat the incumbent, so
        the bound is at least the incumbent (``scale``: the model's reward scale)."""
        if self.fixed_arcs or self.fixed_pairs:
            return max(bound, self.incumbent / scale)
        return bound

    def stats(self, scale: float = 1.0) -> dict[str, Any]:
        """The cut counts and LP bounds (divided by the model's reward ``scale``) for an outcome's stats."""
        return {
            "pair_cuts": len(self.pairs),
            "gsec_cuts": len(self.gsecs),
            "clique_cuts": len(self.cliques),
            "cut_rounds": self.rounds,
            "lp_bound": None if self.lp_bound is None else self.lp_bound / scale,
            "lp_bound_before_cuts": None if self.lp_bound_before is None else self.lp_bound_before / scale,
            "fixed_arcs": len(self.fixed_arcs),
            "fixed_pairs": len(self.fixed_pairs),
        }


def _node_paths(g: AgentGraph, deadline: float | None = None) -> np.ndarray | None:
    """``(n, n)`` lower bounds on the length of any path from node vertex ``a + 1`` to ``b + 1`` inside ``g``
    (a tour between two stops passes only through nodes): the direct arcs when ``g.metric``, otherwise
    Floyd–Warshall over the node block (``None`` when ``deadline``, a ``perf_counter`` time, passes first)."""
    c = np.asarray(g.cost[1:, 1:], dtype=np.float64)
    if g.metric:
        return c
    sp = c.copy()
    for k in range(sp.shape[0]):
        if deadline is not None and k % 16 == 0 and time.perf_counter() > deadline:
            return None
        np.minimum(sp, sp[:, k : k + 1] + sp[k : k + 1, :], out=sp)
    return sp


def conflict_matrix(g: AgentGraph, deadline: float | None = None) -> np.ndarray | None:
    """``(n, n)`` bool: vertices ``a + 1`` and ``b + 1`` cannot lie on one tour of ``g``: every tour through
    both is longer than the budget, by ``head_a + path(a, b) + tail_b`` with ``path`` a lower bound on the
    length from ``a`` to ``b`` through any other nodes (:func:`_node_paths`; never the direct arc alone of a
    non-metric matrix). Float bounds are compared after :data:`LB_MARGIN`. ``None`` if ``deadline`` passed."""
    paths = _node_paths(g, deadline)
    if paths is None:
        return None
    H = np.asarray(g.head[1:], dtype=np.float64)
    T = np.asarray(g.tail[1:], dtype=np.float64)
    one = H[:, None] + paths + T[None, :]
    margin = 1.0 if np.issubdtype(g.cost.dtype, np.integer) else LB_MARGIN
    bad = np.minimum(one, one.T) * margin > g.budget
    np.fill_diagonal(bad, False)
    return bad


def _pairs_of(k: int, g: AgentGraph, bad: np.ndarray) -> np.ndarray:
    """``(p, 3)`` int64 rows ``(k, i, j)``, ``i < j`` node indices, from a conflict matrix."""
    iu, ju = np.nonzero(np.triu(bad, 1))
    out = np.empty((len(iu), 3), dtype=np.int64)
    out[:, 0] = k
    out[:, 1] = np.asarray(g.nodes)[iu]
    out[:, 2] = np.asarray(g.nodes)[ju]
    return out


def pair_conflicts(graphs: list[AgentGraph]) -> list[tuple[int, int, int]]:
    """Every ``(k, i, j)`` (``i < j`` node indices) that agent ``k`` cannot serve together."""
    out = []
    for k, g in enumerate(graphs):
        if len(g.nodes) >= 2:
            out += [tuple(int(x) for x in row) for row in _pairs_of(k, g, conflict_matrix(g)).tolist()]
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


#: The root LP is not attempted when it has more arcs than this per second of its time budget (building and
#: solving it would only spend the time limit without a bound; pair conflicts are still returned).
ARCS_PER_SECOND = 100_000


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

    ``seconds`` bounds the whole call: conflict matrices, LP building, each LP (HiGHS ``time_limit``) and the
    separation loops check the same deadline; whatever is not done by then is skipped (cuts are optional, so
    stopping early never makes a bound invalid).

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
    t_end = time.perf_counter() + max(float(seconds), 0.0)
    del classes  # symmetry constraints are not needed for separation
    routes = [1] * len(graphs) if caps is None else [int(c) for c in caps]
    adjs, pairs = _conflicts(graphs, routes, t_end)
    A = sum(len(g.arcs) for g in graphs)
    P = sum(len(g.nodes) for g in graphs)
    if A == 0 or P == 0 or A > ARCS_PER_SECOND * max(seconds, 0.0) or time.perf_counter() > t_end:
        return RootCuts(pairs, [], None, None, 0)
    lp = _RootLP.build(graphs, rewards, num_nodes, routes, pairs)
    loop = _CutLoop(lp, graphs, adjs, routes, cliques)
    loop.run(t_end, max_rounds)
    fixed_arcs: frozenset[tuple[int, int, int]] = frozenset()
    fixed_pairs: frozenset[tuple[int, int]] = frozenset()
    if incumbent is not None and loop.last is not None:
        fixed_arcs, fixed_pairs = lp.fix(loop.last_res, loop.last, incumbent, int_rewards)
    return RootCuts(
        pairs,
        loop.gsecs,
        loop.last,
        loop.first,
        loop.rounds,
        fixed_arcs,
        fixed_pairs,
        float(incumbent or 0.0),
        loop.clique_cuts,
    )


def _conflicts(graphs: list[AgentGraph], routes: list[int], t_end: float) -> tuple[list[np.ndarray | None], np.ndarray]:
    """Each graph's conflict matrix (``None`` past the deadline or under two nodes) and the ``(p, 3)`` pair
    conflicts of the single-route graphs (valid for any matrix: shortest-path lower bounds)."""
    adjs: list[np.ndarray | None] = []
    for g in graphs:
        adjs.append(conflict_matrix(g, t_end) if len(g.nodes) > 1 and time.perf_counter() < t_end else None)
    pair_blocks = [_pairs_of(k, g, adjs[k]) for k, g in enumerate(graphs) if routes[k] == 1 and adjs[k] is not None]
    pairs = np.concatenate(pair_blocks) if pair_blocks else np.zeros((0, 3), dtype=np.int64)
    return adjs, pairs


def _per_arc(graphs: list[AgentGraph], values: Callable[[AgentGraph], np.ndarray]) -> np.ndarray:
    """``values(g)`` (one float per arc of ``g``) of every graph, concatenated."""
    return np.concatenate([values(g) if len(g.arcs) else np.zeros(0) for g in graphs])


@dataclass
class _RootLP:
    """The length-flow LP relaxation over all graphs, columns ``x (A) | y (P) | z (M) | f (A)``: arc ``a``
    of graph ``ak[a]`` runs from vertex ``au[a]`` to ``av[a]``; the ``y`` block of graph ``k`` starts at
    ``yoff[k]``, its column ``p`` is agent ``yk[p]`` at node ``yn[p]``."""

    M: int
    A: int
    P: int
    ak: np.ndarray
    au: np.ndarray
    av: np.ndarray
    cost: np.ndarray
    yoff: np.ndarray
    yk: np.ndarray
    yn: np.ndarray
    obj: np.ndarray = field(default_factory=lambda: np.zeros(0))
    bounds: np.ndarray = field(default_factory=lambda: np.zeros((0, 2)))
    A_eq: Any = None
    b_eq: np.ndarray = field(default_factory=lambda: np.zeros(0))
    base_ub: Any = None
    base_b: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def X(self) -> int:
        return 0

    @property
    def Y(self) -> int:
        return self.A

    @property
    def Z(self) -> int:
        return self.A + self.P

    @property
    def F(self) -> int:
        return self.A + self.P + self.M

    @property
    def ncol(self) -> int:
        return self.F + self.A

    @classmethod
    def build(
        cls, graphs: list[AgentGraph], rewards: np.ndarray, num_nodes: int, routes: list[int], pairs: np.ndarray
    ) -> _RootLP:
        M = len(graphs)
        n_of = np.array([len(g.nodes) for g in graphs], dtype=np.int64)
        A_of = np.array([len(g.arcs) for g in graphs], dtype=np.int64)
        arcs = np.concatenate([np.asarray(g.arcs, dtype=np.int64).reshape(-1, 2) for g in graphs])
        lp = cls(
            M=M,
            A=int(A_of.sum()),
            P=int(n_of.sum()),
            ak=np.repeat(np.arange(M), A_of),
            au=arcs[:, 0],
            av=arcs[:, 1],
            cost=_per_arc(graphs, lambda g: np.asarray(g.cost, dtype=np.float64)[g.arcs[:, 0], g.arcs[:, 1]]),
            yoff=np.concatenate([[0], np.cumsum(n_of)[:-1]]).astype(np.int64),
            yk=np.repeat(np.arange(M), n_of),
            yn=np.concatenate([np.asarray(g.nodes, dtype=np.int64) for g in graphs]),
        )
        lp.A_eq, lp.b_eq = lp._equalities()
        lp.base_ub, lp.base_b = lp._inequalities(graphs, num_nodes, routes, pairs)
        lp.obj = np.zeros(lp.ncol)
        lp.obj[lp.Y : lp.Y + lp.P] = -np.asarray(rewards, dtype=float)[lp.yn]
        lp.bounds = np.zeros((lp.ncol, 2))
        lp.bounds[:, 1] = 1.0
        lp.bounds[lp.Z : lp.Z + M, 1] = routes
        lp.bounds[lp.F :, 1] = np.inf
        return lp

    def vrow(self, v: np.ndarray) -> np.ndarray:
        """Vertex row of each arc end: the (agent, node) pairs' rows ``0..P-1``, then the depots'."""
        return np.where(v > 0, self.yoff[self.ak] + v - 1, self.P + self.ak)

    def _equalities(self) -> tuple[Any, np.ndarray]:
        """Degrees (in and out of each vertex equal its ``y``, ``z`` at a depot) and flow conservation."""
        import scipy.sparse as sp

        A, P, M, X, Y, Z, F = self.A, self.P, self.M, self.X, self.Y, self.Z, self.F
        au, av, ak, yoff, cost = self.au, self.av, self.ak, self.yoff, self.cost
        ar, pr, mr = np.arange(A), np.arange(P), np.arange(M)
        er, ec, ev = [], [], []
        # degrees: in(v) - y_v = 0 (rows 0..P+M-1), out(v) - y_v = 0 (rows P+M..); depot rows use z_k
        for base, ends in ((0, av), (P + M, au)):
            er += [base + self.vrow(ends), base + pr, base + P + mr]
            ec += [X + ar, Y + pr, Z + mr]
            ev += [np.ones(A), -np.ones(P), -np.ones(M)]
        base = 2 * (P + M)
        # flow conservation at nodes: out_f - in_f - sum_out c x = 0
        fu, fv = np.flatnonzero(au > 0), np.flatnonzero(av > 0)
        er += [base + yoff[ak[fu]] + au[fu] - 1] * 2 + [base + yoff[ak[fv]] + av[fv] - 1]
        ec += [F + fu, X + fu, F + fv]
        ev += [np.ones(len(fu)), -cost[fu], -np.ones(len(fv))]
        base += P
        # depot: f_0v - c x = 0
        d0 = np.flatnonzero(au == 0)
        er += [base + np.arange(len(d0))] * 2
        ec += [F + d0, X + d0]
        ev += [np.ones(len(d0)), -cost[d0]]
        n_eq = base + len(d0)
        A_eq = sp.csr_array((np.concatenate(ev), (np.concatenate(er), np.concatenate(ec))), shape=(n_eq, self.ncol))
        return A_eq, np.zeros(n_eq)

    def _inequalities(
        self, graphs: list[AgentGraph], num_nodes: int, routes: list[int], pairs: np.ndarray
    ) -> tuple[Any, np.ndarray]:
        """Flow bounds per arc, the budget per graph, ``y <= z``, each node at most once, pair conflicts."""
        import scipy.sparse as sp

        A, P, M, X, Y, Z, F = self.A, self.P, self.M, self.X, self.Y, self.Z, self.F
        au, av, ak, yoff, yk, yn, cost = self.au, self.av, self.ak, self.yoff, self.yk, self.yn, self.cost
        ar, pr = np.arange(A), np.arange(P)
        headu = _per_arc(graphs, lambda g: np.asarray(g.head, dtype=np.float64)[g.arcs[:, 0]])
        tailv = _per_arc(graphs, lambda g: np.asarray(g.tail, dtype=np.float64)[g.arcs[:, 1]])
        budget = np.array([float(g.budget) for g in graphs])
        lo = np.where(au > 0, headu, 0.0) + cost
        hi = budget[ak] - np.where(av > 0, tailv, 0.0)
        ur, uc, uv, ubl = [], [], [], []
        # lo x - f <= 0 ; f - hi x <= 0
        ur += [2 * ar, 2 * ar, 2 * ar + 1, 2 * ar + 1]
        uc += [X + ar, F + ar, F + ar, X + ar]
        uv += [lo, -np.ones(A), np.ones(A), -hi]
        ubl.append(np.zeros(2 * A))
        r2 = 2 * A
        # budget per graph
        ur.append(r2 + ak)
        uc.append(X + ar)
        uv.append(cost)
        ubl.append(np.array(routes, dtype=float) * budget)
        r2 += M
        # y <= z
        ur += [r2 + pr, r2 + pr]
        uc += [Y + pr, Z + yk]
        uv += [np.ones(P), -np.ones(P)]
        ubl.append(np.zeros(P))
        r2 += P
        # each node at most once (over the graphs that keep it)
        cnt = np.bincount(yn, minlength=num_nodes)
        multi = cnt[yn] > 1
        rank = np.cumsum(cnt > 1) - 1
        ur.append(r2 + rank[yn[multi]])
        uc.append(Y + pr[multi])
        uv.append(np.ones(int(multi.sum())))
        nm = int((cnt > 1).sum())
        ubl.append(np.ones(nm))
        r2 += nm
        # pair conflicts
        if len(pairs):
            # position of node i in graph k's y block
            pos = [np.full(num_nodes, -1, dtype=np.int64) for _ in range(M)]
            for k, g in enumerate(graphs):
                pos[k][np.asarray(g.nodes, dtype=np.int64)] = np.arange(len(g.nodes))
            posm = np.stack(pos)
            pi = yoff[pairs[:, 0]] + posm[pairs[:, 0], pairs[:, 1]]
            pj = yoff[pairs[:, 0]] + posm[pairs[:, 0], pairs[:, 2]]
            q = np.arange(len(pairs))
            ur += [r2 + q, r2 + q]
            uc += [Y + pi, Y + pj]
            uv += [np.ones(len(q)), np.ones(len(q))]
            ubl.append(np.ones(len(q)))
            r2 += len(q)
        base_ub = sp.csr_array((np.concatenate(uv), (np.concatenate(ur), np.concatenate(uc))), shape=(r2, self.ncol))
        return base_ub, np.concatenate(ubl)

    def fix(
        self, res: Any, last: float, incumbent: float, int_rewards: bool
    ) -> tuple[frozenset[tuple[int, int, int]], frozenset[tuple[int, int]]]:
        """Reduced-cost fixing on the LP result ``res`` (value ``last``): the arcs ``(agent, tail node, head
        node; -1 = depot)`` and ``(agent, node)`` pairs at 0 that no solution better than ``incumbent`` uses."""
        A, P, X, Y = self.A, self.P, self.X, self.Y
        au, av, ak, yoff, yk, yn = self.au, self.av, self.ak, self.yoff, self.yk, self.yn
        rc = np.asarray(res.lower.marginals)
        capv = last - rc  # bound on the reward of any solution that sets the column to 1
        beaten = np.floor(capv + 1e-6) <= incumbent if int_rewards else capv * (1 + 1e-7) + 1e-7 <= incumbent
        node_u = np.where(au > 0, yn[np.clip(yoff[ak] + au - 1, 0, max(P - 1, 0))], -1)
        node_v = np.where(av > 0, yn[np.clip(yoff[ak] + av - 1, 0, max(P - 1, 0))], -1)
        fa = np.flatnonzero(beaten[X : X + A] & (res.x[X : X + A] < 1e-9))
        fixed_arcs = set(zip(ak[fa].tolist(), node_u[fa].tolist(), node_v[fa].tolist(), strict=True))
        fp = np.flatnonzero(beaten[Y : Y + P] & (res.x[Y : Y + P] < 1e-9))
        fixed_pairs = set(zip(yk[fp].tolist(), yn[fp].tolist(), strict=True))
        return frozenset(fixed_arcs), frozenset(fixed_pairs)


class _CutLoop:
    """The cutting-plane loop: solve the LP with the rows found so far, separate GSECs (max-flow) and clique
    cuts on its solution, repeat while rows are found, rounds and time remain."""

    def __init__(
        self, lp: _RootLP, graphs: list[AgentGraph], adjs: list[np.ndarray | None], routes: list[int], cliques: bool
    ) -> None:
        self.lp, self.graphs, self.adjs, self.routes, self.cliques = lp, graphs, adjs, routes, cliques
        self.gsecs: list[tuple[int, frozenset[int], int]] = []
        self.clique_cuts: list[tuple[int, frozenset[int], int]] = []
        self.seen: list[set[frozenset[int]]] = [set() for _ in range(lp.M)]
        self.first: float | None = None
        self.last: float | None = None
        self.last_res: Any = None
        self.rounds = 0
        self.arc_by_agent = [np.flatnonzero(lp.ak == k) for k in range(lp.M)]
        self.extra_r: list[np.ndarray] = []
        self.extra_c: list[np.ndarray] = []
        self.extra_v: list[np.ndarray] = []
        self.extra_b: list[float] = []

    def add_row(self, cols: np.ndarray, vals: np.ndarray, rhs: float) -> None:
        self.extra_r.append(np.full(len(cols), len(self.extra_b), dtype=np.int64))
        self.extra_c.append(cols)
        self.extra_v.append(vals)
        self.extra_b.append(rhs)

    def run(self, t_end: float, max_rounds: int) -> None:
        import scipy.sparse as sp
        from scipy.optimize import linprog

        lp = self.lp
        while time.perf_counter() < t_end and self.rounds < max_rounds:
            if self.extra_b:
                ext = sp.csr_array(
                    (np.concatenate(self.extra_v), (np.concatenate(self.extra_r), np.concatenate(self.extra_c))),
                    shape=(len(self.extra_b), lp.ncol),
                )
                A_ub = sp.vstack([lp.base_ub, ext], format="csr")
                b_ub = np.concatenate([lp.base_b, self.extra_b])
            else:
                A_ub, b_ub = lp.base_ub, lp.base_b
            left = t_end - time.perf_counter()
            if left <= 0.01:
                break
            res = linprog(
                lp.obj,
                A_ub=A_ub,
                b_ub=b_ub,
                A_eq=lp.A_eq,
                b_eq=lp.b_eq,
                bounds=lp.bounds,
                method="highs",
                options={"time_limit": left},
            )
            if res.status != 0:
                break
            self.last = -float(res.fun)
            self.last_res = res
            if self.first is None:
                self.first = self.last
            added = 0
            for k in range(lp.M):
                if time.perf_counter() > t_end:
                    break
                added += self._separate(k, res.x, t_end)
            self.rounds += 1
            if not added:
                break

    def _separate(self, k: int, sol: np.ndarray, t_end: float) -> int:
        """Graph ``k``'s violated GSECs and clique cuts on the LP solution ``sol``, added as rows; how many."""
        import scipy.sparse as sp
        from scipy.sparse.csgraph import breadth_first_order, maximum_flow

        lp, g = self.lp, self.graphs[k]
        X, Y, au, av, yoff = lp.X, lp.Y, lp.au, lp.av, lp.yoff
        n = len(g.nodes)
        sel = self.arc_by_agent[k]
        cap = np.floor(sol[X + sel] * 1e6).astype(np.int32)
        keep = cap > 0
        if not keep.any():
            return 0
        added = 0
        graph = sp.csr_array((cap[keep], (au[sel][keep], av[sel][keep])), shape=(n + 1, n + 1))
        for v in range(1, n + 1):
            p = int(yoff[k]) + v - 1
            if sol[Y + p] < 1e-3:
                continue
            if time.perf_counter() > t_end:
                break
            mf = maximum_flow(graph, 0, v)
            if mf.flow_value / 1e6 >= sol[Y + p] - 1e-3:
                continue
            # source side: reachable from the depot in the residual graph
            resid = (graph - mf.flow).tocsr()
            resid.data[resid.data < 0] = 0
            resid.eliminate_zeros()
            src = breadth_first_order(resid, 0, directed=True, return_predecessors=False)
            in_S = np.ones(n + 1, dtype=bool)
            in_S[0] = False
            in_S[src] = False
            if not in_S[v]:
                continue
            cols = sel[~in_S[au[sel]] & in_S[av[sel]]]
            # -x(delta^-(S)) + y <= 0
            self.add_row(np.concatenate([X + cols, [Y + p]]), np.concatenate([-np.ones(len(cols)), [1.0]]), 0.0)
            S = np.flatnonzero(in_S) - 1
            self.gsecs.append((k, frozenset(int(i) for i in np.asarray(g.nodes)[S]), int(g.nodes[v - 1])))
            added += 1
        adj = self.adjs[k]
        if self.cliques and adj is not None:
            yv = sol[Y + yoff[k] : Y + yoff[k] + n]
            for K in _clique_cuts(adj, yv, self.routes[k], self.seen[k]):
                self.add_row(Y + yoff[k] + np.asarray(K, dtype=np.int64), np.ones(len(K)), float(self.routes[k]))
                self.clique_cuts.append((k, frozenset(int(g.nodes[w]) for w in K), self.routes[k]))
                added += 1
        return added


def restrict(graphs: list[AgentGraph], cuts: RootCuts | None) -> list[AgentGraph]:
    """The graphs without the arcs that reduced-cost fixing removed (arcs at a fixed agent–node pair too)."""
    if cuts is None or not (cuts.fixed_arcs or cuts.fixed_pairs):
        return graphs
    out = []
    fa = np.array(sorted(cuts.fixed_arcs), dtype=np.int64).reshape(-1, 3)
    fp = np.array(sorted(cuts.fixed_pairs), dtype=np.int64).reshape(-1, 2)
    for k, g in enumerate(graphs):
        node = np.concatenate([[-1], np.asarray(g.nodes, dtype=np.int64)])
        W = int(max(node.max(), fa[:, 1:].max(initial=0))) + 2
        arcs = np.asarray(g.arcs, dtype=np.int64).reshape(-1, 2)
        nu, nv = node[arcs[:, 0]], node[arcs[:, 1]]
        mine = fa[fa[:, 0] == k]
        drop = np.isin((nu + 1) * W + (nv + 1), (mine[:, 1] + 1) * W + (mine[:, 2] + 1))
        gone = fp[fp[:, 0] == k, 1]
        drop |= np.isin(nu, gone) | np.isin(nv, gone)
        out.append(AgentGraph(g.nodes, g.arcs[~drop], g.cost, g.budget, g.head, g.tail, g.metric))
    return out
