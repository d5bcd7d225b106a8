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

from mssbcr import Instance, Outcome, Status
from mssbcr.params import check_int, make_params
from solvers.routing import granular as gk

from ._granular import Granular, GranularState

#: Iterations when neither ``time_limit`` nor ``iterations`` is given.
DEFAULT_ITERATIONS = 2_000


@dataclass(frozen=True)
class CityParams:
    """Parameters of ``city``.

    - ``neighbours``: candidate-list size (nearest nodes per node).
    - ``region``: at most this many served nodes removed per iteration (the picked node's nearest).
    - ``iterations``: ruin-and-recreate iterations (``None``: until the time limit, or
      :data:`DEFAULT_ITERATIONS` without one).
    """

    neighbours: int = gk.DEFAULT_K
    region: int = 24
    iterations: int | None = None

    def __post_init__(self) -> None:
        check_int("neighbours", self.neighbours, 1)
        check_int("region", self.region, 1)
        if self.iterations is not None:
            check_int("iterations", self.iterations, 0)

    @classmethod
    def from_kwargs(cls, **params: Any) -> CityParams:
        return make_params(cls, "city", params)


class _Search:
    """The ruin-and-recreate loop over one granular state (``st``, edited in place; ``best`` its copy)."""

    def __init__(self, g: Granular, st: GranularState, rng: np.random.Generator, region: int) -> None:
        self.g, self.st, self.rng, self.region = g, st, rng, region
        self.best = st.copy()
        self.reward = st.reward()
        self.length = float(st.lens.sum())
        self.node_nbr = np.ascontiguousarray(g.nbr[:, : g.nbr.shape[1]])
        self.sides = np.empty(2 * region + 2, dtype=np.int64)

    def _pick(self) -> int:
        st = self.st
        N = st.where.shape[0]
        for _ in range(64):
            u = int(self.rng.integers(N))
            if st.where[u] >= 0:
                return u
        served = np.flatnonzero(st.where >= 0)
        return int(served[self.rng.integers(served.size)]) if served.size else -1

    def step(self, deadline: float | None) -> bool:
        """One iteration; returns whether it improved."""
        g, st = self.g, self.st
        x = self._pick()
        if x < 0:
            return False
        nb = self.node_nbr[x]
        nb = nb[nb >= 0]
        size = int(self.rng.integers(max(1, self.region // 3), self.region + 1))
        region = np.concatenate([[x], nb[st.where[nb] >= 0][: size - 1]]).astype(np.int64)
        sides = self.sides
        agents, ns = gk.remove_nodes_nb(g.geo, st.T, st.cnt, st.lens, st.starts, st.ends, st.where, st.posn, region,
                                        sides)
        for j in agents:  # granular 2-opt + or-opt around the gaps
            seeds = sides[:ns][st.where[sides[:ns]] == j]
            if seeds.size and st.cnt[j] >= 3:
                g.queue[: seeds.size] = seeds
                g.inq[seeds] = True
                gk.local_search_nb(g.geo, g.nbr, st.T, st.cnt, st.lens, st.caps, st.starts, st.ends, st.where,
                                   st.posn, int(j), g.queue, seeds.size, g.inq, 4 * int(st.cnt[j]))
        near = g.nbr[region].ravel()
        near = near[near >= 0]
        cand = np.unique(np.concatenate([region, near[st.where[near] < 0]]))
        g.hsize[0] = 0
        gk.push_nodes_nb(g.geo, g.nbr, st.T, st.cnt, st.lens, st.caps, st.starts, st.ends, st.where, st.posn,
                         st.rewards, g.ratio, g.ver, g.aver, g.hk, g.hn, g.hv, g.hsize, cand,
                         np.asarray(agents, dtype=np.int64))
        g.drain(st, deadline)
        reward = st.reward()
        length = float(st.lens.sum())
        tol = 1e-9 * max(1.0, abs(self.reward))
        better = reward > self.reward + tol or (reward >= self.reward - tol and length < self.length - 1e-12)
        touched = np.flatnonzero((st.lens != self.best.lens) | (st.cnt != self.best.cnt))
        if better:
            for j in touched:
                n = int(st.cnt[j])
                self.best.T[j, :n] = st.T[j, :n]
            self.best.cnt[touched] = st.cnt[touched]
            self.best.lens[touched] = st.lens[touched]
            improved = reward > self.reward + tol
            self.reward, self.length = reward, length
            return improved
        D = st.D
        for j in touched:  # restore the touched tours
            st.where[st.T[j, : st.cnt[j]] - D] = -1
        for j in touched:
            n = int(self.best.cnt[j])
            st.T[j, :n] = self.best.T[j, :n]
            nodes = st.T[j, :n] - D
            st.where[nodes] = j
            st.posn[nodes] = np.arange(n)
        st.cnt[touched] = self.best.cnt[touched]
        st.lens[touched] = self.best.lens[touched]
        return False


def run(instance: Instance, *, time_limit: float | None, seed: int, **params: Any) -> Outcome:
    """Backend of ``method="city"`` (see the module docstring)."""
    from mssbcr.bounds import knapsack_bound

    t0 = time.perf_counter()
    p = CityParams.from_kwargs(**params)
    deadline = None if time_limit is None else t0 + time_limit
    # leave room for the checker, the bound and the solution's conversion at the end
    inner = None if deadline is None else deadline - min(0.05 * time_limit, 0.5)
    g = Granular(instance, p.neighbours)
    st = g.empty_state()
    steps, timed_out, _ = g.fill(st, inner)
    incumbents = [(time.perf_counter() - t0, st.reward())]
    construct_s = time.perf_counter() - t0
    iterations = p.iterations
    if iterations is None:
        iterations = DEFAULT_ITERATIONS if deadline is None else None
    done = improved = 0
    search = _Search(g, st, np.random.default_rng(seed), p.region) if instance.num_nodes else None
    while search is not None and not timed_out and (iterations is None or done < iterations):
        if inner is not None and time.perf_counter() >= inner:
            break
        if search.step(inner):
            improved += 1
            incumbents.append((time.perf_counter() - t0, search.reward))
        done += 1
    bound = knapsack_bound(instance)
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
