"""OR-Tools routing reference: a prize-collecting multi-depot VRP with one vehicle per agent.

Model
-----
- One vehicle per agent, with its own start and end depot (``RoutingIndexManager(L, M, starts, ends)``).
- Integer distances ``ceil(d * scale)`` registered once with ``RegisterTransitMatrix`` (a Python transit
  callback is several times slower), used both as the arc cost and as a ``"distance"`` dimension whose
  per-vehicle capacity is ``floor(budget * scale)`` (see :mod:`solvers.references._scaling`: rounding
  distances up and budgets down makes every integer-feasible route float-feasible).
- Every node is a disjunction whose penalty is its reward scaled so that the largest reward is worth
  ``prize_weight`` times the longest arc (:func:`~solvers.references._scaling.prize_scale`): the objective
  (length + dropped prizes) is essentially "maximise reward", with the route length as a tie-breaker.
- On Euclidean instances (metric; rounding up keeps the triangle inequality), nodes that no agent can
  reach and return from within its budget are left out of the model, and every node only allows the
  vehicles that can reach it (the others are removed from its ``VehicleVar``). Depots that are no
  vehicle's start or end are left out too (OR-Tools would treat them as nodes to visit).
- Idle agents: OR-Tools still counts an unused vehicle's ``start -> end`` arc, which would make an agent
  with ``start != end`` and ``d(start, end) > budget`` infeasible (and cost a real ``d(start, end)`` where
  the problem counts 0). Each such agent therefore ends at its own *virtual end* location, a copy of its
  end depot whose column is ``d(., end)`` except ``d(start, virtual end) = 0``: the empty route costs 0,
  every non-empty route costs exactly its true length. Unused vehicles are returned as empty tours.
- Search: ``first_solution`` strategy then guided local search until the time limit. By default the first
  solution depends on the size (measured on one uniform instance each, so a hint rather than a study):
  up to :data:`ALL_UNPERFORMED_MAX_NODES` nodes ``ALL_UNPERFORMED`` (every node dropped; GLS then inserts)
  - at ⟨5,50⟩ and ⟨5,200⟩ with 2 s it ends 5-10% above ``PATH_CHEAPEST_ARC`` and 13-18% above the
  cheapest-insertion starts, which commit to long routes GLS struggles to undo under the budget dimension;
  above it ``PATH_CHEAPEST_ARC`` - at ⟨10,500⟩ with 5 s, 110 against 65 for ``ALL_UNPERFORMED`` (GLS
  inserts too slowly) and 93 for the cheapest-insertion starts. ``time_limit=None`` means 1 s per 100
  nodes (at least 1 s). The model building time is subtracted from the time limit.

The returned tours are re-measured on the float matrix and repaired (node dropping) should one still break
its budget, so the solution is always feasible. OR-Tools' search has no random seed; ``seed`` is accepted
for the common interface. With a ``solution_limit`` (instead of a time limit) a run is reproducible.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Solution, Status, evaluate
from mssbcr.params import INT64_MAX, check_choice, check_int, check_positive, make_params

from ._scaling import checker_reward, integer_model, prize_scale, repair_tours, scaled_prizes

_FIRST_SOLUTION = (
    "PATH_CHEAPEST_ARC",
    "PARALLEL_CHEAPEST_INSERTION",
    "LOCAL_CHEAPEST_INSERTION",
    "SEQUENTIAL_CHEAPEST_INSERTION",
    "BEST_INSERTION",
    "SAVINGS",
    "ALL_UNPERFORMED",
    "AUTOMATIC",
)
_METAHEURISTICS = ("GUIDED_LOCAL_SEARCH", "SIMULATED_ANNEALING", "TABU_SEARCH", "GREEDY_DESCENT", "AUTOMATIC")

#: OR-Tools' RoutingSearchStatus codes (routing_enums.proto), by number.
STATUS_NAMES = {
    0: "ROUTING_NOT_SOLVED",
    1: "ROUTING_SUCCESS",
    2: "ROUTING_PARTIAL_SUCCESS_LOCAL_OPTIMUM_NOT_REACHED",
    3: "ROUTING_FAIL",
    4: "ROUTING_FAIL_TIMEOUT",
    5: "ROUTING_INVALID",
    6: "ROUTING_INFEASIBLE",
    7: "ROUTING_OPTIMAL",
}


#: Largest N for which the default first solution is ALL_UNPERFORMED (PATH_CHEAPEST_ARC above).
ALL_UNPERFORMED_MAX_NODES = 250

#: Default search time when ``time_limit`` is None: seconds per node (1 s per 100 nodes), at least 1 s.
SECONDS_PER_NODE = 0.01


@dataclass(frozen=True)
class OrtoolsParams:
    """Parameters of the OR-Tools backend.

    - ``prize_weight``: how many longest arcs the largest reward is worth in the objective (> 0). Large
      values make the objective pure reward; the default 100 keeps the length as a tie-breaker.
    - ``first_solution``: an OR-Tools ``FirstSolutionStrategy`` name; ``None`` picks by size (see the module
      docstring).
    - ``metaheuristic``: an OR-Tools ``LocalSearchMetaheuristic`` name.
    - ``solution_limit``: stop after this many solutions (``None``: no limit); makes a run reproducible.
    """

    prize_weight: float = 100.0
    first_solution: str | None = None
    metaheuristic: str = "GUIDED_LOCAL_SEARCH"
    solution_limit: int | None = None

    def __post_init__(self) -> None:
        check_positive("prize_weight", self.prize_weight)
        if self.first_solution is not None:
            check_choice("first_solution", self.first_solution, _FIRST_SOLUTION)
        check_choice("metaheuristic", self.metaheuristic, _METAHEURISTICS)
        check_int("solution_limit", self.solution_limit, 1, INT64_MAX, none=True)


def run(instance: Instance, *, time_limit: float | None, seed: int, **params: Any) -> Outcome:
    """Solve ``instance`` with OR-Tools routing (see the module docstring)."""
    clock = Deadline.after(time_limit)
    t0 = clock.start
    p = make_params(OrtoolsParams, "ortools", params)
    from ortools.constraint_solver import pywrapcp, routing_enums_pb2

    M, N = instance.num_agents, instance.num_nodes
    # allowed: the nodes each agent can reach and return from within its (integer) budget
    scale, idist, budgets, allowed = integer_model(instance)
    kept = np.flatnonzero(allowed.any(axis=0))
    mat, model_start, model_end, U = _model_matrix(instance, idist, kept)
    prizes = scaled_prizes(instance.rewards, prize_scale(instance.rewards, mat, p.prize_weight))
    manager, routing = _routing_model(pywrapcp, mat, model_start, model_end, U, kept, allowed, budgets, prizes)

    incumbents: list[tuple[float, float]] = []
    best_cost = [math.inf]
    best_seen: list = [-math.inf, None]  # highest reward of a solution met so far, and its tours

    def read_tours(value) -> list[list[int]]:
        """The tours (node indices) of the solution whose ``value(NextVar)`` is given."""
        tours: list[list[int]] = [[] for _ in range(M)]
        for v in range(M):
            idx = value(routing.NextVar(routing.Start(v)))
            while not routing.IsEnd(idx):
                tours[v].append(int(kept[manager.IndexToNode(idx) - U]))
                idx = value(routing.NextVar(idx))
        return tours

    def on_solution() -> None:
        # an incumbent: a solution that lowers OR-Tools' cost (length + dropped prizes) and collects more
        # reward than any before it (a lower cost can collect less; the highest-reward one is kept)
        cost = routing.CostVar().Value()
        if cost < best_cost[0]:
            best_cost[0] = cost
            tours = read_tours(lambda var: var.Value())
            got = checker_reward(instance, tours)
            if got > best_seen[0]:
                best_seen[:] = [got, tours]
                incumbents.append((time.perf_counter() - t0, got))

    routing.AddAtSolutionCallback(on_solution)

    first = p.first_solution
    if first is None:
        first = "ALL_UNPERFORMED" if N <= ALL_UNPERFORMED_MAX_NODES else "PATH_CHEAPEST_ARC"
    if not clock.limited:
        clock = Deadline(max(1.0, SECONDS_PER_NODE * N), t0)
    build_s = time.perf_counter() - t0
    search_s = max(clock.working().remaining(), 0.01)
    search = _search_parameters(pywrapcp, routing_enums_pb2, first, p, search_s)

    assignment = routing.SolveWithParameters(search)
    status_name = STATUS_NAMES.get(int(routing.status()), f"UNKNOWN_{int(routing.status())}")

    tours: list[list[int]] = [[] for _ in range(M)] if assignment is None else read_tours(assignment.Value)
    chosen = "ortools best"
    if best_seen[1] is not None and best_seen[0] > checker_reward(instance, tours):
        tours, chosen = best_seen[1], "higher-reward incumbent"  # OR-Tools' best by cost collects less
    tours, dropped = repair_tours(instance, tours)
    solution = Solution(tours)
    ev = evaluate(instance, solution)
    if not incumbents or ev.reward > incumbents[-1][1]:
        incumbents.append((time.perf_counter() - t0, ev.reward))
    stats = {
        "ortools_status": status_name,
        "first_solution": first,
        "improvements": len(incumbents),  # solutions that raised the reward (see on_solution)
        "objective": None if assignment is None else int(assignment.ObjectiveValue()),
        "total_prize": int(prizes[kept].sum()),
        "scale": scale,
        "model_nodes": int(kept.size),
        "build_s": round(build_s, 6),
        "search_s": round(search_s, 6),
        "repair_dropped": dropped,
        "chosen": chosen,
    }
    return Outcome(solution=solution, status=Status.FEASIBLE, objective=ev.reward, incumbents=incumbents, stats=stats)


def _routing_model(
    pywrapcp: Any,
    mat: np.ndarray,
    model_start: list[int],
    model_end: list[int],
    U: int,
    kept: np.ndarray,
    allowed: np.ndarray,
    budgets: np.ndarray,
    prizes: np.ndarray,
) -> tuple[Any, Any]:
    """``(index manager, routing model)``: the matrix as arc costs, each vehicle's budget as a capacity of the
    distance dimension, each kept node optional at its prize, and kept off the vehicles that cannot reach it."""
    M = len(model_start)
    manager = pywrapcp.RoutingIndexManager(len(mat), M, model_start, model_end)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(mat.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    routing.AddDimensionWithVehicleCapacity(transit, 0, [int(b) for b in budgets], True, "distance")
    for k, i in enumerate(kept):
        idx = manager.NodeToIndex(U + k)
        routing.AddDisjunction([idx], int(prizes[i]))
        forbidden = np.flatnonzero(~allowed[:, i])
        if forbidden.size:
            # SetAllowedVehiclesForIndex's absl::Span argument is not wrapped in the Python API (9.15)
            routing.VehicleVar(idx).RemoveValues([int(v) for v in forbidden])
    return manager, routing


def _search_parameters(pywrapcp: Any, enums: Any, first: str, p: Any, search_s: float) -> Any:
    """OR-Tools' search parameters: the first-solution strategy, the metaheuristic, the time and solution
    limits."""
    search = pywrapcp.DefaultRoutingSearchParameters()
    search.first_solution_strategy = getattr(enums.FirstSolutionStrategy, first)
    search.local_search_metaheuristic = getattr(enums.LocalSearchMetaheuristic, p.metaheuristic)
    search.time_limit.FromMilliseconds(max(1, int(search_s * 1000)))
    if p.solution_limit is not None:
        search.solution_limit = p.solution_limit
    return search


def _model_matrix(
    instance: Instance, idist: np.ndarray, kept: np.ndarray
) -> tuple[np.ndarray, list[int], list[int], int]:
    """``(integer matrix, start and end location per vehicle, number of depot locations)`` of the model.

    Its locations: the depots some vehicle starts or ends at, the kept nodes, then one virtual end per agent
    with start != end. A location that is no vehicle's depot would be a node OR-Tools must visit, so unused
    depots (and the real end depots replaced by virtual ones) are left out."""
    M, D = instance.num_agents, instance.num_depots
    starts = [int(s) for s in instance.starts]
    ends = [int(e) for e in instance.ends]
    virt = [j for j in range(M) if starts[j] != ends[j]]
    used = sorted(set(starts) | {ends[j] for j in range(M) if starts[j] == ends[j]})
    where = {dep: k for k, dep in enumerate(used)}
    base = np.concatenate([np.asarray(used, dtype=np.int64), D + kept])
    U, K = len(used), base.size
    L = K + len(virt)
    mat = np.zeros((L, L), dtype=np.int64)
    mat[:K, :K] = idist[np.ix_(base, base)]
    model_start = [where[s] for s in starts]
    model_end = [where[e] if starts[j] == e else -1 for j, e in enumerate(ends)]
    for k, j in enumerate(virt):
        col = K + k
        mat[:K, col] = idist[base, ends[j]]
        mat[model_start[j], col] = 0
        model_end[j] = col
    return mat, model_start, model_end, U
