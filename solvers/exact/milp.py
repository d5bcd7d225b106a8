"""Exact backend ``milp``: a compact single-commodity *length-flow* MILP (cvxpy model, HiGHS solver).

Formulation (written out in ``FORMULATION.md``): per agent ``k`` and arc ``a = (u, v)`` of its reduced graph
(vertex 0 = its depot with start and end merged), a binary ``x_ka``; per node a binary ``y_ki``; per agent a
binary ``z_k`` (agent used); a continuous ``f_ka`` = length travelled when leaving ``u`` along ``a``.
Degrees: ``out(v) = in(v) = y_kv``, ``out(0) = in(0) = z_k``; flow conservation ``out_f(v) - in_f(v) =
sum_out c x`` at nodes and ``f_k(0,v) = c x`` at the depot; bounds ``(head_u + c_uv) x <= f <= (B - tail_v)
x``; each node served at most once; ``y_kv <= z_k``; interchangeable agents ordered by reward, or (default)
each class of interchangeable agents aggregated into one graph with ``z_k <= |class|`` routes. The flow
increases strictly along a tour, so it eliminates subtours (zero-length arcs get ``+eps`` in the flow, with
the budget raised to match: still a relaxation) and its LP is much stronger than MTZ's big-M.

Why cvxpy *and* highspy: cvxpy builds the model from sparse matrices (readable, vectorised). Its HIGHS
interface does not expose a user warm start, callbacks or the MIP dual bound, so the standard-form data is
taken from ``problem.get_problem_data(cvxpy.HIGHS)`` and passed to a ``highspy.Highs`` object directly,
which then gets ``setSolution`` (warm start), ``cbMipImprovingSolution`` (anytime incumbents with times),
``time_limit``, ``mip_rel_gap``/``mip_abs_gap``, ``threads`` and reads ``mip_dual_bound``.

Floats: the **relaxed** model uses the float distances with budgets ``b + FEASIBILITY_TOL max(1, b)``, so
every float-feasible solution is feasible in it and HiGHS's dual bound is a valid bound (up to HiGHS's own
feasibility tolerances, 1e-7 on rows; integer rewards: the bound is floored). Its solution is rounded,
re-measured by :func:`mssbcr.evaluate`, and a tour that HiGHS's tolerances let slip over the budget is
re-ordered or trimmed. Only if that lost value is the model solved again with HiGHS's primal and
integrality tolerances at 1e-10, warm-started from the best solution. Status OPTIMAL iff value and bound
meet within :data:`mssbcr.metrics.OPTIMALITY_TOL`. Incumbents: from HiGHS's improving-solution callback
(times and float rewards after the finish).

Lengths and non-integer rewards are scaled by powers of two (exact in floats) so that HiGHS sees budgets and
rewards of order 1; bounds are scaled back. Time: one deadline through graphs, root cuts and cut rows (added in
one ``addRows``); cvxpy's canonicalisation and HiGHS's root LP cannot be interrupted, so they are not started
when the model's size says they would overrun (:data:`SECONDS_PER_ARC`, :data:`HIGHS_SECONDS_PER_ARC`); the
warm start is returned instead. HiGHS runs in a worker thread: Ctrl-C interrupts it and raises
``KeyboardInterrupt``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Solution, Status
from mssbcr.metrics import OPTIMALITY_TOL, meets
from mssbcr.params import check_bool, make_params
from mssbcr.solution import budget_limit

from ._common import AgentGraph, OutOfTime, agent_graphs, all_integer, reachable, symmetry_classes
from ._cuts import CutParams, RootCuts, restrict, root_cuts
from ._milp_model import _Model, build, tours, vector
from ._skeleton import FAILED, INFEASIBLE, Incumbent, native_status, new_highs, out_of_time, run_highs

#: cvxpy's canonicalisation time (SciPy backend) per predicted arc, ``(reachable nodes + 1)^2`` per graph: measured
#: 3e-5 s per actual arc on uniform <10,200> (1e5 arcs, a loaded 2-core machine); the prediction counts ~1.4x more
SECONDS_PER_ARC = 3e-5
#: HiGHS's MIP root LP checks neither its time limit nor the interrupt callbacks; it took 8 s for the 1e5 arcs of
#: uniform <10,200> (loaded 2-core machine), so a model is only handed to HiGHS with this much time per arc left
HIGHS_SECONDS_PER_ARC = 8e-5


@dataclass(frozen=True)
class MilpParams(CutParams):
    """:class:`~solvers.exact._cuts.CutParams` (``workers`` = HiGHS ``threads``) plus

    - ``presolve``: HiGHS presolve on/off; ``None`` (default): on only when more than 20 s are left (its
      presolve of these models removes little and cannot be interrupted).
    - ``aggregate``: model each class of interchangeable agents (same depots and budget) as *one* two-index
      graph with up to ``|class|`` routes out of its depot, instead of one copy per agent (no symmetry left
      to break; TOP instances become a single graph). Off: one graph per agent, classes ordered by reward
      (so ``symmetry_breaking`` only matters with ``aggregate=False``).
    """

    presolve: bool | None = None
    aggregate: bool = True

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.presolve is not None:
            check_bool("presolve", self.presolve)
        check_bool("aggregate", self.aggregate)


def _groups(instance: Instance, params: MilpParams) -> tuple[list[list[int]], list[list[int]]]:
    """``(groups, classes)``: the agents each graph of the model stands for, and the classes of
    interchangeable *graphs* whose rewards get ordered (none when the classes are aggregated)."""
    classes = symmetry_classes(instance) if params.symmetry_breaking or params.aggregate else []
    if not params.aggregate:
        return [[k] for k in range(instance.num_agents)], classes if params.symmetry_breaking else []
    in_class = {k for g in classes for k in g}
    groups = classes + [[k] for k in range(instance.num_agents) if k not in in_class]
    return sorted(groups), []


def _graphs(
    instance: Instance,
    dist: np.ndarray,
    budgets: list[float],
    params: MilpParams,
    groups: list[list[int]],
    deadline: Deadline,
) -> list[AgentGraph]:
    """One reduced graph per group (its agents share depots and budget, hence the graph). ``dist`` is the
    instance's matrix times a power of two (:func:`_pow2`), so it is Euclidean exactly when the instance is."""
    graphs = agent_graphs(instance, dist, budgets, params.preprocess, deadline, metric=instance.distances is None)
    return [graphs[g[0]] for g in groups]


def _pow2(x: float) -> float:
    """A power of two ``s`` with ``s * x`` in ``[0.5, 1)`` (1 when ``x`` is 0 or not finite): multiplying by it
    is exact in floats, so every comparison of sums the checker makes is unchanged by it."""
    if not (x > 0 and math.isfinite(x)):
        return 1.0
    return math.ldexp(1.0, -math.frexp(x)[1])


def _no_solve(
    instance: Instance,
    reach,
    start,
    incumbents,
    cuts: RootCuts | None,
    Rs: float,
    int_rewards: bool,
    stats: dict[str, Any],
) -> Outcome:
    """The outcome when the model was built but the time left cannot hold a HiGHS run: the warm start with
    the reachable-rewards bound, tightened by the root LP's bound when the cut loop computed one."""
    out = out_of_time(instance, reach, start, incumbents, stats)
    if cuts is None or cuts.safe_bound is None or out.bound is None:
        return out
    lp = cuts.safe_bound / Rs
    lp = math.floor(lp + 1e-6) if int_rewards else lp
    lp = cuts.fixing_floor(lp, Rs)
    value = out.objective if out.objective is not None else 0.0
    bound = max(min(out.bound, lp), value)
    status = out.status
    if out.solution is not None and meets(value, bound):
        status = Status.OPTIMAL
    return Outcome(
        out.solution, status, objective=out.objective, bound=bound, incumbents=out.incumbents, stats=out.stats
    )


def _fits(arcs: float, deadline: Deadline, optimistic: bool = False) -> bool:
    """Whether cvxpy can canonicalise a model of ``arcs`` arcs in the time left. ``get_problem_data`` cannot
    be interrupted, so it is not started when ``arcs * SECONDS_PER_ARC`` would overrun the limit (the call
    then returns the warm start); ``optimistic`` assumes a machine 8x faster (a first, cheap test on the
    predicted size ``sum (reachable nodes + 1)^2``, before any graph is built)."""
    rem = deadline.remaining()
    if not math.isfinite(rem):
        return True
    return arcs * SECONDS_PER_ARC / (8.0 if optimistic else 1.0) <= 0.8 * rem


def _build(
    instance: Instance,
    budgets: list[float],
    params: MilpParams,
    groups: list[list[int]],
    classes: list[list[int]],
    deadline: Deadline,
    cuts: RootCuts | None = None,
    dist: np.ndarray | None = None,
    rewards: np.ndarray | None = None,
) -> _Model | None:
    """The cvxpy model on the groups' reduced graphs, in standard form (:func:`._milp_model.build`); ``dist``,
    ``budgets`` and ``rewards`` in the model's (scaled) units."""
    dist = instance.dist if dist is None else dist
    rewards = instance.rewards if rewards is None else rewards
    graphs = restrict(_graphs(instance, dist, budgets, params, groups, deadline), cuts)
    return build(instance, graphs, groups, classes, deadline, rewards)


def _highs_lp(mod: _Model) -> Any:
    """The cvxpy standard-form data of ``mod`` as a ``highspy.HighsLp`` (integer columns at least 0, binary ones at
    most 1)."""
    import highspy

    data = mod.data
    A = data["A"].tocsc()
    b = data["b"]
    n_eq = data["dims"].zero
    inf = highspy.kHighsInf
    lower = np.concatenate([b[:n_eq], np.full(A.shape[0] - n_eq, -inf)])
    lp = highspy.HighsLp()
    lp.num_col_ = A.shape[1]
    lp.num_row_ = A.shape[0]
    lp.col_cost_ = data["c"]
    lb = data["lower_bounds"]
    ub = data["upper_bounds"]
    lo = np.full(lp.num_col_, -inf) if lb is None else np.asarray(lb, dtype=float).copy()
    hi = np.full(lp.num_col_, inf) if ub is None else np.asarray(ub, dtype=float).copy()
    lo[mod.is_int] = np.maximum(lo[mod.is_int], 0.0)
    hi[mod.is_bool] = np.minimum(hi[mod.is_bool], 1.0)
    lp.col_lower_ = lo
    lp.col_upper_ = hi
    lp.row_lower_ = lower
    lp.row_upper_ = b
    lp.a_matrix_.format_ = highspy.MatrixFormat.kColwise
    lp.a_matrix_.start_ = A.indptr
    lp.a_matrix_.index_ = A.indices
    lp.a_matrix_.value_ = A.data
    kinds = highspy.HighsVarType
    lp.integrality_ = [kinds.kInteger if v else kinds.kContinuous for v in mod.is_int]
    return lp


def _add_cut_rows(h: Any, mod: _Model) -> None:
    """All of ``mod``'s cut rows in one ``addRows`` call (one row at a time costs seconds on large models)."""
    import highspy
    import scipy.sparse as sp

    lo_rows = np.concatenate([lo_ for lo_, _ in mod.cut_blocks])
    rows = sp.vstack([m for _, m in mod.cut_blocks], format="csr")
    rows.sort_indices()
    h.addRows(
        len(lo_rows),
        lo_rows.astype(np.float64),
        np.full(len(lo_rows), highspy.kHighsInf),
        rows.nnz,
        rows.indptr[:-1].astype(np.int32),
        rows.indices.astype(np.int32),
        rows.data.astype(np.float64),
    )


def _highs(
    mod: _Model,
    params: MilpParams,
    seconds: float,
    seed: int,
    int_rewards: bool,
    hint: np.ndarray | None,
    on_solution,
    tight: bool = False,
) -> Any:
    """HiGHS run on ``mod`` for ``seconds`` (warm-started from ``hint``, incumbents to ``on_solution``; ``tight``:
    feasibility tolerances 1e-10); returns the ``highspy.Highs`` object after the run."""
    import highspy

    h = new_highs(verbose=bool(params.log))
    h.setOptionValue("output_flag", bool(params.log))
    h.passModel(_highs_lp(mod))
    if mod.cut_blocks:
        _add_cut_rows(h, mod)
    h.setOptionValue("time_limit", max(float(seconds), 0.01))
    h.setOptionValue("threads", int(params.workers))
    h.setOptionValue("random_seed", int(seed) % (2**31 - 1))
    h.setOptionValue("mip_rel_gap", 0.0 if int_rewards else 0.25 * OPTIMALITY_TOL)
    h.setOptionValue("mip_abs_gap", 1.0 - 1e-6 if int_rewards else 0.25 * OPTIMALITY_TOL)
    presolve = params.presolve if params.presolve is not None else seconds > 20
    h.setOptionValue("presolve", "on" if presolve else "off")
    if tight:
        for name in ("primal_feasibility_tolerance", "mip_feasibility_tolerance"):
            h.setOptionValue(name, 1e-10)
    if hint is not None:
        s = highspy.HighsSolution()
        s.col_value = list(hint)
        s.value_valid = True
        h.setSolution(s)

    def cb(e) -> None:
        on_solution(np.asarray(e.data_out.mip_solution), float(e.data_out.mip_dual_bound))

    h.cbMipImprovingSolution.subscribe(cb)
    run_highs(h, seconds)
    return h


#: HiGHS's model statuses (``HighsModelStatus`` member names) as the exact skeleton reads them; any other: it ran.
STATUS_MAP = {
    "kModelError": FAILED,
    "kSolveError": FAILED,
    "kLoadError": FAILED,
    "kPresolveError": FAILED,
    "kPostsolveError": FAILED,
    "kInfeasible": INFEASIBLE,
}
#: The statuses after which a tight retry's dual bound is read.
_BOUND_READ = ("kOptimal", "kTimeLimit", "kInterrupt", "kHighsInterrupt")


def run(instance: Instance, *, time_limit: float | None = None, seed: int = 0, **params: Any) -> Outcome:
    """Solve with the length-flow MILP; see the module docstring for the model and the float scheme."""
    import highspy  # noqa: F401  (imported before the clock starts, as always)

    deadline = Deadline.after(time_limit)
    prm: MilpParams = make_params(MilpParams, "milp", params)
    M = instance.num_agents
    int_rewards = all_integer(instance.rewards)
    classes = symmetry_classes(instance) if prm.symmetry_breaking else []
    groups, graph_classes = _groups(instance, prm)
    inc, start = Incumbent.warm(instance, prm, deadline, classes)
    first = inc.value
    sc = _Scaled.of(instance, int_rewards)
    cut_stats: dict[str, Any] = {"length_scale": sc.Ls, "reward_scale": sc.Rs}
    ready = _prepare(instance, prm, deadline, groups, graph_classes, sc, inc, start, int_rewards, cut_stats)
    if isinstance(ready, Outcome):
        return ready
    mod, cuts, reach = ready
    if mod is None:  # no arc left: nothing can be served, or nothing can beat the warm start (fixing)
        best = start if start is not None else Solution.empty(M)
        value = max(first, 0.0)
        return Outcome(best, Status.OPTIMAL, objective=value, bound=value, stats={"num_arcs": 0, **cut_stats})

    def offer(col: np.ndarray, bound: float | None) -> int:
        at = -bound / sc.Rs if bound is not None and math.isfinite(bound) else None
        return inc.repair(instance, tours(mod, col, M), at)

    hint = _hint(mod, instance, start)
    if deadline.remaining() < max(0.1, HIGHS_SECONDS_PER_ARC * len(mod.arc_u)):
        # HiGHS's root LP ignores interrupts and its own time limit: not started when it would overrun
        return _no_solve(
            instance, reach, start, inc.incumbents, cuts, sc.Rs, int_rewards, {**cut_stats, "num_arcs": len(mod.arc_u)}
        )
    h = _highs(mod, prm, deadline.remaining() - 0.05, seed, int_rewards, hint, offer)
    ms = h.getModelStatus()
    info = h.getInfo()
    stats: dict[str, Any] = {
        "highs_status": h.modelStatusToString(ms),
        "num_arcs": len(mod.arc_u),
        "warm_start": None if start is None else float(first),
        "nodes": int(info.mip_node_count),
        "graphs": len(groups),
        **cut_stats,
    }
    native_status("milp", ms.name, STATUS_MAP, lambda: f"HiGHS status {h.modelStatusToString(ms)}")
    bound = _bound(float(info.mip_dual_bound), float(instance.rewards.sum()), sc.Rs, cuts, int_rewards)
    fixed = 0
    sol_info = h.getSolution()
    if sol_info.value_valid:
        fixed = offer(np.asarray(sol_info.col_value), None)
    stats["tours_repaired"] = fixed
    if inc.found and not meets(inc.value, bound) and fixed and deadline.remaining() > 0.2:
        # HiGHS's tolerances let a tour slip over its budget: solve again with tolerances 1e4 times tighter
        stats["tolerance_retry"] = True
        h2 = _highs(
            mod, prm, deadline.remaining() - 0.05, seed, int_rewards, _hint(mod, instance, inc.best), offer, tight=True
        )
        if h2.getModelStatus().name in _BOUND_READ:
            b2 = -float(h2.getInfo().mip_dual_bound) / sc.Rs
            if math.isfinite(b2):
                bound = min(bound, math.floor(b2 + 1e-6) if int_rewards else b2)
        s2 = h2.getSolution()
        if s2.value_valid:
            offer(np.asarray(s2.col_value), None)
    if cuts is not None:
        bound = cuts.fixing_floor(bound, sc.Rs)
    return inc.outcome(bound, stats)


@dataclass(frozen=True)
class _Scaled:
    """Lengths and (non-integer) rewards scaled by powers of two so that budgets and rewards are O(1) for
    HiGHS: exact in floats, so the scaled model is the same model; bounds are divided back (also exact)."""

    Ls: float
    Rs: float
    dist: np.ndarray
    budgets: list[float]
    rewards: np.ndarray

    @classmethod
    def of(cls, instance: Instance, int_rewards: bool) -> _Scaled:
        r = instance.rewards
        relaxed = [budget_limit(float(b)) for b in instance.budgets]
        Ls = _pow2(max(relaxed, default=0.0))
        Rs = 1.0 if int_rewards else _pow2(float(np.max(r, initial=0.0)))
        dist = instance.dist * Ls if Ls != 1.0 else instance.dist
        return cls(Ls, Rs, dist, [b * Ls for b in relaxed], r * Rs if Rs != 1.0 else r)


def _prepare(
    instance: Instance,
    prm: MilpParams,
    deadline: Deadline,
    groups: list[list[int]],
    graph_classes: list[list[int]],
    sc: _Scaled,
    inc: Incumbent,
    start: Solution | None,
    int_rewards: bool,
    cut_stats: dict[str, Any],
) -> tuple[_Model | None, RootCuts | None, list[np.ndarray]] | Outcome:
    """The model with its root cuts, ``(model or None when no arc is left, cuts, reachable nodes per graph)``,
    or the outcome when the time limit cannot hold building it (``cut_stats`` gets the cuts' statistics)."""
    cuts = None
    reach = None
    too_large = {**cut_stats, "model_too_large": True}
    try:
        reach_all = reachable(instance, sc.dist, sc.budgets, instance.distances is None, deadline)
        reach = [reach_all[g[0]] for g in groups]
        if not _fits(sum(float(len(n) + 1) ** 2 for n in reach), deadline, optimistic=True):
            return out_of_time(instance, reach, start, inc.incumbents, too_large)
        graphs0 = _graphs(instance, sc.dist, sc.budgets, prm, groups, deadline)
        if not _fits(sum(len(g.arcs) for g in graphs0), deadline):  # cvxpy could not build it in the time left
            return out_of_time(instance, reach, start, inc.incumbents, too_large)
        if prm.root_cuts and instance.num_nodes:
            use = inc.value * sc.Rs if start is not None and prm.reduced_cost_fixing else None
            cuts = root_cuts(
                graphs0,
                sc.rewards,
                instance.num_nodes,
                graph_classes,
                deadline.share(0.15, 5.0).seconds,
                incumbent=use,
                int_rewards=int_rewards,
                caps=[len(g) for g in groups],
                cliques=prm.clique_cuts,
            )
            cut_stats.update(cuts.stats(sc.Rs))
        arcs_left = sum(len(g.arcs) for g in graphs0) - (0 if cuts is None else len(cuts.fixed_arcs))
        del graphs0
        if not _fits(arcs_left, deadline):
            return out_of_time(instance, reach, start, inc.incumbents, {**cut_stats, "model_too_large": True})
        mod = _build(instance, sc.budgets, prm, groups, graph_classes, deadline, cuts, sc.dist, sc.rewards)
        if mod is not None and cuts is not None:
            mod.add_cuts(cuts, deadline)
    except OutOfTime:
        return out_of_time(instance, reach, start, inc.incumbents, cut_stats)
    return mod, cuts, reach


def _hint(mod: _Model, instance: Instance, sol: Solution | None) -> np.ndarray | None:
    """``sol`` as a start vector of the model, or None (no solution; or it uses an arc that reduced-cost fixing
    removed: a tie with the LP)."""
    if sol is None:
        return None
    try:
        return vector(mod, instance, sol)
    except KeyError:
        return None


def _bound(dual: float, total: float, Rs: float, cuts: RootCuts | None, int_rewards: bool) -> float:
    """The bound on the float instance's reward from HiGHS's dual bound (of the minimisation of -reward, in the
    model's reward units), capped by the root LP and by the total reward."""
    bound = -dual / Rs if math.isfinite(dual) else total
    if cuts is not None and cuts.safe_bound is not None:
        bound = min(bound, cuts.safe_bound / Rs)
    if int_rewards:
        bound = math.floor(bound + 1e-6)
    return min(bound, total)
