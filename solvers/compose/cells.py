"""``grip`` at city scale (above :data:`mssbcr.instance.DENSE_LIMIT` locations): GRIP on cells, then ``city``.

GRIP's encoder attends over all nodes and its Stages III-V read a dense matrix, so on a 10,000-site instance it
runs on a decomposition instead (the issue's "GRIP on each subproblem"):

1. **Cells.** The agents are grouped by k-means on their depots (start and end midpoints), ``cell_agents``
   agents per group on average (:func:`partition`). Each site goes to the cell of the agent it is cheapest
   for relative to that agent's budget (``(d(start, i) + d(i, end)) / budget``; a site no agent reaches goes
   nowhere), at most :data:`CELL_NODES` per cell (the cheapest kept; fewer where ``DENSE_LIMIT`` is lower).
   A cell is a small Euclidean instance with a dense matrix of its own: its agents' depots and its sites.
2. **GRIP's core on every cell** (:data:`~solvers.compose.grip.CORE`, one pass, each cell an equal share of
   the time left, with :data:`CELL_DEFAULTS` unless the call says otherwise), the tours mapped back to the
   whole instance's indices: one feasible solution, every agent within its budget. The cells are independent,
   so ``workers`` processes forked from this one solve them side by side (:func:`workers_for`).
3. **``city`` from it** (:mod:`solvers.heuristics.city`): the sites the cells left out are inserted where
   they fit (a site near a cell's border may suit a neighbouring cell's agent), then ``city_iterations``
   ruin-and-recreate iterations (:data:`ONE_PASS_ITERATIONS` per site by default; in search mode, until the
   deadline).

Both are stages of one :class:`~mssbcr.compose.Pipeline`, so every result is checked and the bound is
``city``'s certified knapsack bound. Street-network instances at this size are refused: a cell's dense
matrix would need a shortest-path search from every one of its sites.
"""

from __future__ import annotations

import math
import time
import warnings
from typing import Any

import numpy as np

import mssbcr.instance
from mssbcr import Deadline, Instance, InstanceTooLargeError, InvalidParameterError, Outcome, Solution, Status
from mssbcr.compose import Pipeline, Stage, checked
from mssbcr.registry import MethodSpec
from solvers.grip.options import GripParams

#: A cell keeps at most this many sites (the cheapest for its agents).
CELL_NODES = 2_000

#: A cell of several agents with more sites than this is split in two (:func:`partition`): k-means on the depots
#: balances agents, not sites, and a cell's network pass and rollouts grow faster than its sites.
CELL_SPLIT = 1_200

#: GRIP's settings on a cell unless the call gives its own: the tours are long there (a 10,000-site city has
#: about a hundred sites per tour), so re-optimising after every pruning removal costs 4x the time and, measured
#: on a 3-agent cell of 971 sites (uniform <50,10000> seed 1), collected less (206.2 against 213.8); two kicks
#: of the tours' local search instead of ten (210.9 in 0.9 s against 213.8 in 2.6 s).
CELL_DEFAULTS: dict[str, Any] = {"reoptimize": False, "polish": 2}

#: Search mode at city scale: the cells' share of the limit (``city`` gets the rest).
SEARCH_CELLS_SHARE = 0.5

#: ``city``'s ruin-and-recreate iterations per site in a one pass (``city_iterations=None``): measured on uniform
#: <50,10000> seed 0 (``mssbcr.solve(inst, "grip", city_iterations=k)``, k = 1,000 / 3,000 / 6,000), 0.1 per site
#: (as ``insertion``'s polish) collected 1.023x the dense ``insertion`` in 1.3 s, 0.3 per site 1.041x in 1.6 s, 0.6
#: per site 1.059x in 2.0 s; the cells' answer is worth its time only with a polish that keeps up with it (the
#: default's row beside ``insertion`` with as many iterations: ``python -m benchmarks.city_scale --methods
#: grip,insertion-polish``).
ONE_PASS_ITERATIONS = 0.5

#: Parameters of the call that are the decomposition's, not the core's.
_OWN = ("cell_agents", "city_iterations", "workers", "search", "start", "initial")


def partition(instance: Instance, cell_agents: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """The cells of ``instance``: ``(agents, nodes)`` index arrays, agents grouped by k-means on their depots
    (about ``cell_agents`` each), each reachable site in the cell of the agent it is cheapest for relative to
    the budget (see the module docstring); cells without agents are dropped."""
    M, N = instance.num_agents, instance.num_nodes
    out, back = instance.depot_distances()
    s, e, b = instance.starts, instance.ends, np.asarray(instance.budgets, dtype=np.float64)
    best = np.full(N, np.inf)
    owner = np.full(N, -1, dtype=np.int64)
    for j in range(M):  # one agent's row at a time: M * N floats never live at once
        ratio = (out[s[j]] + back[e[j]]) / b[j] if b[j] > 0 else np.full(N, np.inf)
        better = ratio < best
        best[better], owner[better] = ratio[better], j
    owner[best > 1.0 + 1e-12] = -1  # no agent reaches the site
    labels = _groups(instance, cell_agents, seed)
    pending = [np.flatnonzero(labels == c) for c in range(int(labels.max()) + 1)]
    cells = []
    while pending:
        agents = pending.pop(0)
        if agents.size == 0:
            continue
        nodes = np.flatnonzero(np.isin(owner, agents))
        if nodes.size > CELL_SPLIT and agents.size > 1:  # k-means grouped many agents' sites together: halve
            pending[:0] = _halves(instance, agents, seed)
            continue
        cap = min(CELL_NODES, mssbcr.instance.DENSE_LIMIT - 2 * agents.size)  # a cell has its dense matrix
        if nodes.size > cap:
            nodes = np.sort(nodes[np.argsort(best[nodes], kind="stable")[: max(cap, 0)]])
        cells.append((agents, nodes))
    return cells


def _halves(instance: Instance, agents: np.ndarray, seed: int) -> list[np.ndarray]:
    """``agents`` in two groups: 2-means on their depot midpoints, or halves along x where 2-means leaves one
    group empty (agents on one spot)."""
    from scipy.cluster.vq import kmeans2

    pos = (instance.depots[instance.starts[agents]] + instance.depots[instance.ends[agents]]) / 2.0
    if np.unique(pos, axis=0).shape[0] >= 2:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            _, labels = kmeans2(pos, 2, seed=np.random.default_rng(seed), minit="++")
        if 0 < int(np.count_nonzero(labels)) < agents.size:
            return [agents[labels == 0], agents[labels == 1]]
    order = np.argsort(pos[:, 0], kind="stable")
    return [np.sort(agents[order[: agents.size // 2]]), np.sort(agents[order[agents.size // 2 :]])]


def _groups(instance: Instance, cell_agents: int, seed: int) -> np.ndarray:
    """A group label per agent: k-means (:func:`scipy.cluster.vq.kmeans2`, k-means++ seeded by ``seed``) on the
    midpoints of the agents' start and end depots, ``ceil(M / cell_agents)`` groups."""
    from scipy.cluster.vq import kmeans2

    M = instance.num_agents
    k = math.ceil(M / cell_agents)
    if k <= 1:
        return np.zeros(M, dtype=np.int64)
    pos = (instance.depots[instance.starts] + instance.depots[instance.ends]) / 2.0
    if k >= M or np.unique(pos, axis=0).shape[0] < k:
        return np.arange(M, dtype=np.int64) % k
    with warnings.catch_warnings():  # an empty cluster is dropped by the caller
        warnings.simplefilter("ignore")
        _, labels = kmeans2(pos, k, seed=np.random.default_rng(seed), minit="++")
    return np.asarray(labels, dtype=np.int64)


def cell_instance(instance: Instance, agents: np.ndarray, nodes: np.ndarray, index: int) -> Instance:
    """The cell of ``agents`` and ``nodes``: their depots (renumbered) and sites, Euclidean, with its own
    dense matrix."""
    s, e = instance.starts[agents], instance.ends[agents]
    depots, inverse = np.unique(np.concatenate([s, e]), return_inverse=True)
    return Instance(
        depots=instance.depots[depots],
        nodes=instance.nodes[nodes],
        rewards=instance.rewards[nodes],
        budgets=instance.budgets[agents],
        starts=inverse[: agents.size],
        ends=inverse[agents.size :],
        name=f"{instance.name}/cell{index}",
    )


def _solve_cell(
    instance: Instance, cell: tuple[np.ndarray, np.ndarray], index: int, limit: float | None, seed: int, params: dict
) -> tuple[list[list[int]] | None, dict[str, float]]:
    """GRIP's core on one cell: its tours in the whole instance's indices (``None``: no checked answer) and its
    network and rollout seconds."""
    from solvers.compose.grip import CORE

    agents, nodes = cell
    sub = cell_instance(instance, agents, nodes, index)
    out = CORE.load()(sub, time_limit=limit, seed=seed, **params)
    solution = checked(sub, "grip", out)[0]
    tours = None if solution is None else [[int(nodes[k]) for k in tour] for tour in solution.tours]
    return tours, {key: float(out.stats.get(key) or 0.0) for key in ("network_s", "rollout_s")}


def workers_for(requested: int | None, cells: int, device: str = "cpu") -> int:
    """How many processes solve ``cells`` cells (see ``GripParams.workers``): ``requested``, or the cores this
    process may use; 1 where forking is unsafe or impossible (no ``fork``, a daemon or other worker process
    unless asked, other threads running, the network on a GPU or CUDA started: CUDA does not survive a fork),
    and never more than there are cells."""
    import multiprocessing
    import os
    import sys

    if requested is None:
        if multiprocessing.parent_process() is not None:  # a batch's or a Dask worker: its jobs share the cores
            return 1
        requested = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    safe = (
        "fork" in multiprocessing.get_all_start_methods()
        and not multiprocessing.current_process().daemon  # a daemon may not have children
        and not _busy_threads()  # a lock another thread holds would stay held in the child
        and device == "cpu"
        and not ("torch" in sys.modules and sys.modules["torch"].cuda.is_initialized())
    )
    return max(1, min(requested, cells)) if safe else 1


def _busy_threads() -> bool:
    """Whether threads other than the main one run that are not daemons. Daemon threads are background services
    (a progress bar's monitor, a Jupyter kernel's I/O, a Dask client's event loop) that the forked workers never
    call into: the workers run compiled kernels on their own copy of the data and return through a pipe. A
    non-daemon thread is the caller's own work, which may hold any lock at the moment of the fork."""
    import threading

    main = threading.main_thread()
    return any(t is not main and not t.daemon and t.is_alive() for t in threading.enumerate())


#: What forked workers read (set in the parent just before they fork): the instance, cells, their start order,
#: seed, core parameters, worker count and the deadline's end (``perf_counter`` is one clock in a forked child).
_FORKED: tuple[Any, ...] | None = None


def _forked_cell(k: int) -> tuple[int, list[list[int]] | None, dict[str, float]]:
    """The ``k``-th cell to start, in a forked worker: skipped when the deadline has passed, else an equal share
    of the time left among the cells not yet started (they start in order, ``workers`` at a time)."""
    assert _FORKED is not None
    instance, cells, order, seed, params, workers, end = _FORKED
    i = int(order[k])
    limit = None
    if math.isfinite(end):
        left = end - time.perf_counter()
        if left <= 0:
            return i, None, {}
        limit = max(left / math.ceil((len(cells) - k) / workers), 1e-3)
    return i, *_solve_cell(instance, cells[i], i, limit, seed, params)


def _cells_forked(instance: Instance, cells: list, deadline: Deadline, seed: int, params: dict, workers: int):
    """The cells in ``workers`` forked processes, the largest first (so that no large cell starts last while the
    other workers idle): ``(index, tours, seconds)`` per cell started."""
    import multiprocessing

    from mssbcr._signals import forked_helper

    global _FORKED
    order = np.argsort([-int(n.size) for _, n in cells], kind="stable")
    _FORKED = (instance, cells, order, seed, params, workers, deadline.end)
    pool = multiprocessing.get_context("fork").Pool(workers, initializer=forked_helper)
    done = []
    try:
        results = pool.imap_unordered(_forked_cell, range(len(cells)), chunksize=1)
        for _ in cells:
            # past the deadline (and a grace for the last cells' answers) the cells not back stay empty
            wait = max(deadline.remaining() * 1.1 + 0.5, 0.5) if deadline.limited else None
            try:
                done.append(results.next(timeout=wait))
            except multiprocessing.TimeoutError:
                break
        pool.close()
    finally:
        pool.terminate()  # on Ctrl-C or an error too: no worker outlives the call
        pool.join()
        _FORKED = None
    return sorted((d for d in done if d[2]), key=lambda d: d[0])


def _cells_here(instance: Instance, cells: list, deadline: Deadline, seed: int, params: dict):
    """The cells in this process, each an equal share of the time left: ``(index, tours, seconds)`` per cell
    started."""
    done = []
    for i, cell in enumerate(cells):
        if deadline.limited and deadline.expired():
            break
        limit = deadline.share(1.0 / (len(cells) - i)).limit() if deadline.limited else None
        done.append((i, *_solve_cell(instance, cell, i, limit, seed, params)))
    return done


def run_cells(instance: Instance, *, time_limit: float | Deadline | None, seed: int, **params: Any) -> Outcome:
    """GRIP's core on each cell (see the module docstring), the tours merged: a feasible solution of the whole
    instance. The cells run in ``workers`` forked processes (the same answer as in one: each cell's run depends
    on its cell and the seed only). A cell the deadline leaves no time for keeps empty tours (``city`` fills
    them)."""
    deadline = Deadline.after(time_limit)
    core_params = {**CELL_DEFAULTS, **{k: v for k, v in params.items() if k not in _OWN}}
    p = GripParams.from_kwargs(**params)
    t0 = time.perf_counter()
    cells = partition(instance, p.cell_agents, seed)
    partition_s = time.perf_counter() - t0
    workers = workers_for(p.workers, len(cells), p.device)
    if workers > 1:
        done = _cells_forked(instance, cells, deadline, seed, core_params, workers)
    else:
        done = _cells_here(instance, cells, deadline, seed, core_params)
    tours: list[list[int]] = [[] for _ in range(instance.num_agents)]
    totals = {"network_s": 0.0, "rollout_s": 0.0}
    for i, cell_tours, seconds in done:
        for a, tour in zip(cells[i][0], cell_tours or (), strict=cell_tours is not None):
            tours[int(a)] = tour
        for key in totals:
            totals[key] += seconds.get(key, 0.0)
    solution = Solution(tours)
    reward = float(instance.rewards[[i for t in tours for i in t]].sum())
    sizes = [int(n.size) for _, n in cells]
    return Outcome(
        solution,
        Status.FEASIBLE,
        objective=reward,
        incumbents=[(deadline.elapsed(), reward)],
        stats={
            "cells": len(cells),
            "cells_solved": len(done),
            "workers": workers,
            "cell_sites_max": max(sizes, default=0),
            "cell_sites_mean": round(float(np.mean(sizes)), 1) if sizes else 0.0,
            "partition_s": round(partition_s, 6),
            **{k: round(v, 6) for k, v in totals.items()},
            "cells_s": round(deadline.elapsed(), 6),
        },
    )


#: The cells stage's method (not registered: a stage of ``grip`` at city scale).
CELLS = MethodSpec(
    name="grip-cells",
    target="solvers.compose.cells:run_cells",
    requires=("torch",),
    extra="grip",
    scalable=True,
    description="GRIP's core on each cell of a city-scale instance, the tours merged",
)


def declared(instance: Instance, p: GripParams, params: dict[str, Any]) -> Pipeline:
    """``grip`` at city scale with parameters ``p`` (the call's ``params``): the cells, then ``city`` from their
    answer."""
    if instance.network is not None:
        raise InstanceTooLargeError(
            f"method 'grip' at city scale needs coordinates: {instance.name} is a street network with "
            f"{instance.num_locations:,} locations (a cell's matrix would need a shortest-path search from every "
            "site); use 'insertion' or 'city'"
        )
    if params.get("refine_top"):  # search mode's own default is not the caller's choice
        raise InvalidParameterError(
            f"refine_top must be 0 above DENSE_LIMIT (refine needs the dense matrix; city refines the cells' "
            f"answer instead), got {params['refine_top']!r}"
        )
    if p.search:
        first = Stage(CELLS, share=SEARCH_CELLS_SHARE, main=True) if p.start == "grip" else Stage("insertion")
        iterations = p.city_iterations
    else:
        first = Stage(CELLS, main=True)
        iterations = int(instance.num_nodes * ONE_PASS_ITERATIONS) if p.city_iterations is None else p.city_iterations
    city = Stage("city", params={} if iterations is None else {"iterations": iterations})
    return Pipeline("grip", (first, city))


def flat_stats(nested: dict[str, Any]) -> dict[str, Any]:
    """GRIP's statistics at city scale: the cells' (or the start's), and ``city``'s prefixed ``city_``."""
    stages = nested.get("pipeline", {}).get("stages", [])
    first = stages[0]["stage"] if stages else "grip-cells"
    start = nested.get(first) if isinstance(nested.get(first), dict) else {}
    city = nested.get("city")
    stats: dict[str, Any] = {"scale": "cells" if first == "grip-cells" else first, **start}
    stats["start_reward"] = stages[0]["reward"] if stages else None
    if isinstance(city, dict):
        stats.update({f"city_{k}": v for k, v in city.items()})
    else:
        stats["city_skipped"] = city
    return stats
