"""``city``: the city-scale method, granular insertion then ruin and recreate until the deadline.

1. Granular cost-benefit insertion (:class:`solvers.heuristics._granular.Granular`, the ``insertion`` of
   instances above :data:`mssbcr.instance.DENSE_LIMIT`): no dense matrix, candidate lists, a lazy heap.
2. Until the time limit (or ``iterations``): pick a random served node and remove it with the served nodes
   among its ``region`` nearest (a patch that usually spans several neighbouring tours), re-optimise the tours
   that lost nodes with granular 2-opt + or-opt, and refill with the lazy insertion from the removed nodes
   and the unserved nodes next to them. The result is kept when it collects more reward, or the same reward
   with less total length; otherwise only the touched tours are restored. Every step touches a region of
   the city, never all N sites, so an iteration costs the same at 10,000 or 100,000 sites.

This is the decomposition of POPMUSIC / FILO in its simplest form: each subproblem is a few neighbouring
routes plus the free sites they can reach, solved by the same local greedy, and only improvements are kept.
Deterministic for a given ``seed`` and ``iterations`` (with ``time_limit=None``). Reports the certified
:func:`mssbcr.bounds.knapsack_bound` as its bound.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Status
from mssbcr.params import check_int, make_params
from solvers.routing import granular as gk

from ._granular import Granular, GranularState

#: Iterations when neither ``time_limit`` nor ``iterations`` is given.
DEFAULT_ITERATIONS = 2_000

#: At most this many served nodes removed per iteration (the default ``region``).
REGION = 24


@dataclass(frozen=True)
class CityParams:
    """Parameters of ``city``.

    - ``neighbours``: candidate-list size (nearest nodes per node).
    - ``region``: at most this many served nodes removed per iteration (the picked node's nearest).
    - ``iterations``: ruin-and-recreate iterations (``None``: until the time limit, or
      :data:`DEFAULT_ITERATIONS` without one).
    """

    neighbours: int = gk.DEFAULT_K
    region: int = REGION
    iterations: int | None = None

    def __post_init__(self) -> None:
        check_int("neighbours", self.neighbours, 1)
        check_int("region", self.region, 1)
        if self.iterations is not None:
            check_int("iterations", self.iterations, 0)

    @classmethod
    def from_kwargs(cls, **params: Any) -> CityParams:
        return make_params(cls, "city", params)


#: Ruin-and-recreate iterations per compiled call between two checks of the deadline.
ITERATIONS_PER_CHECK = 64


def _search(
    g: Granular,
    st: GranularState,
    seed: int,
    region: int,
    iterations: int | None,
    deadline: float | None,
    t0: float,
    incumbents: list,
) -> tuple[int, int]:
    """Ruin and recreate on ``st`` (in place) until ``iterations`` or the deadline: ``(iterations, improvements)``."""
    best = st.copy()
    arew = np.array([st.rewards[st.T[j, : st.cnt[j]] - st.D].sum() for j in range(st.cnt.shape[0])])
    out = np.zeros(5)
    state = np.uint64(np.random.default_rng(seed).integers(1, 2**63 - 1))
    done = 0
    reward = float(arew.sum())
    while iterations is None or done < iterations:
        if deadline is not None and time.perf_counter() >= deadline:
            break
        chunk = ITERATIONS_PER_CHECK if iterations is None else min(ITERATIONS_PER_CHECK, iterations - done)
        before = out[0]
        state = gk.lns_nb(
            g.geo,
            g.nbr,
            g.rptr,
            g.ridx,
            st.arrays(),
            g.heap(),
            (best.T, best.cnt, best.lens),
            arew,
            g.ratio,
            region,
            chunk,
            state,
            out,
        )
        state = np.uint64(state)
        if int(out[4]) == done:  # no served node to start from
            break
        done = int(out[4])
        if out[0] > before:
            reward = float(arew.sum())
            incumbents.append((time.perf_counter() - t0, reward))
        if g.hsize[1] != 0:  # the heap overflowed in the last iteration: grow it
            g.grow()
            g.hsize[1] = 0
    return done, int(out[0])


def run(instance: Instance, *, time_limit: float | None, seed: int, **params: Any) -> Outcome:
    """Backend of ``method="city"`` (see the module docstring)."""
    from mssbcr.bounds import knapsack_bound

    clock = Deadline.after(time_limit)
    t0 = clock.start
    p = CityParams.from_kwargs(**params)
    deadline = clock.end if clock.limited else None
    # the one reserve rule: room for the checker, the bound and the solution's conversion at the end
    inner = clock.working().end if clock.limited else None
    g = Granular(instance, p.neighbours)
    st = g.empty_state()
    steps, timed_out, _ = g.fill(st, inner)
    incumbents = [(time.perf_counter() - t0, st.reward())]
    construct_s = time.perf_counter() - t0
    iterations = p.iterations
    if iterations is None:
        iterations = DEFAULT_ITERATIONS if deadline is None else None
    bound = knapsack_bound(instance)  # before the search, so that the search's deadline covers it
    done = improved = 0
    if instance.num_nodes and not timed_out:
        done, improved = _search(g, st, seed, p.region, iterations, inner, t0, incumbents)
    return Outcome(
        solution=st.to_solution(),
        status=Status.FEASIBLE,
        objective=st.reward(),
        bound=bound,
        incumbents=incumbents,
        stats={
            "insertions": steps,
            "construct_s": construct_s,
            "construct_reward": incumbents[0][1],
            "iterations": done,
            "improvements": improved,
            "length": float(st.lens.sum()),
            "time_s": time.perf_counter() - t0,
        },
    )
