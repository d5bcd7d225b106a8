"""PyVRP reference (optional extra ``references``): a prize-collecting VRP solved by PyVRP's iterated
local search.

Model (built directly as a ``pyvrp.ProblemData``, no per-edge Python loop)
-----
- Locations: the depots, then the nodes; on Euclidean instances (metric) only the nodes some agent can
  reach and return from within its budget (the others cannot be visited).
- One vehicle type per agent (``num_available=1``) with its own ``start_depot``/``end_depot`` and
  ``max_distance = floor(budget * scale)``; distances ``ceil(d * scale)`` (see
  :mod:`solvers.references._scaling`: every integer-feasible route is float-feasible). PyVRP leaves unused
  vehicles out of the solution, which is exactly the problem's idle agent (length 0, even when
  ``start != end``).
- Every node is an optional client (``required=False``) whose prize is its reward scaled so that the largest
  reward is worth ``prize_weight`` times the longest arc (:func:`~solvers.references._scaling.prize_scale`):
  PyVRP minimises distance + uncollected prizes, so the route length is only a tie-breaker.
- PyVRP enforces ``max_distance`` through a penalty that it adapts between ``min_penalty`` and
  ``max_penalty``. With prizes that dominate distances the default bound (1e5 per unit of excess) may be
  too weak to make over-long routes unattractive, so ``max_penalty`` is raised to ``penalty_factor`` times
  the largest prize (per unit of excess distance).
- PyVRP's best solution is the best *feasible* one it met (its cost of an infeasible solution is infinite),
  except that it starts from its initial solution, which may be infeasible: in that case (and as a guard in
  general) the routes are re-measured on the float matrix and repaired by dropping nodes, so the returned
  solution is always feasible.

Warm start: ``initial=Solution`` (feasible, one tour per agent) becomes PyVRP's initial solution instead of its
random start and the exhaustive local search PyVRP runs on it (a large share of a short limit at N = 1000).
Each tour is mapped to a route of its agent's vehicle type, in PyVRP's client indexing (the kept nodes, in
order); a node the model left out as unreachable is left out of the route (counted in ``stats``). Its integer
length may exceed the scaled budget by the rounding of its arcs, in which case PyVRP starts from an infeasible
solution; either way the answer is never below ``initial``'s reward (``initial`` itself is returned when
PyVRP finds nothing better) and ``initial`` is the first incumbent.

``time_limit`` covers the whole call (``None``: 1 s per 100 nodes, at least 1 s); ``max_iterations`` stops
earlier and makes runs reproducible. ``seed`` seeds PyVRP's random number generator.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, InvalidParameterError, InvalidSolutionError, Outcome, Solution, Status, evaluate
from mssbcr.params import check_int, check_positive, make_params

from ._scaling import checker_reward, integer_model, prize_scale, repair_tours, scaled_prizes

#: Default search time when ``time_limit`` is None: seconds per node (1 s per 100 nodes), at least 1 s.
SECONDS_PER_NODE = 0.01


class _Deadline:
    """A PyVRP stopping criterion: stop once ``time.perf_counter()`` passes ``deadline``."""

    def __init__(self, deadline: float) -> None:
        self.deadline = deadline

    def __call__(self, best_cost: float) -> bool:
        return time.perf_counter() >= self.deadline


@dataclass(frozen=True)
class PyvrpParams:
    """Parameters of the PyVRP backend.

    - ``prize_weight``: how many longest arcs the largest reward is worth (> 0).
    - ``penalty_factor``: ``max_penalty = penalty_factor * max prize`` per unit of excess distance (> 0),
      never below PyVRP's default 1e5.
    - ``max_iterations``: stop after this many iterations as well (``None``: time only).
    """

    prize_weight: float = 100.0
    penalty_factor: float = 10.0
    max_iterations: int | None = None

    def __post_init__(self) -> None:
        for name in ("prize_weight", "penalty_factor"):
            check_positive(name, getattr(self, name))
        check_int("max_iterations", self.max_iterations, 1, none=True)


def _check_initial(instance: Instance, initial: Any) -> float | None:
    """The reward of a feasible ``initial`` (``None`` for no warm start); refuses anything else."""
    if initial is None:
        return None
    if not isinstance(initial, Solution):
        raise InvalidParameterError(f"initial must be a mssbcr.Solution or None, got {type(initial).__name__}")
    try:
        ev = evaluate(instance, initial)
    except InvalidSolutionError as exc:
        raise InvalidParameterError(f"initial is not a solution of this instance: {exc}") from exc
    if not ev.feasible:
        j = max(range(len(ev.excess)), key=lambda k: ev.excess[k])
        raise InvalidParameterError(
            f"initial must be feasible, got agents[{j}] over budget by {ev.excess[j]:.6g} (length {ev.lengths[j]:.6g})"
        )
    return float(ev.reward)


def run(
    instance: Instance, *, time_limit: float | None, seed: int, initial: Solution | None = None, **params: Any
) -> Outcome:
    """Solve ``instance`` with PyVRP (see the module docstring); ``initial`` warm-starts the search."""
    clock = Deadline.after(time_limit)
    t0 = clock.start
    p = make_params(PyvrpParams, "pyvrp", params)
    initial_reward = _check_initial(instance, initial)
    import pyvrp
    from pyvrp.stop import MaxIterations, MultipleCriteria

    scale, idist, budgets, allowed = integer_model(instance)
    kept = np.flatnonzero(allowed.any(axis=0))
    if not clock.limited:
        clock = Deadline(max(1.0, SECONDS_PER_NODE * instance.num_nodes), t0)
    if kept.size == 0:
        return _nothing_reachable(instance, initial, initial_reward, t0)
    data, prizes, mat = _problem(pyvrp, instance, kept, idist, budgets, p)
    incumbents: list[tuple[float, float]] = []
    warm, warm_dropped, warm_stats = _warm_solution(pyvrp, data, instance, kept, initial)
    if initial is not None and initial_reward:
        incumbents.append((time.perf_counter() - t0, initial_reward))
    track = _tracker(pyvrp, instance, kept, incumbents, t0)
    max_pen = max(1e5, p.penalty_factor * float(prizes.max(initial=1)))
    # penalty * excess must stay inside int64: a route is at most (n + 1) longest arcs long
    max_pen = min(max_pen, 2.0**62 / ((kept.size + 1) * float(max(mat.max(), 1))))
    solve_params = pyvrp.SolveParams(
        ils=pyvrp.IteratedLocalSearchParams(callbacks=track),
        penalty=pyvrp.PenaltyParams(max_penalty=max_pen),
    )
    # PyVRP's MaxRuntime starts counting at its first call, after the neighbourhoods and the initial local
    # search (a large share of the time at N = 1000); a deadline on our own clock covers them too.
    stop_at = clock.working().end - t0  # seconds after t0
    stop: Any = _Deadline(t0 + stop_at)
    if p.max_iterations is not None:
        stop = MultipleCriteria([stop, MaxIterations(p.max_iterations)])
    build_s = time.perf_counter() - t0
    result = pyvrp.solve(
        data, stop=stop, seed=seed, collect_stats=False, display=False, params=solve_params, initial_solution=warm
    )

    best = result.best
    tours = _tours_of(best, instance.num_agents, kept)
    chosen, picked = "pyvrp best", best
    if track.best_tours is not None and track.best_reward > checker_reward(instance, tours):
        # PyVRP's best by cost collects less than an earlier incumbent: return that one
        tours, chosen, picked = track.best_tours, "higher-reward incumbent", track.best_solution
    tours, dropped = repair_tours(instance, tours)
    solution = Solution(tours)
    ev = evaluate(instance, solution)
    reward = float(ev.reward)
    if initial is not None and initial_reward is not None and initial_reward > reward:
        solution, reward, chosen = initial, initial_reward, "initial solution"  # PyVRP found nothing better
    if not incumbents or reward > incumbents[-1][1]:  # e.g. an infeasible best, repaired
        incumbents.append((time.perf_counter() - t0, reward))
    stats = {
        "pyvrp_status": "feasible" if best.is_feasible() else "infeasible best (repaired)",
        "iterations": int(result.num_iterations),
        "pyvrp_cost": None if not best.is_feasible() else float(result.cost()),
        "pyvrp_distance": int(picked.distance()),  # integer length of its routes: >= scale * float length
        "scale": scale,
        "max_penalty": max_pen,
        "model_nodes": int(kept.size),
        "build_s": round(build_s, 6),
        "stop_at_s": round(stop_at, 6),  # when the search was told to stop, in seconds since the call began
        "repair_dropped": dropped,
        "chosen": chosen,
    }
    if initial is not None:
        stats.update(initial_reward=initial_reward, initial_dropped=warm_dropped, **warm_stats)
    return Outcome(solution=solution, status=Status.FEASIBLE, objective=reward, incumbents=incumbents, stats=stats)


def _nothing_reachable(
    instance: Instance, initial: Solution | None, initial_reward: float | None, t0: float
) -> Outcome:
    """The outcome when no agent reaches any node: the warm start if it collects anything, else all idle."""
    if initial is not None and initial_reward:
        # cannot happen on a metric instance (a visited node is reachable), kept as a guard
        return Outcome(
            solution=initial,
            status=Status.FEASIBLE,
            objective=initial_reward,
            incumbents=[(time.perf_counter() - t0, initial_reward)],
            stats={
                "pyvrp_status": "no reachable node",
                "iterations": 0,
                "model_nodes": 0,
                "chosen": "initial solution",
            },
        )
    return Outcome(
        solution=Solution.empty(instance.num_agents),
        status=Status.FEASIBLE,
        objective=0.0,
        stats={"pyvrp_status": "no reachable node", "iterations": 0, "model_nodes": 0},
    )


def _problem(
    pyvrp: Any, instance: Instance, kept: np.ndarray, idist: np.ndarray, budgets: np.ndarray, p: PyvrpParams
) -> tuple[Any, np.ndarray, np.ndarray]:
    """``(pyvrp.ProblemData, integer prizes, integer matrix)`` over the depots and the ``kept`` nodes: optional
    clients, one vehicle type per agent with its depots and budget."""
    D = instance.num_depots
    starts = np.asarray(instance.starts, dtype=np.int64)
    ends = np.asarray(instance.ends, dtype=np.int64)
    base = np.concatenate([np.arange(D), D + kept])
    mat = np.ascontiguousarray(idist[np.ix_(base, base)])
    prizes = scaled_prizes(instance.rewards[kept], prize_scale(instance.rewards, mat, p.prize_weight))
    coords = instance.coords[base]
    locations = [pyvrp.Location(x=float(x), y=float(y)) for x, y in coords]
    depots = [pyvrp.Depot(location=k) for k in range(D)]
    clients = [pyvrp.Client(location=D + k, prize=int(prizes[k]), required=False) for k in range(kept.size)]
    vehicles = [
        pyvrp.VehicleType(
            num_available=1,
            start_depot=int(starts[j]),
            end_depot=int(ends[j]),
            max_distance=int(budgets[j]),
            unit_distance_cost=1,
            name=f"agent{j}",
        )
        for j in range(instance.num_agents)
    ]
    return pyvrp.ProblemData(locations, clients, depots, vehicles, [mat], [np.zeros_like(mat)]), prizes, mat


def _warm_solution(
    pyvrp: Any, data: Any, instance: Instance, kept: np.ndarray, initial: Solution | None
) -> tuple[Any, int, dict[str, Any]]:
    """``initial`` as a PyVRP solution (its visits of nodes outside ``kept`` dropped), how many were dropped,
    and its integer length as PyVRP measures it; ``(None, 0, {})`` without one."""
    if initial is None:
        return None, 0, {}
    client_of = np.full(instance.num_nodes, -1, dtype=np.int64)
    client_of[kept] = np.arange(kept.size)
    routes = []
    dropped = 0
    for j, tour in enumerate(initial.tours):
        visits = [int(client_of[i]) for i in tour if client_of[i] >= 0]
        dropped += len(tour) - len(visits)
        if visits:
            routes.append(pyvrp.Route(data, visits, j))
    warm = pyvrp.Solution(data, routes)
    return warm, dropped, {"initial_pyvrp_distance": int(warm.distance())}


def _tours_of(sol: Any, M: int, kept: np.ndarray) -> list[list[int]]:
    """A PyVRP solution's routes as node tours, one per agent."""
    tours: list[list[int]] = [[] for _ in range(M)]
    for route in sol.routes():
        tours[route.vehicle_type()] = [int(kept[a.idx]) for a in route if a.is_client()]
    return tours


def _tracker(pyvrp: Any, instance: Instance, kept: np.ndarray, incumbents: list[tuple[float, float]], t0: float) -> Any:
    """A PyVRP callback that records anytime incumbents (seconds since ``t0``) in ``incumbents``."""

    class _Track(pyvrp.IteratedLocalSearchCallbacks):
        """Anytime incumbents: every feasible solution PyVRP makes its best (the initial one included) whose
        reward beats the best so far. PyVRP ranks by cost (length + uncollected prizes), so a new best can
        collect less; the highest-reward one is kept (``best_tours``)."""

        def __init__(self) -> None:
            self.best_tours: list[list[int]] | None = None
            self.best_reward = -math.inf
            self.best_solution: Any = None

        def _see(self, sol: Any) -> None:
            if sol.is_feasible():
                tours = _tours_of(sol, instance.num_agents, kept)
                got = checker_reward(instance, tours)
                if got > self.best_reward:
                    self.best_tours, self.best_reward, self.best_solution = tours, got, sol
                    if not incumbents or got > incumbents[-1][1]:  # the warm start may be the first one
                        incumbents.append((time.perf_counter() - t0, got))

        def on_start(self, ils: Any) -> None:
            self._see(ils.initial_solution)

        def on_best(self, best: Any) -> None:
            self._see(best)

    return _Track()
