"""``run``: branch-and-price from ``initial``, and its hand-over to the compact MILP (``compact_nodes``)."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Solution, Status, evaluate
from mssbcr.metrics import meets
from mssbcr.params import make_params

from .._skeleton import Incumbent
from .core import _BranchAndPrice
from .params import COMPACT_LONG_NODES, COMPACT_LONG_ROUTE, COMPACT_MIN_NODES, COMPACT_SHARE, BnpParams
from .problem import reach
from .tree import _Tree


def _may_hand_over(reachable: int, longest: int, compact_nodes: int) -> bool:
    """Whether an instance of ``reachable`` nodes whose warm start's longest route has ``longest`` nodes may go
    to the compact MILP (``compact_nodes``; :data:`COMPACT_LONG_NODES`, :data:`COMPACT_LONG_ROUTE`)."""
    if compact_nodes <= 0 or reachable <= 0:
        return False
    return reachable <= compact_nodes or (reachable <= COMPACT_LONG_NODES and longest >= COMPACT_LONG_ROUTE)


def _hand_over(root_converged: bool, nodes_done: int) -> bool:
    """Whether an instance still open after :data:`COMPACT_SHARE` goes to the compact MILP: its root's pricing
    has not converged, or its tree is slow (fewer than :data:`COMPACT_MIN_NODES` nodes solved)."""
    return not root_converged or nodes_done < COMPACT_MIN_NODES


def _compact(
    instance: Instance,
    deadline: Deadline,
    workers: int,
    state: Incumbent,
    bound: float,
    stats: dict[str, Any],
    hand_over: Any,
) -> float:
    """The hand-over: ``hand_over`` (the pipeline's hook that runs the compact MILP for the time left); returns the
    smaller bound (both are certified for the float instance) and keeps the better solution. Without the hook,
    or when it cannot run (cvxpy missing), ``bound`` as it is."""
    at = deadline.elapsed()
    # from its own warm start, not the incumbent (FORMULATION.md, "the hand-over"); the better solution is kept
    out = None if hand_over is None else hand_over(None, workers=workers)
    if out is None:  # the compact model needs cvxpy
        stats["compact"] = "unavailable"
        return bound
    stats.update(
        compact="milp", compact_start=round(at, 3), compact_bound=out.bound, compact_status=Status(out.status).value
    )
    if out.solution is not None:
        ev = evaluate(instance, out.solution)
        if ev.feasible:
            state.take(out.solution, ev.reward)
    if out.bound is not None and math.isfinite(out.bound):
        bound = min(bound, float(out.bound))
        state.trace.append((deadline.elapsed(), bound))
    return bound


def run(
    instance: Instance,
    *,
    time_limit: float | Deadline | None = None,
    seed: int = 0,
    improve: Any = None,
    hand_over: Any = None,
    **params: Any,
) -> Outcome:
    """Branch-and-price from ``initial`` (see the module docstring). ``improve(solution)`` and
    ``hand_over(None, workers=...)`` are the pipeline's hooks (:mod:`solvers.compose.exact`): PyVRP after a root
    that leaves a gap, and the compact MILP; without them both steps are skipped."""
    deadline = Deadline.after(time_limit)
    prm: BnpParams = make_params(BnpParams, "bnp", params)
    N, M = instance.num_nodes, instance.num_agents
    state, start = Incumbent.warm(instance, prm, deadline)
    if prm.cutoff is not None:
        state.cutoff = float(prm.cutoff)
    bp = _BranchAndPrice(instance, prm, deadline, seed)
    root_bound = float(bp.r[reach(bp.types, bp.N)].sum())  # the rewards some type can reach
    stats = bp.stats
    if N == 0 or root_bound == 0.0:
        if state.best is None:
            state.take(Solution.empty(M), 0.0)
        return Outcome(
            state.best,
            Status.OPTIMAL,
            objective=state.value,
            bound=state.value,
            incumbents=state.incumbents,
            stats=stats,
        )
    # initial columns: the warm start's tours and every reachable single node
    for t, ty in enumerate(bp.types):
        routes = [(int(i),) for i in np.flatnonzero(ty.reach)]
        if start is not None:
            routes += [tuple(start.tours[j]) for j in ty.agents if start.tours[j]]
        bp.add_columns(t, routes)
    tree = _Tree(instance, prm, deadline, bp, state, root_bound, improve)
    reachable = int(reach(bp.types, bp.N).sum())
    longest = max((len(t) for t in state.best.tours), default=0) if state.best is not None else 0
    handover = deadline.limited and _may_hand_over(reachable, longest, prm.compact_nodes)
    # no cuts where the compact MILP may take over: their re-convergence would run past its short share
    bp.allow_cuts = not handover
    # branch-and-price alone for a share of the limit (a child deadline) before a hand-over
    tree.run(deadline.share(COMPACT_SHARE) if handover else deadline)
    final = tree.final_bound()
    if handover and not (math.isfinite(state.level) and meets(state.level, final)) and deadline.remaining() > 0.5:
        if _hand_over(bool(stats.get("root_converged", False)), tree.nodes_done):
            final = _compact(instance, deadline, prm.workers, state, final, stats, hand_over)
        else:
            tree.resume(deadline)  # the pricing is tractable and the tree moves: branch-and-price goes on alone
            final = tree.final_bound()
    stats.update(
        {
            "nodes": tree.nodes_done,
            "open_nodes": tree.open_nodes,
            "columns": len(bp.col_type),
            "warm_start": None if start is None else float(evaluate(instance, start).reward),
        }
    )
    if "root_bound" in stats and state.best is not None and stats["root_bound"] > 0:
        stats["root_gap"] = (stats["root_bound"] - state.value) / stats["root_bound"]
    return state.outcome(final, stats)


def warm_up() -> None:
    """Compile the pricing kernels: branch-and-price alone on the tiny warm-up instance (the warm-up of the
    ``bnp`` method, its pipeline's stages included, is :func:`solvers.compose.exact.warm_up_bnp`)."""
    from solvers.routing.warmup import tiny_instance

    from .cuts import _violated

    run(tiny_instance(), time_limit=None, seed=0, warm_start=False)
    _violated(np.zeros((1, 3), dtype=np.int64), np.zeros(1), 0.0)  # the separation (a tiny root separates none)
    _warm_enumeration()


def _warm_enumeration() -> None:
    """Compile the route enumeration (``enumeration_gap``, ``node_enumeration``) on a graph of three vertices (a
    tiny solve never enumerates, and its first call would otherwise compile inside a node's short window) and
    import what its packing runs on."""
    from .._pricing import Graph
    from .._pricing.enumeration import enumerate_routes

    d = np.array([[0.0, 1.0, 1.0, 1.0], [1.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.0, 1.0], [1.0, 1.0, 1.0, 0.0]])
    cc = d[1:, 1:].copy()
    np.fill_diagonal(cc, np.inf)
    c = np.ascontiguousarray
    g = Graph(c(d[0, 1:]), c(cc), c(d[1:, 0]), c(d[1:, 1:]), c(d[1:, 0]), c(d[0, 1:]), np.ones(3))
    enumerate_routes(g, 3.0, 0.0, 1000, 1000, np.zeros(1, np.int64), 8)
    import ortools.sat.python.cp_model  # noqa: F401  (the packing's solvers, imported before the clock starts)

    from .packing import warm_up

    warm_up()
