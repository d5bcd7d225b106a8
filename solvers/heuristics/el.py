"""The paper's ``EL`` baseline: evolutionary subset search per agent, after Bian et al. (AAAI 2020, EAMC,
"An Efficient Evolutionary Algorithm for Subset Selection with General Cost Constraints"), with POMC
(Qian et al., IJCAI 2017, "On Subset Selection with General Cost Constraints") as ``variant="pomc"``.

Multi-agent extension (as the GRIP paper describes it): the agents run one after the other; agent ``j``
searches subsets of the nodes that earlier agents have not taken ("broadcast" of the chosen nodes), and its
best subset, routed, becomes its tour. Each agent's search is the single-agent algorithm with

- ``f(x)`` = total reward of the subset ``x`` (a bit vector over the agent's candidate nodes);
- ``c(x)`` = length of the tour the routing kernel builds through ``x`` from the agent's start to its end
  depot (:func:`solvers.routing.build_tour`: cheapest insertion + 2-opt/or-opt); 0 for the empty set;
- the agent's budget ``B``.

EAMC (default): the population starts as ``{empty set}``; each iteration picks a parent uniformly from the
population, flips every bit with probability ``1/n`` (bit-wise mutation), and, if the offspring ``x'`` is
feasible (``c(x') <= B``), offers it to the *size-indexed* population: for each size ``i`` EAMC keeps the
best solution of that size under the surrogate ``g(x) = f(x) / (1 - exp(-c(x) / B))`` and the best under
``f``; ``x'`` replaces either when it is at least as good (ties favour the newcomer). The result is the
population's best ``f``.

POMC: bi-objective Pareto optimisation of ``(f1, -c)`` with ``f1(x) = f(x)`` if ``c(x) <= 2B`` and
``-inf`` otherwise; an offspring that no member strictly dominates enters and removes the members it weakly
dominates. The result is the best ``f`` among members with ``c(x) <= B``.

Candidates: an agent only considers unvisited nodes it can reach and return from within its budget when
distances are Euclidean (in a metric a tour through a node is never shorter than that out-and-back trip);
with an explicit matrix, which need not obey the triangle inequality, every unvisited node is a candidate.

Budget: ``iterations`` per agent (default ``iterations_per_node * n_j`` for ``n_j`` candidates) and the
call's ``time_limit``, split over the agents still to run (each gets one mutation at least, even on a loaded
machine; an agent that finishes early leaves its time to the next ones). The default of 100 mutations per
candidate is our choice: on uniform ⟨5,100⟩ (10 instances) 20 per node gives R = 24.3, about the paper's EL,
50 gives 27.4 and 100 gives 29.1, at about 1 s per instance. Tour lengths of subsets already seen are cached.
Every random draw comes from ``numpy.random.default_rng(seed)``: with ``time_limit=None`` a run is
reproducible.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Solution, Status, evaluate
from mssbcr.params import check_choice, check_int, check_positive, make_params
from mssbcr.solution import budget_limit
from solvers.routing import BUILD_METHODS
from solvers.routing import kernel as _k
from solvers.routing.kernel import njit_cached

_VARIANTS = ("eamc", "pomc")
_METHODS = ("cheapest", "farthest", "nearest")


@dataclass(frozen=True)
class ElParams:
    """Parameters of ``el``.

    - ``variant``: ``"eamc"`` (Bian et al. 2020) or ``"pomc"`` (Qian et al. 2017).
    - ``iterations``: mutations per agent (``None``: ``iterations_per_node`` times its candidate count).
    - ``iterations_per_node``: see ``iterations`` (> 0).
    - ``tour_method``: construction of :func:`solvers.routing.build_tour` for ``c(x)``.
    """

    variant: str = "eamc"
    iterations: int | None = None
    iterations_per_node: float = 100.0
    tour_method: str = "cheapest"

    def __post_init__(self) -> None:
        check_choice("variant", self.variant, _VARIANTS)
        check_int("iterations", self.iterations, 0, none=True)
        check_positive("iterations_per_node", self.iterations_per_node)
        check_choice("tour_method", self.tour_method, _METHODS)


def _params(params: dict[str, Any]) -> ElParams:
    return make_params(ElParams, "el", params)


@njit_cached
def _route_subset_nb(dist, start, end, locs, method):
    """:func:`solvers.routing.build_tour` (construction + 2-opt/or-opt) in one compiled call: ``(tour, length)``.

    EL evaluates tens of thousands of subsets per agent; the Python API's argument checks would cost more
    than the routing itself, so this calls the kernel's low-level functions directly.
    """
    tour = _k.build_tour_nb(dist, start, end, locs, method)
    if tour.shape[0] >= 2:
        r = _k.make_route_nb(start, end, tour)
        m = r.shape[0]
        _k.improve_route_nb(dist, r, m, -1)
        tour = r[1 : m - 1].copy()
    return tour, _k.tour_length_nb(dist, start, end, tour)


class _Evaluator:
    """``(f, c, tour)`` of candidate subsets of one agent, cached by bit pattern."""

    def __init__(self, dist: np.ndarray, start: int, end: int, locs: np.ndarray, rewards: np.ndarray, method: str):
        self.dist, self.start, self.end, self.locs, self.rewards, self.method = (
            dist,
            start,
            end,
            locs,
            rewards,
            method,
        )
        self.cache: dict[bytes, tuple[float, float, np.ndarray]] = {}
        self.evaluations = 0

    def __call__(self, x: np.ndarray) -> tuple[float, float, np.ndarray]:
        k = x.tobytes()
        hit = self.cache.get(k)
        if hit is not None:
            return hit
        idx = np.flatnonzero(x)
        if idx.size == 0:
            out = (0.0, 0.0, np.empty(0, dtype=np.int64))
        else:
            tour, length = _route_subset_nb(self.dist, self.start, self.end, self.locs[idx], self.method)
            out = (float(self.rewards[idx].sum()), float(length), tour)
        self.evaluations += 1
        self.cache[k] = out
        return out


def _mutate(rng: np.random.Generator, x: np.ndarray) -> np.ndarray:
    """Bit-wise mutation: flip each bit independently with probability 1/n."""
    n = x.shape[0]
    flips = rng.random(n) < 1.0 / n
    return x ^ flips


def _eamc(ev: _Evaluator, n: int, budget: float, fits, rng, iters: int, deadline: float | None) -> tuple:
    """EAMC on one agent; returns (best x, its f, its tour, iterations done, population size)."""
    empty = np.zeros(n, dtype=bool)

    def g(f: float, c: float) -> float:
        if f == 0.0:
            return 0.0
        denom = -math.expm1(-c / budget)
        return math.inf if denom <= 0.0 else f / denom

    # bins: size -> [x_g, (f, c, g) of x_g, x_f, (f, c, g) of x_f]; the population is the distinct
    # solutions of all bins, listed in ``pool`` as (size, slot) with slot 0 = x_g and 2 = x_f
    bins: dict[int, list] = {0: [empty, (0.0, 0.0, 0.0), empty, (0.0, 0.0, 0.0)]}
    pool: list[tuple[int, int]] = [(0, 0)]
    done = 0
    while done < iters:
        if done and deadline is not None and time.perf_counter() > deadline:  # one iteration at least
            break
        done += 1
        size0, slot = pool[int(rng.integers(len(pool)))]
        child = _mutate(rng, bins[size0][slot])
        f, c, _ = ev(child)
        if not fits(c):
            continue
        gc = g(f, c)
        size = int(child.sum())
        b = bins.get(size)
        if b is None:
            bins[size] = [child, (f, c, gc), child, (f, c, gc)]
            pool.append((size, 0))
            continue
        was_two = b[0] is not b[2]
        if gc >= b[1][2]:
            b[0], b[1] = child, (f, c, gc)
        if f >= b[3][0]:
            b[2], b[3] = child, (f, c, gc)
        is_two = b[0] is not b[2]
        if is_two and not was_two:
            pool.append((size, 2))
        elif was_two and not is_two:
            pool.remove((size, 2))
    best_x, best_f = empty, 0.0
    for b in bins.values():
        if b[3][0] > best_f:
            best_x, best_f = b[2], b[3][0]
    return best_x, best_f, ev(best_x)[2], done, len(pool)


def _pomc(ev: _Evaluator, n: int, budget: float, fits, rng, iters: int, deadline: float | None) -> tuple:
    """POMC on one agent; returns (best x, its f, its tour, iterations done, population size)."""
    empty = np.zeros(n, dtype=bool)
    pop: list[np.ndarray] = [empty]
    f1 = [0.0]  # f, or -inf beyond 2B
    f2 = [0.0]  # -c
    cs = [0.0]
    done = 0
    while done < iters:
        if done and deadline is not None and time.perf_counter() > deadline:  # one iteration at least
            break
        done += 1
        child = _mutate(rng, pop[int(rng.integers(len(pop)))])
        f, c, _ = ev(child)
        a1 = f if c <= 2.0 * budget else -math.inf
        a2 = -c
        F1, F2 = np.asarray(f1), np.asarray(f2)
        if np.any((F1 >= a1) & (F2 >= a2) & ((F1 > a1) | (F2 > a2))):
            continue  # strictly dominated by a member
        keep = ~((a1 >= F1) & (a2 >= F2))
        pop = [x for x, k in zip(pop, keep, strict=True) if k] + [child]
        f1 = [v for v, k in zip(f1, keep, strict=True) if k] + [a1]
        f2 = [v for v, k in zip(f2, keep, strict=True) if k] + [a2]
        cs = [v for v, k in zip(cs, keep, strict=True) if k] + [c]
    best_x, best_f = empty, 0.0
    for x, fv, c in zip(pop, f1, cs, strict=True):
        if fits(c) and fv > best_f:
            best_x, best_f = x, fv
    return best_x, best_f, ev(best_x)[2], done, len(pop)


def run(instance: Instance, *, time_limit: float | None, seed: int, **params: Any) -> Outcome:
    """Sequential per-agent evolutionary subset search (see the module docstring)."""
    clock = Deadline.after(time_limit)
    t0 = clock.start
    p = _params(params)
    rng = np.random.default_rng(seed)
    M, N, D = instance.num_agents, instance.num_nodes, instance.num_depots
    dist = np.ascontiguousarray(instance.dist)
    rewards = np.asarray(instance.rewards, dtype=np.float64)
    # the one reserve rule: time for routing the result and the checker, so the call stays within time_limit
    deadline = clock.working().end if clock.limited else None
    metric = instance.distances is None
    search = _eamc if p.variant == "eamc" else _pomc

    visited = np.zeros(N, dtype=bool)
    tours: list[list[int]] = [[] for _ in range(M)]
    incumbents: list[tuple[float, float]] = []
    per_agent: list[dict[str, Any]] = []
    total = 0.0
    for j in range(M):
        s, e, B = int(instance.starts[j]), int(instance.ends[j]), float(instance.budgets[j])
        tol = budget_limit(B, share=0.5)

        def fits(c: float, tol: float = tol) -> bool:
            return c <= tol

        cand = np.flatnonzero(~visited)
        if metric and cand.size:
            trip = dist[s, D + cand] + dist[D + cand, e]
            cand = cand[trip <= tol]
        n = int(cand.size)
        if n and B <= 0.0:
            # the surrogate divides by B: with no budget only nodes costing nothing can be served, so take
            # every zero-cost candidate at once (a tour through them has length 0 when each trip is 0)
            free = cand[dist[s, D + cand] + dist[D + cand, e] <= tol]
            if free.size:
                locs = (D + free).astype(np.int64)
                tour_locs, length = _route_subset_nb(dist, s, e, locs, BUILD_METHODS[p.tour_method])
                if fits(length):
                    tours[j] = [int(v) - D for v in tour_locs]
                    visited[free] = True
                    total += float(rewards[free].sum())
                    incumbents.append((time.perf_counter() - t0, total))
            n = 0
        if n == 0:
            per_agent.append({"candidates": int(cand.size), "iterations": 0, "evaluations": 0, "population": 1})
            continue
        iters = p.iterations if p.iterations is not None else math.ceil(p.iterations_per_node * n)
        agent_deadline = None
        if deadline is not None:
            agent_deadline = time.perf_counter() + max(deadline - time.perf_counter(), 0.0) / (M - j)
        ev = _Evaluator(dist, s, e, (D + cand).astype(np.int64), rewards[cand], BUILD_METHODS[p.tour_method])
        x, f, tour, done, pop = search(ev, n, B, fits, rng, iters, agent_deadline)
        per_agent.append({"candidates": n, "iterations": done, "evaluations": ev.evaluations, "population": pop})
        if f > 0.0:
            tours[j] = [int(v) - D for v in tour]
            visited[cand[x]] = True
            total += f
            incumbents.append((time.perf_counter() - t0, total))
    solution = Solution(tours)
    evl = evaluate(instance, solution)
    stats = {
        "variant": p.variant,
        "iterations": sum(a["iterations"] for a in per_agent),
        "evaluations": sum(a["evaluations"] for a in per_agent),
        "agents": per_agent,
        "stopped": "time_limit" if deadline is not None and time.perf_counter() > deadline else "iterations",
    }
    return Outcome(solution=solution, status=Status.FEASIBLE, objective=evl.reward, incumbents=incumbents, stats=stats)
