"""Exact backend ``cpsat``: OR-Tools CP-SAT, one circuit per agent over its depot and optional nodes.

Model (per agent ``k``, on its reduced graph, see :func:`solvers.exact._common.agent_graphs`): vertex 0 is
the depot with start and end merged (arc ``0 -> v`` costs ``d(s_k, v)``, ``v -> 0`` costs ``d(v, e_k)``), so
start != end needs no dummy arc; ``AddCircuit`` over the arc literals, a self-loop literal per node (node
skipped) and one on the depot (agent idle: then every node is skipped, and its length is 0). Constraints:
``sum c_a x_a <= B_k``; the length flow of ``FORMULATION.md`` (for CP-SAT's LP); a redundant knapsack
``sum_v y_kv (min_in(v) + min_out(v)) + (1 - idle_k)(min_in(0) + min_out(0)) <= 2 B_k`` (every visited vertex
has one arc in and one out) for propagation; each node served by at most one agent; interchangeable agents
ordered by collected reward; the root cuts of :mod:`solvers.exact._cuts` (pair conflicts, GSECs) and the
objective capped by their LP bound. Objective: maximise ``sum w_i y_ki``.

Floats (CP-SAT is integer): distances are scaled by ``K = distance_resolution / max budget``.

- **Relaxed solve (the bound).** ``c = floor(K d)``, ``B = floor(K (b + FEASIBILITY_TOL max(1, b)))``. Every
  float-feasible tour satisfies it, so its dual bound is a valid bound for the float instance. Rewards: exact
  integers when the instance's rewards are integers; otherwise ``w = ceil(Kr r)`` with ``Kr`` chosen so
  that ``N / Kr <= OPTIMALITY_TOL max(1, H) / 4`` (``H``: a lower bound on the optimum), hence
  ``bound_int / Kr`` is a valid bound and a solution proven optimal for ``w`` is within
  ``OPTIMALITY_TOL / 4`` of the float optimum.
- **Finish.** Each solution is checked by :func:`mssbcr.evaluate`; a tour the rounding let slip over its
  float budget (at most ``n_arcs / K``, ``~1e-5`` relative by default) is re-ordered, then trimmed.
- **Refinement (only if the finish lost value).** The relaxed model is solved again at a 1000x finer ``K``
  (at most twice), hinted with the best solution; the bound is the smallest valid one found.

Status OPTIMAL iff the float value meets the valid bound within :data:`mssbcr.metrics.OPTIMALITY_TOL`.

Time and Ctrl-C (``FORMULATION.md``, "Warm start and time"): one :class:`mssbcr.Deadline` is
checked while the graphs, the root cuts and the model are built (every 2048 arcs); a model that could not be
built in the time left even at an optimistic rate is not started; CP-SAT gets only the time that is left. When
the deadline comes first, the warm start is returned with the reachable-rewards bound. CP-SAT runs with
``catch_sigint_signal = False`` in a worker thread, so Ctrl-C stops it and raises ``KeyboardInterrupt``.
Incumbents are recorded from the CP-SAT solution callback with their float reward after the finish
(``stats["bound_trace"]`` holds ``(seconds, bound)`` at each of them).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import (
    Deadline,
    Instance,
    InvalidParameterError,
    Outcome,
    Solution,
)
from mssbcr.metrics import OPTIMALITY_TOL, meets
from mssbcr.params import check_bool, check_int, check_positive, make_params
from mssbcr.solution import budget_limit

from ._common import (
    C_INT_MAX,
    OutOfTime,
    agent_graphs,
    all_integer,
    is_metric,
    reachable,
    symmetry_classes,
)
from ._common import check as out_of_time_check
from ._cuts import CutParams, RootCuts, restrict, root_cuts
from ._skeleton import FAILED, INFEASIBLE, RAN, UNPROVEN, Incumbent, interruptible, native_status, out_of_time


@dataclass(frozen=True)
class CpsatParams(CutParams):
    """:class:`~solvers.exact._cuts.CutParams` plus

    - ``distance_resolution``: integer units per largest budget (default ``1e6``).
    - ``linearization_level``: CP-SAT's LP strength (0, 1 or 2; default 2: circuit cuts in the LP).
    - ``arrival_times``: add per-node arrival-length variables (MTZ on lengths) for propagation.
    - ``flow``: add the single-commodity "length flow" of ``FORMULATION.md`` (a much stronger LP).
    """

    distance_resolution: float = 1e6
    linearization_level: int = 2
    arrival_times: bool = False
    flow: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        check_positive("distance_resolution", self.distance_resolution)
        if self.distance_resolution > 1e12:  # scaled lengths must stay well inside CP-SAT's int64 arithmetic
            raise InvalidParameterError(f"distance_resolution must be at most 1e12, got {self.distance_resolution!r}")
        check_int("linearization_level", self.linearization_level, 0, C_INT_MAX, numpy=True)
        check_bool("arrival_times", self.arrival_times)
        check_bool("flow", self.flow)
        if self.linearization_level > 2:
            raise InvalidParameterError(f"linearization_level must be 0, 1 or 2, got {self.linearization_level}")


_EPS = 1e-12  # relative guard against float rounding when scaling to integers


@dataclass
class _Model:
    model: Any
    arcs: list[list[tuple[int, int, Any]]]  # per agent: (u, v, literal)
    node_of: list[np.ndarray]  # per agent: vertex v >= 1 -> node index
    y: list[dict[int, Any]]  # per agent: node index -> "visited" literal


def _scaled(instance: Instance, K: float, relaxed: bool) -> tuple[np.ndarray, list[int]]:
    d = instance.dist * K
    b = instance.budgets
    if relaxed:
        budgets = [math.floor(K * budget_limit(bj) * (1 + _EPS)) for bj in b]
        cost = np.floor(d * (1 - _EPS))
    else:
        budgets = [math.floor(K * bj * (1 - _EPS)) for bj in b]
        cost = np.ceil(d * (1 + _EPS))
    cap = max(budgets) + 1
    return np.minimum(cost, cap).astype(np.int64), budgets


_CHECK_EVERY = 2048  # model building checks the deadline every so many arcs
#: A fast machine's CP-SAT model building time per arc (measured 7e-5 s on a loaded 2-core machine): a model whose
#: predicted size, ``sum (reachable nodes + 1)^2``, takes longer than the time left even so is not started
OPTIMISTIC_SECONDS_PER_ARC = 5e-6


def _build(
    instance,
    cost,
    budgets,
    weights,
    params,
    classes,
    hint: Solution | None,
    deadline: Deadline,
    cuts=None,
    reward_scale: float = 1.0,
):
    from ortools.sat.python import cp_model

    m = cp_model.CpModel()
    graphs = restrict(agent_graphs(instance, cost, budgets, params.preprocess, deadline), cuts)
    M, N = instance.num_agents, instance.num_nodes
    all_arcs, node_of, ys = [], [], []
    per_node: list[list[Any]] = [[] for _ in range(N)]
    collected = []
    hint_succ = _hint_successors(hint)
    check = _ticker(deadline)
    for k, g in enumerate(graphs):
        out_of_time_check(deadline)
        idle, y, lits = _agent(m, k, g, params, deadline, check)
        for i, yv in y.items():
            per_node[i].append(yv)
        collected.append(sum(int(weights[i]) * yv for i, yv in y.items()) if y else 0)
        all_arcs.append(lits)
        node_of.append(np.asarray(g.nodes, dtype=np.int64))
        ys.append(y)
        if hint is not None:
            _add_hint(m, g, hint.tours[k], hint_succ[k], idle, y, lits, check)
    for lits_i in per_node:
        if len(lits_i) > 1:
            m.AddAtMostOne(lits_i)
    for g in classes:
        for a, b in itertools.pairwise(g):
            if not isinstance(collected[a], int):
                m.Add(collected[a] >= collected[b])
    total = sum(collected[k] for k in range(M))
    if cuts is not None:
        _add_cuts(m, cuts, all_arcs, node_of, ys, check)
        if cuts.safe_bound is not None and not isinstance(total, int):
            # the LP bound caps the objective: sum ceil(Kr r) y <= Kr * LP + (number of nodes)
            cap = (
                math.floor(cuts.safe_bound)
                if reward_scale == 1.0
                else math.floor(reward_scale * cuts.safe_bound) + instance.num_nodes
            )
            m.Add(total <= cap)
    out_of_time_check(deadline)
    m.Maximize(total)
    return _Model(m, all_arcs, node_of, ys)


def _ticker(deadline: Deadline) -> Any:
    """A ``check()`` for the building loops: the deadline is checked every :data:`_CHECK_EVERY` calls."""
    tick = 0

    def check() -> None:
        nonlocal tick
        tick += 1
        if tick % _CHECK_EVERY == 0:
            out_of_time_check(deadline)

    return check


def _hint_successors(hint: Solution | None) -> list[dict[int, int]]:
    """Per tour of ``hint``, each stop's successor (-1: the depot); an empty dict for an idle agent."""
    out: list[dict[int, int]] = []
    if hint is not None:
        for t in hint.tours:
            seq = [-1, *t, -1]
            out.append({seq[p]: seq[p + 1] for p in range(len(seq) - 1)} if t else {})
    return out


def _agent(m, k: int, g, params, deadline: Deadline, check) -> tuple[Any, dict[int, Any], list[tuple[int, int, Any]]]:
    """Agent ``k``'s variables and constraints on its graph ``g``: the circuit over its visit and arc literals,
    its budget, the length flow or arrival times (``params``) and a redundant knapsack. Returns ``(idle
    literal, node -> visit literal, (u, v, arc literal) list)``."""
    n = len(g.nodes)
    c = g.cost
    lits = []
    circuit = []
    idle = m.NewBoolVar(f"idle{k}")
    circuit.append((0, 0, idle))
    y = {}
    for v in range(1, n + 1):
        yv = m.NewBoolVar(f"y{k}_{g.nodes[v - 1]}")
        circuit.append((v, v, yv.Not()))
        m.AddImplication(yv, idle.Not())
        y[int(g.nodes[v - 1])] = yv
    for u, v in g.arc_list():
        check()
        x = m.NewBoolVar(f"x{k}_{u}_{v}")
        circuit.append((u, v, x))
        lits.append((u, v, x))
    if not n:
        m.Add(idle == 1)
        return idle, y, lits
    m.AddCircuit(circuit)
    m.Add(sum(int(c[u, v]) * x for u, v, x in lits) <= g.budget)
    out_of_time_check(deadline)
    if params.flow:
        _add_flow(m, k, g, lits, check)
    if params.arrival_times:
        _add_arrival_times(m, k, g, lits, check)
    # redundant knapsack on the visit literals: each visited vertex has one arc in and one arc out
    mins_in = np.full(n + 1, g.budget + 1, dtype=np.int64)
    mins_out = np.full(n + 1, g.budget + 1, dtype=np.int64)
    if len(g.arcs):
        ac = c[g.arcs[:, 0], g.arcs[:, 1]]
        np.minimum.at(mins_out, g.arcs[:, 0], ac)
        np.minimum.at(mins_in, g.arcs[:, 1], ac)
    deg = np.minimum(mins_in + mins_out, 2 * g.budget + 2)
    m.Add(sum(int(deg[v]) * y[int(g.nodes[v - 1])] for v in range(1, n + 1)) + int(deg[0]) * (1 - idle) <= 2 * g.budget)
    return idle, y, lits


def _add_flow(m, k: int, g, lits, check) -> None:
    """The time flow: ``f_uv`` = length travelled when leaving ``u`` along ``(u, v)``; LP-strong, subtour-free."""
    n = len(g.nodes)
    c = g.cost
    f = {}
    for u, v, x in lits:
        check()
        lo = int(g.head[u] + c[u, v]) if u else int(c[0, v])
        hi = int(g.budget - g.tail[v])
        if u == 0:
            f[u, v] = int(c[0, v]) * x
            continue
        fv = m.NewIntVar(0, max(hi, 0), f"f{k}_{u}_{v}")
        m.Add(fv >= lo * x)
        m.Add(fv <= hi * x)
        f[u, v] = fv
    outs: list[list[tuple[int, int, Any]]] = [[] for _ in range(n + 1)]
    ins: list[list[tuple[int, int, Any]]] = [[] for _ in range(n + 1)]
    for u, v, x in lits:
        outs[u].append((u, v, x))
        ins[v].append((u, v, x))
    for v in range(1, n + 1):
        check()
        if outs[v] or ins[v]:
            m.Add(
                sum(f[a, b] for a, b, _ in outs[v]) - sum(f[a, b] for a, b, _ in ins[v])
                == sum(int(c[a, b]) * x for a, b, x in outs[v])
            )
    m.Add(sum(f[a, b] for a, b, _ in ins[0]) <= g.budget)


def _add_arrival_times(m, k: int, g, lits, check) -> None:
    """``t_v``: length travelled on arrival at ``v`` (MTZ with lengths), in ``[head_v, B - tail_v]``."""
    n = len(g.nodes)
    c = g.cost
    t = [None] + [
        m.NewIntVar(int(g.head[v]), max(int(g.head[v]), int(g.budget - g.tail[v])), f"t{k}_{v}")
        for v in range(1, n + 1)
    ]
    for u, v, x in lits:
        check()
        if u == 0:
            m.Add(t[v] <= int(c[0, v])).OnlyEnforceIf(x)
        elif v == 0:
            m.Add(t[u] + int(c[u, 0]) <= g.budget).OnlyEnforceIf(x)
        else:
            m.Add(t[v] >= t[u] + int(c[u, v])).OnlyEnforceIf(x)


def _add_hint(m, g, tour, succ: dict[int, int], idle, y: dict[int, Any], lits, check) -> None:
    """Hint one agent's literals with its tour of the warm start (``succ``: its successors)."""
    m.AddHint(idle, not succ)
    for i, yv in y.items():
        m.AddHint(yv, i in tour)
    for u, v, x in lits:
        check()
        a = -1 if u == 0 else int(g.nodes[u - 1])
        b = -1 if v == 0 else int(g.nodes[v - 1])
        m.AddHint(x, succ.get(a) == b)


def _add_cuts(m, cuts: RootCuts, all_arcs, node_of, ys, check=lambda: None) -> None:
    """Pair conflicts, GSECs and clique cuts (valid for every float-feasible tour) on this model's own
    variables."""
    pairs = np.asarray(cuts.pairs, dtype=np.int64).reshape(-1, 3)
    for lo in range(0, len(pairs), 4096):  # in chunks: no Python list of all pairs at once
        for k, i, j in pairs[lo : lo + 4096].tolist():
            check()
            if i in ys[k] and j in ys[k]:
                m.AddBoolOr([ys[k][i].Not(), ys[k][j].Not()])
    ends: dict[int, tuple[np.ndarray, np.ndarray]] = {}
    for k, S, v in cuts.gsecs:
        if v not in ys[k]:
            continue
        check()
        if k not in ends:  # node index at each arc end (-1: the depot)
            node = np.concatenate([[-1], node_of[k]])
            uv = np.array([(a, b) for a, b, _ in all_arcs[k]], dtype=np.int64).reshape(-1, 2)
            ends[k] = (node[uv[:, 0]], node[uv[:, 1]])
        nu, nv = ends[k]
        Sa = np.fromiter(S, dtype=np.int64)
        sel = np.flatnonzero(np.isin(nv, Sa) & ~np.isin(nu, Sa))
        m.Add(sum(all_arcs[k][a][2] for a in sel.tolist()) >= ys[k][v])
    for k, K, routes in cuts.cliques:  # per-agent graphs: routes == 1
        lits = [ys[k][i] for i in K if i in ys[k]]
        if len(lits) > routes:
            m.Add(sum(lits) <= routes)


def _tours(mod: _Model, value) -> Solution:
    tours = []
    for k, lits in enumerate(mod.arcs):
        succ = {u: v for u, v, x in lits if value(x)}
        t = []
        v = succ.get(0)
        while v is not None and v != 0 and len(t) <= len(lits):
            t.append(int(mod.node_of[k][v - 1]))
            v = succ.get(v)
        tours.append(t)
    return Solution(tours)


def _solve(
    mod: _Model, params: CpsatParams, seconds: float, seed: int, gap_units: float, on_solution
) -> tuple[Any, Any]:
    from ortools.sat.python import cp_model

    class _Callback(cp_model.CpSolverSolutionCallback):
        def on_solution_callback(self) -> None:
            on_solution(_tours(mod, self.BooleanValue), self.BestObjectiveBound())

    solver = cp_model.CpSolver()
    p = solver.parameters
    p.num_workers = params.workers
    p.max_time_in_seconds = max(seconds, 0.01)
    p.random_seed = seed
    p.log_search_progress = params.log
    p.linearization_level = params.linearization_level
    # CP-SAT would trap Ctrl-C and return its incumbent as a normal answer; the caller re-raises it instead
    p.catch_sigint_signal = False
    if gap_units > 0:
        p.absolute_gap_limit = gap_units
    status = interruptible(lambda: solver.Solve(mod.model, _Callback()), solver.StopSearch)
    return solver, status


#: CP-SAT's statuses (``CpSolver.StatusName``) as the exact skeleton reads them; OPTIMAL and FEASIBLE: it ran.
STATUS_MAP = {"OPTIMAL": RAN, "FEASIBLE": RAN, "UNKNOWN": UNPROVEN, "INFEASIBLE": INFEASIBLE, "MODEL_INVALID": FAILED}


def _reward_scale(instance: Instance, value: float) -> tuple[float, np.ndarray, float]:
    """``(Kr, integer weights, absolute gap in weight units)``: integer rewards as they are; otherwise scaled so
    that rounding each reward up costs less than the optimality tolerance of a lower bound on the optimum
    (``value``, the warm start's, or the best node some agent reaches alone)."""
    r = instance.rewards
    N = instance.num_nodes
    if all_integer(r):
        return 1.0, r.astype(np.int64), 0.0
    D, d = instance.num_depots, instance.dist
    alone = [
        float(r[i]) for i in range(N) if any(d[a.start, D + i] + d[D + i, a.end] <= a.budget for a in instance.agents)
    ]
    H = max(value, max(alone, default=0.0), 0.0)
    Kr = 4.0 * max(N, 1) / (OPTIMALITY_TOL * max(1.0, H))
    Kr = min(Kr, 2.0**50 / max(1.0, float(r.sum())))
    weights = np.ceil(r * Kr * (1 + _EPS)).astype(np.int64)
    gap_units = float(max(N, 1)) if Kr * OPTIMALITY_TOL * max(1.0, H) >= 4 * max(N, 1) else 0.0
    return Kr, weights, gap_units


def run(instance: Instance, *, time_limit: float | None = None, seed: int = 0, **params: Any) -> Outcome:
    """Solve with CP-SAT; see the module docstring for the model and the float scheme."""
    import ortools.sat.python.cp_model  # noqa: F401  (imported before the clock starts, as always)

    deadline = Deadline.after(time_limit)
    prm: CpsatParams = make_params(CpsatParams, "cpsat", params)
    N = instance.num_nodes
    classes = symmetry_classes(instance) if prm.symmetry_breaking else []
    inc, start = Incumbent.warm(instance, prm, deadline, classes)
    r = instance.rewards
    Kr, weights, gap_units = _reward_scale(instance, inc.value)
    stats: dict[str, Any] = {"reward_scale": Kr, "warm_start": None if start is None else float(inc.value)}
    cuts = None
    relaxed = [budget_limit(b) for b in instance.budgets]
    reach = None
    try:  # float graphs: every float-feasible tour lies in them (root cuts; reachable nodes for a bound)
        reach = reachable(instance, instance.dist, relaxed, is_metric(instance, instance.dist), deadline)
        if (
            math.isfinite(deadline.remaining())
            and sum(float(len(n) + 1) ** 2 for n in reach) * OPTIMISTIC_SECONDS_PER_ARC > deadline.remaining()
        ):
            # even at an optimistic rate the model could not be built in the time left: skip to the end
            return out_of_time(instance, reach, start, inc.incumbents, {**stats, "model_too_large": True})
        fgraphs = agent_graphs(instance, instance.dist, relaxed, True, deadline)
    except OutOfTime:
        return out_of_time(instance, reach, start, inc.incumbents, stats)
    if prm.root_cuts and N:
        use = inc.value if start is not None and prm.reduced_cost_fixing else None
        cuts = root_cuts(
            fgraphs,
            r,
            N,
            classes,
            deadline.share(0.15, 5.0).seconds,
            incumbent=use,
            int_rewards=Kr == 1.0,
            cliques=prm.clique_cuts,
        )
        stats.update(cuts.stats())
    solve = _Rounds(instance, prm, classes, deadline, inc, cuts, Kr, weights, gap_units, seed, stats)
    bound = solve.run(reach, start)
    if isinstance(bound, Outcome):
        return bound
    return inc.outcome(bound, stats)


@dataclass
class _Rounds:
    """The relaxed solves: at distance resolution ``K``, repeated at a 1000x finer one while a tour of the
    solver's had to be repaired (at most three solves), keeping the smallest valid bound."""

    instance: Instance
    prm: CpsatParams
    classes: list[list[int]]
    deadline: Deadline
    inc: Incumbent
    cuts: RootCuts | None
    Kr: float
    weights: np.ndarray
    gap_units: float
    seed: int
    stats: dict[str, Any]

    def record(self, sol: Solution, bound_int: float) -> None:
        self.inc.trace.append((self.deadline.elapsed(), bound_int / self.Kr))
        self.inc.repair(self.instance, sol)

    def run(self, reach: list[np.ndarray] | None, start: Solution | None) -> float | Outcome:
        """The bound after the solves, or the outcome when the time ran out before the first one."""
        instance, deadline, inc, cuts = self.instance, self.deadline, self.inc, self.cuts
        stats, Kr = self.stats, self.Kr
        bmax = float(np.max(instance.budgets))
        K = self.prm.distance_resolution / bmax if bmax > 0 else 1.0
        bound = float(instance.rewards.sum())
        attempt = 0
        while True:
            cost, budgets = _scaled(instance, K, relaxed=True)
            try:
                mod = _build(
                    instance, cost, budgets, self.weights, self.prm, self.classes, inc.best, deadline, cuts, Kr
                )
            except OutOfTime:
                if attempt == 0:
                    return out_of_time(instance, reach, start, inc.incumbents, stats)
                break
            if deadline.remaining() < 0.1:
                if attempt == 0:
                    return out_of_time(
                        instance, mod.node_of, start, inc.incumbents, {**stats, "num_arcs": sum(map(len, mod.arcs))}
                    )
                break
            solver, status = _solve(mod, self.prm, deadline.remaining() - 0.05, self.seed, self.gap_units, self.record)
            kind = native_status(
                "cpsat",
                solver.StatusName(status),
                STATUS_MAP,
                lambda mod=mod: f"it built an invalid model: {mod.model.Validate()}",
            )
            if attempt == 0:
                stats.update(
                    cpsat_status=solver.StatusName(status),
                    distance_scale=K,
                    branches=int(solver.NumBranches()),
                    num_arcs=int(sum(len(a) for a in mod.arcs)),
                )
            bound = min(bound, self._bound(solver, mod, kind))
            if cuts is not None and cuts.safe_bound is not None:
                bound = min(bound, math.floor(cuts.safe_bound) if Kr == 1.0 else cuts.safe_bound)
            if cuts is not None:
                bound = cuts.fixing_floor(bound)
            found = solver.StatusName(status) in ("OPTIMAL", "FEASIBLE")
            fixed = inc.repair(instance, _tours(mod, solver.BooleanValue)) if found else 0
            stats["tours_repaired"] = stats.get("tours_repaired", 0) + fixed
            attempt += 1
            if meets(max(inc.value, 0.0), bound) or not fixed or attempt > 2 or deadline.remaining() < 0.2:
                break
            K *= 1000.0
            stats["refined_distance_scale"] = K
        return bound

    def _bound(self, solver: Any, mod: _Model, kind: str) -> float:
        """The solve's bound on the float instance's reward."""
        if kind == UNPROVEN:  # nothing proven yet: the rewards the agents can reach at all
            reach = set().union(*map(set, mod.node_of))
            raw = float(sum(int(self.weights[i]) for i in reach))
        else:
            raw = float(solver.BestObjectiveBound())
        return math.floor(raw + 1e-9) if self.Kr == 1.0 else raw / self.Kr * (1 + _EPS)
