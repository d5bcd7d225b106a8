"""The compact MILP of ``milp`` as a cvxpy model in standard form (:func:`build`): its arrays per arc and per
(group, node) pair, the constraints (``FORMULATION.md``), cut rows in bulk, and the conversion between a
solution and a column vector of the standard form (:func:`vector`, :func:`tours`)."""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Solution

from ._common import AgentGraph, check
from ._cuts import RootCuts


@dataclass
class _Model:
    graphs: list[AgentGraph]  # one per group
    groups: list[list[int]]  # the agents each graph stands for (its depot has up to len(group) routes)
    arc_agent: np.ndarray  # (A,) group of each arc
    arc_u: np.ndarray  # (A,) tail vertex
    arc_v: np.ndarray  # (A,) head vertex
    y_agent: np.ndarray  # (P,) group of each (group, node) pair
    y_node: np.ndarray  # (P,) node index
    cols: dict[str, tuple[int, int]]  # variable name -> (first column, size) in the standard form
    data: dict[str, Any]
    is_int: np.ndarray  # (num columns,) integrality
    is_bool: np.ndarray  # (num columns,) binary columns (integer ones are the groups' route counts)
    # cut rows ``lo <= a x`` in bulk: (lower bounds, CSR rows over the model's columns) blocks
    cut_blocks: list[tuple[np.ndarray, Any]] = field(default_factory=list)

    def add_cuts(self, cuts: RootCuts, deadline: Deadline | None = None) -> None:
        """Pair conflicts, GSECs and clique cuts as rows on this model's columns (vectorised, in bulk)."""
        import scipy.sparse as sp

        x0, _ = self.cols["x"]
        y0, _ = self.cols["y"]
        ncol = self.data["c"].shape[0]
        G = len(self.graphs)
        N = int(max([int(np.max(g.nodes, initial=-1)) for g in self.graphs] + [-1])) + 1
        posm = np.full((G, max(N, 1)), -1, dtype=np.int64)  # (group, node) -> position in y, -1 if absent
        posm[self.y_agent, self.y_node] = np.arange(len(self.y_node))
        pairs = np.asarray(cuts.pairs, dtype=np.int64).reshape(-1, 3)
        if len(pairs):
            pairs = pairs[(pairs[:, 0] < G) & (pairs[:, 1] < N) & (pairs[:, 2] < N)]
            pi, pj = posm[pairs[:, 0], pairs[:, 1]], posm[pairs[:, 0], pairs[:, 2]]
            ok = (pi >= 0) & (pj >= 0)
            pi, pj = pi[ok], pj[ok]
            q = len(pi)
            if q:  # -y_i - y_j >= -1
                rows = sp.csr_array(
                    (-np.ones(2 * q), (np.repeat(np.arange(q), 2), np.stack([y0 + pi, y0 + pj], 1).ravel())),
                    shape=(q, ncol),
                )
                self.cut_blocks.append((np.full(q, -1.0), rows))
        lo_, r_, c_, v_ = [], [], [], []
        ends: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        for k, S, v in cuts.gsecs:
            if deadline is not None:
                check(deadline)
            if k >= G or v >= N or posm[k, v] < 0:
                continue
            if k not in ends:
                node = np.concatenate([[-1], np.asarray(self.graphs[k].nodes, dtype=np.int64)])
                sel = np.flatnonzero(self.arc_agent == k)
                ends[k] = (sel, node[self.arc_u[sel]], node[self.arc_v[sel]])
            sel, nu, nv = ends[k]
            Sa = np.fromiter(S, dtype=np.int64)
            cols = x0 + sel[np.isin(nv, Sa) & ~np.isin(nu, Sa)]
            row = len(lo_)
            lo_.append(0.0)  # x(delta^-(S)) - y_v >= 0
            r_.append(np.full(len(cols) + 1, row))
            c_.append(np.concatenate([cols, [y0 + posm[k, v]]]))
            v_.append(np.concatenate([np.ones(len(cols)), [-1.0]]))
        for k, K, routes in cuts.cliques:  # sum_{i in K} y_ki <= routes
            if k >= G:
                continue
            Ka = np.fromiter(K, dtype=np.int64)
            ps = posm[k, Ka[Ka < N]]
            ps = ps[ps >= 0]
            if len(ps) > routes:
                row = len(lo_)
                lo_.append(-float(routes))
                r_.append(np.full(len(ps), row))
                c_.append(y0 + ps)
                v_.append(-np.ones(len(ps)))
        if lo_:
            rows = sp.csr_array((np.concatenate(v_), (np.concatenate(r_), np.concatenate(c_))), shape=(len(lo_), ncol))
            self.cut_blocks.append((np.asarray(lo_), rows))

    @property
    def num_cut_rows(self) -> int:
        return sum(len(lo) for lo, _ in self.cut_blocks)


def _sparse(rows, cols, vals, shape):
    import scipy.sparse as sp

    return sp.csr_array(
        (np.asarray(vals, dtype=float), (np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64))),
        shape=shape,
    )


@dataclass
class _Arcs:
    """The model's arrays: per arc (group ``agent``, tail ``u``, head ``v``, ``cost``, flow bounds ``lo``/``hi``
    and ``flow_cost``, the vertex rows of its head and tail), per (group, node) pair (``y_agent``, ``y_node``),
    and per group (``routes``, ``budget``)."""

    agent: np.ndarray
    u: np.ndarray
    v: np.ndarray
    cost: np.ndarray
    flow_cost: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    head_row: np.ndarray
    tail_row: np.ndarray
    y_agent: np.ndarray
    y_node: np.ndarray
    routes: np.ndarray
    budget: np.ndarray

    @property
    def A(self) -> int:
        return len(self.u)

    @property
    def P(self) -> int:
        return len(self.y_node)


def _arcs(graphs: list[AgentGraph], groups: list[list[int]]) -> _Arcs:
    """The arrays of the model on ``graphs`` (one per group)."""
    M = len(groups)
    routes = np.array([len(g) for g in groups], dtype=float)
    n_of = np.array([len(g.nodes) for g in graphs], dtype=np.int64)
    A_of = np.array([len(g.arcs) for g in graphs], dtype=np.int64)
    P = int(n_of.sum())
    eps = np.zeros(M)
    for k, g in enumerate(graphs):
        n = len(g.nodes)
        inner = g.cost[1:, 1:][~np.eye(n, dtype=bool)]
        # zero-length arcs would allow a detached zero-length cycle: give every arc +eps in the flow
        eps[k] = 0.0 if inner.size == 0 or inner.min() > 0 else 1e-7 * max(g.budget, 1e-9) / (n + 1)
    ak = np.repeat(np.arange(M), A_of)
    arcs = np.concatenate([np.asarray(g.arcs, dtype=np.int64).reshape(-1, 2) for g in graphs])
    au, av = arcs[:, 0], arcs[:, 1]

    def per_arc(get) -> np.ndarray:
        return np.concatenate([np.asarray(get(g), dtype=np.float64) for g in graphs])

    cost = per_arc(lambda g: g.cost[g.arcs[:, 0], g.arcs[:, 1]] if len(g.arcs) else np.zeros(0))
    headu = per_arc(lambda g: g.head[g.arcs[:, 0]] if len(g.arcs) else np.zeros(0))
    tailv = per_arc(lambda g: g.tail[g.arcs[:, 1]] if len(g.arcs) else np.zeros(0))
    bud = np.array([float(g.budget) for g in graphs])
    flow_cost = cost + eps[ak]
    lo = np.where(au > 0, headu, 0.0) + flow_cost
    hi = bud[ak] + eps[ak] * (n_of[ak] + 1) - np.where(av > 0, tailv, 0.0)
    yoff = np.concatenate([[0], np.cumsum(n_of)[:-1]]).astype(np.int64)
    yk = np.repeat(np.arange(M), n_of)
    yn = np.concatenate([np.asarray(g.nodes, dtype=np.int64) for g in graphs])
    # every "vertex row": (agent, node) pairs first, then one depot row per agent
    head_row = np.where(av > 0, yoff[ak] + av - 1, P + ak)
    tail_row = np.where(au > 0, yoff[ak] + au - 1, P + ak)
    return _Arcs(ak, au, av, cost, flow_cost, lo, hi, head_row, tail_row, yk, yn, routes, bud)


def _constraints(m: _Arcs, rewards: np.ndarray, classes: list[list[int]], N: int) -> tuple[Any, list[Any], Any]:
    """``(variables x, y, z, f; the constraints; the objective)`` of the model on the arrays ``m``."""
    import cvxpy as cp

    A, P, M = m.A, m.P, len(m.routes)
    ak, au, av, head_row, tail_row = m.agent, m.u, m.v, m.head_row, m.tail_row
    routes, bud, cost, flow_cost, yk, yn = m.routes, m.budget, m.cost, m.flow_cost, m.y_agent, m.y_node
    ar = np.arange(A)
    x = cp.Variable(A, boolean=True, name="x")
    y = cp.Variable(max(P, 1), boolean=True, name="y")
    # z: routes out of each group's depot (binary for a single agent)
    z = cp.Variable(M, boolean=True, name="z") if routes.max() == 1 else cp.Variable(M, integer=True, name="z")
    f = cp.Variable(A, nonneg=True, name="f")
    cons = []
    shape = (P + M, A)
    In = _sparse(head_row, ar, np.ones(A), shape)
    Out = _sparse(tail_row, ar, np.ones(A), shape)
    yz = cp.hstack([y, z]) if P else z
    if not P:
        In, Out = In[P:], Out[P:]
    cons += [In @ x == yz, Out @ x == yz]
    cons += [f >= cp.multiply(m.lo, x), f <= cp.multiply(m.hi, x)]
    dep = np.flatnonzero(au == 0)
    if len(dep):
        D0 = _sparse(np.arange(len(dep)), dep, np.ones(len(dep)), (len(dep), A))
        cons += [D0 @ f == D0 @ cp.multiply(flow_cost, x)]
    out_n = np.flatnonzero(au != 0)
    in_n = np.flatnonzero(av != 0)
    if P and len(out_n):
        Fo = _sparse(tail_row[out_n], out_n, np.ones(len(out_n)), (P, A))
        Fi = _sparse(head_row[in_n], in_n, np.ones(len(in_n)), (P, A))
        Co = _sparse(tail_row[out_n], out_n, flow_cost[out_n], (P, A))
        cons += [Fo @ f - Fi @ f == Co @ x]
    # plain budget per agent (implied by the flow into the depot; helps presolve and cuts)
    cons += [_sparse(ak, ar, cost, (M, A)) @ x <= routes * bud]
    if routes.max() > 1:
        cons += [z >= 0, z <= routes]
    r_y = np.asarray(rewards, dtype=np.float64)[yn] if P else np.zeros(1)
    if P:
        cons += [y <= z[yk]]
        cons += [_sparse(yn, np.arange(P), np.ones(P), (N, P)) @ y <= 1]
        for g in classes:
            for a, b in itertools.pairwise(g):
                if (yk == a).any():
                    cons += [(r_y * (yk == a)) @ y >= (r_y * (yk == b)) @ y]
    return (x, y, z, f), cons, cp.Maximize(r_y @ y if P else 0 * cp.sum(z))


def build(
    instance: Instance,
    graphs: list[AgentGraph],
    groups: list[list[int]],
    classes: list[list[int]],
    deadline: Deadline,
    rewards: np.ndarray,
) -> _Model | None:
    """The cvxpy model on the groups' reduced ``graphs``, in standard form (``get_problem_data``); ``rewards``
    in the model's (scaled) units. None when no agent can serve any node (all-idle is optimal)."""
    import cvxpy as cp

    if sum(len(g.arcs) for g in graphs) == 0:
        return None  # no agent can serve any node: the all-idle solution is optimal
    check(deadline)
    m = _arcs(graphs, groups)
    (x, y, z, f), cons, objective = _constraints(m, rewards, classes, instance.num_nodes)
    prob = cp.Problem(objective, cons)
    check(deadline)
    data, _, _ = prob.get_problem_data(cp.HIGHS, canon_backend=cp.SCIPY_CANON_BACKEND)
    check(deadline)
    var_cols = data["param_prob"].var_id_to_col
    cols = {v.name(): (var_cols[v.id], v.size) for v in (x, y, z, f)}
    is_int = np.zeros(data["c"].shape[0], dtype=bool)
    is_int[list(data["bool_vars_idx"]) + list(data["int_vars_idx"])] = True
    is_bool = np.zeros_like(is_int)
    is_bool[list(data["bool_vars_idx"])] = True
    return _Model(
        graphs,
        groups,
        m.agent.astype(np.int64),
        m.u.astype(np.int64),
        m.v.astype(np.int64),
        m.y_agent.astype(np.int64),
        m.y_node.astype(np.int64),
        cols,
        data,
        is_int,
        is_bool,
    )


def vector(mod: _Model, instance: Instance, sol: Solution) -> np.ndarray:
    """The standard-form column vector of a solution (for ``setSolution``)."""
    ncol = mod.data["c"].shape[0]
    out = np.zeros(ncol)
    x0, _ = mod.cols["x"]
    y0, _ = mod.cols["y"]
    z0, _ = mod.cols["z"]
    f0, _ = mod.cols["f"]
    triples = zip(mod.arc_agent.tolist(), mod.arc_u.tolist(), mod.arc_v.tolist(), strict=True)
    arc_pos = {kuv: a for a, kuv in enumerate(triples)}
    y_pos = {(int(k), int(i)): p for p, (k, i) in enumerate(zip(mod.y_agent, mod.y_node, strict=True))}
    group_of = {a: k for k, grp in enumerate(mod.groups) for a in grp}
    for agent, t in enumerate(sol.tours):
        if not t:
            continue
        k = group_of[agent]
        g = mod.graphs[k]
        vert = {int(i): v + 1 for v, i in enumerate(g.nodes)}
        seq = [0, *(vert[i] for i in t), 0]
        out[z0 + k] += 1.0
        run = 0.0
        for u, v in itertools.pairwise(seq):
            a = arc_pos[(k, u, v)]
            run += g.cost[u, v]
            out[x0 + a] = 1.0
            out[f0 + a] = run
        for i in t:
            out[y0 + y_pos[(k, int(i))]] = 1.0
    return out


def tours(mod: _Model, col: np.ndarray, M: int) -> Solution:
    """The routes of a column vector: per group, one route per arc out of its depot, given to its agents
    in order (the model allows at most ``len(group)`` such arcs)."""
    x0, nx = mod.cols["x"]
    xs = col[x0 : x0 + nx] > 0.5
    G = len(mod.groups)
    succ: list[dict[int, int]] = [{} for _ in range(G)]
    first: list[list[int]] = [[] for _ in range(G)]
    for a in np.flatnonzero(xs[: len(mod.arc_u)]):
        k, u, v = int(mod.arc_agent[a]), int(mod.arc_u[a]), int(mod.arc_v[a])
        if u:
            succ[k][u] = v
        else:
            first[k].append(v)
    tours: list[list[int]] = [[] for _ in range(M)]
    for k, grp in enumerate(mod.groups):
        nodes = mod.graphs[k].nodes
        for agent, v in zip(grp, first[k], strict=False):
            t: list[int] = []
            while v is not None and v != 0 and len(t) <= len(nodes):
                t.append(int(nodes[v - 1]))
                v = succ[k].get(v)
            tours[agent] = t
    return Solution(tours)
