"""``city``: the city-scale method, granular insertion then ruin and recreate until the deadline.

1. Granular cost-benefit insertion (:class:`solvers.heuristics._granular.Granular`, the ``insertion`` of
   instances above :data:`mssbcr.instance.DENSE_LIMIT`): no dense matrix, candidate lists, a lazy heap.
2. Until the time limit (or ``iterations``): pick a random served node and remove it with the served nodes
   among its ``region`` nearest (a patch that usually spans several neighbouring tours), re-optimise the tours
   that lost nodes with granular 2-opt + or-opt, and refill with the lazy insertion from the removed nodes
   and the unserved nodes next to them. The result is kept when it collects more reward, the same reward
   with less total length, or (record-to-record travel, ``threshold``) at most a falling allowance below the
   best reward met;
   otherwise only the touched tours are restored. The answer is the best state met. Every step touches a
   region of the city, never all N sites, so an iteration costs the same at 10,000 or 100,000 sites.

This is the decomposition of POPMUSIC / FILO in its simplest form: each subproblem is a few neighbouring
routes plus the free sites they can reach, solved by the same local greedy. Record-to-record travel (Dueck's)
lets the walk leave a local optimum without drifting: a step is kept when it ends at most an allowance below the
best reward met. On the tuning instance (uniform ⟨50,10000⟩ seed 5, which no table reports) at 20,000
iterations an allowance of 0 / 1 / 2 / 4 / 8 mean rewards reaches 1.051x / 1.064x / 1.072x / 1.069x / 1.071x
its ``insertion`` (``python -m benchmarks.city_tuning --param threshold --values 0,1,2,4,8 --iterations
20000``): the default is 2. (Measured from the current state instead, plain threshold accepting, 4 reached
1.076x there but drifted below its own start on the street grid.)
Deterministic for a given ``seed`` and ``iterations`` (with ``time_limit=None``). Reports the certified
:func:`mssbcr.bounds.knapsack_bound` as its bound.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr import Deadline, Instance, Outcome, Solution, Status
from mssbcr.params import check_int, check_number, make_params
from solvers.routing import granular as gk

from ._granular import Granular, GranularState
from .refine import checked_initial

#: Iterations when neither ``time_limit`` nor ``iterations`` is given.
DEFAULT_ITERATIONS = 2_000

#: The default ``threshold`` of the acceptance (see :class:`CityParams`).
THRESHOLD = 2.0

#: At most this many served nodes removed per iteration (the default ``region``).
REGION = 24


@dataclass(frozen=True)
class CityParams:
    """Parameters of ``city``.

    - ``neighbours``: candidate-list size (nearest nodes per node).
    - ``region``: at most this many served nodes removed per iteration (the picked node's nearest).
    - ``iterations``: ruin-and-recreate iterations (``None``: until the time limit, or
      :data:`DEFAULT_ITERATIONS` without one).
    - ``threshold``: record-to-record travel; a step may end up to this many times the mean reward of a served
      node below the best reward met, the allowance falling linearly to 0 over the run (0: only improvements
      are kept).
    """

    neighbours: int = gk.DEFAULT_K
    region: int = REGION
    iterations: int | None = None
    threshold: float = THRESHOLD

    def __post_init__(self) -> None:
        check_int("neighbours", self.neighbours, 1)
        check_int("region", self.region, 1)
        if self.iterations is not None:
            check_int("iterations", self.iterations, 0)
        check_number("threshold", self.threshold, 0.0)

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
    threshold: float = 0.0,
) -> tuple[int, int]:
    """Ruin and recreate on ``st`` (in place) until ``iterations`` or the deadline: ``(iterations, improvements)``.

    Record-to-record travel: a step may end up to ``threshold`` times the mean reward of a served node (at the
    start) below the best reward met, the allowance falling linearly to 0 at the end (of the iterations, or of
    the time to the deadline); ``st`` ends as the best state met."""
    kept = st.copy()
    arew = np.array([st.rewards[st.T[j, : st.cnt[j]] - st.D].sum() for j in range(st.cnt.shape[0])])
    served = max(1, int((st.where >= 0).sum()))
    best = (
        st.T.copy(),
        st.cnt.copy(),
        st.lens.copy(),
        np.zeros(st.cnt.shape[0], dtype=np.bool_),
        np.array([float(arew.sum()), float(st.lens.sum())]),
    )
    thr0 = threshold * float(arew.sum()) / served
    out = np.zeros(5)
    state = np.uint64(np.random.default_rng(seed).integers(1, 2**63 - 1))
    done = 0
    begin = time.perf_counter()
    while iterations is None or done < iterations:
        now = time.perf_counter()
        if deadline is not None and now >= deadline:
            break
        chunk = ITERATIONS_PER_CHECK if iterations is None else min(ITERATIONS_PER_CHECK, iterations - done)
        left = 1.0 - (done / iterations if iterations is not None else (now - begin) / max(deadline - begin, 1e-9))
        before = best[4][0]
        state = gk.lns_nb(
            g.geo,
            g.nbr,
            g.rptr,
            g.ridx,
            st.arrays(),
            g.heap(),
            (kept.T, kept.cnt, kept.lens),
            arew,
            g.ratio,
            region,
            chunk,
            state,
            out,
            thr0 * max(left, 0.0),
            best,
        )
        state = np.uint64(state)
        if int(out[4]) == done:  # no served node to start from
            break
        done = int(out[4])
        if best[4][0] > before:  # the best state's reward summed afresh (the kernel's is a running sum)
            gT, gcnt = best[0], best[1]
            exact = sum(float(st.rewards[gT[j, : gcnt[j]] - st.D].sum()) for j in range(gcnt.shape[0]))
            incumbents.append((time.perf_counter() - t0, exact))
        if g.hsize[1] != 0:  # the heap overflowed in the last iteration: grow it
            g.grow()
            g.hsize[1] = 0
    gk.restore_best_nb(g.geo, st.arrays(), best)
    return done, int(out[0])


def run(
    instance: Instance, *, time_limit: float | None, seed: int, initial: Solution | None = None, **params: Any
) -> Outcome:
    """Backend of ``method="city"`` (see the module docstring); from ``initial`` (a feasible solution, filled
    further before the search) when given."""
    from mssbcr.bounds import knapsack_bound

    clock = Deadline.after(time_limit)
    t0 = clock.start
    p = CityParams.from_kwargs(**params)
    initial = checked_initial(instance, initial)
    deadline = clock.end if clock.limited else None
    # the one reserve rule: room for the checker, the bound and the solution's conversion at the end
    inner = clock.working().end if clock.limited else None
    g = Granular(instance, p.neighbours)
    if initial is None:
        st = g.empty_state()
    else:  # a tour the checker accepted may sit a hair above the kernels' cap: it keeps (never exceeds) its length
        st = g.state_from(initial)
        st.caps = np.maximum(st.caps, st.lens)
    steps, timed_out, _ = g.fill(st, inner)
    incumbents = [(time.perf_counter() - t0, st.reward())]
    construct_s = time.perf_counter() - t0
    iterations = p.iterations
    if iterations is None:
        iterations = DEFAULT_ITERATIONS if deadline is None else None
    bound = knapsack_bound(instance)  # before the search, so that the search's deadline covers it
    done = improved = 0
    if instance.num_nodes and not timed_out:
        done, improved = _search(g, st, seed, p.region, iterations, inner, t0, incumbents, p.threshold)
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
