"""The granular search state: insertion and its rounds without a dense matrix (city scale).

A :class:`GranularState` holds the tours as location indices (``T[j, :cnt[j]]``), their lengths, and for
every node the agent serving it (``where``, -1 if none) and its position (``posn``). The kernels are in
:mod:`solvers.routing.granular`; this module runs them in rounds between checks of the deadline:

1. lazy cost-benefit insertion from a heap (:func:`~solvers.routing.granular.fill_nb`); with ``ls_moves > 0``
   the changed tour is re-optimised after every insertion too (off by default: :data:`LS_MOVES`);
2. when the heap runs empty: 2-opt + or-opt every tour that changed (the shorter tours may fit more), push
   every node that fits again, and go on until a round inserts nothing; once the candidate positions run
   dry, a full sweep of every tour position (:meth:`Granular.far_sweep`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from mssbcr import Instance, Solution
from solvers.routing import granular as gk

from ._local_search import caps_for

#: Full sweeps (every unvisited node against every tour position) once the candidate positions ran dry.
FAR_SWEEPS = 3

#: A full sweep costs about (unvisited x served) position checks; above this many it is skipped (at 10,000
#: sites it found nothing in the measured runs, where the tours fill their budgets, and cost 0.3 s each).
FAR_SWEEP_WORK = 20_000_000

#: Pops per compiled call between two checks of the deadline.
POPS_PER_CHECK = 4096

#: Tours up to this many nodes are re-optimised by the kernel's dense 2-opt + or-opt (on their own small
#: matrix), longer ones by granular moves: once per round, and after every insertion when LS_MOVES > 0.
IMPROVE_MAX = 30

#: Granular moves after one insertion, at most.
LS_MOVES = 0


@dataclass
class GranularState:
    """Tours and their bookkeeping (arrays edited in place by the kernels)."""

    T: np.ndarray  # (M, N) int64 location indices
    cnt: np.ndarray  # (M,) int64
    lens: np.ndarray  # (M,) float64
    where: np.ndarray  # (N,) int64 agent or -1
    posn: np.ndarray  # (N,) int64 position in its tour
    caps: np.ndarray  # (M,) float64 length caps
    starts: np.ndarray
    ends: np.ndarray
    rewards: np.ndarray
    D: int

    def to_solution(self) -> Solution:
        return Solution([(self.T[j, : self.cnt[j]] - self.D).tolist() for j in range(self.cnt.shape[0])])

    def reward(self) -> float:
        return float(self.rewards[self.where >= 0].sum())

    def arrays(self) -> tuple[np.ndarray, ...]:
        """The kernels' state tuple ``(T, cnt, lens, caps, starts, ends, where, posn, rewards)``."""
        return (self.T, self.cnt, self.lens, self.caps, self.starts, self.ends, self.where, self.posn, self.rewards)

    def copy(self) -> GranularState:
        return GranularState(
            self.T.copy(),
            self.cnt.copy(),
            self.lens.copy(),
            self.where.copy(),
            self.posn.copy(),
            self.caps,
            self.starts,
            self.ends,
            self.rewards,
            self.D,
        )


class Granular:
    """The space, reverse candidate lists and heap of one instance, and the rounds of insertion."""

    def __init__(
        self,
        instance: Instance,
        k: int = gk.DEFAULT_K,
        *,
        ratio: int = gk.RATIO_REWARD_PER_LENGTH,
        improve_max: int = IMPROVE_MAX,
        ls_moves: int = LS_MOVES,
    ) -> None:
        self.instance = instance
        self.nbr, self.geo = gk.make_space(instance, k)
        self.rptr, self.ridx = gk.reverse_lists(self.nbr)
        self.ratio = int(ratio)
        self.improve_max = int(improve_max)
        N = instance.num_nodes
        rdeg = int(np.diff(self.rptr).max()) if N else 0
        self.ls_moves = int(ls_moves)
        size = max(8 * N, 1024) + 64 * (rdeg + 1)
        self.hk = np.empty(size, dtype=np.float64)
        self.hn = np.empty(size, dtype=np.int64)
        self.hv = np.empty(size, dtype=np.int64)
        self.hsize = np.zeros(2, dtype=np.int64)  # size, overflow flag
        self.queue = np.empty(N + 1, dtype=np.int64)
        self.inq = np.zeros(N, dtype=np.bool_)
        self.ver = np.zeros(N, dtype=np.int64)
        self.nkey = np.full(N, -np.inf)
        self.far = np.full((N, 5), -1, dtype=np.int64)
        self._improved: tuple[np.ndarray, np.ndarray] | None = None  # lens, cnt after the last improve_all
        self.aver = np.zeros(instance.num_agents, dtype=np.int64)

    def empty_state(self) -> GranularState:
        inst = self.instance
        M, N = inst.num_agents, inst.num_nodes
        return GranularState(
            T=np.zeros((M, max(N, 1)), dtype=np.int64),
            cnt=np.zeros(M, dtype=np.int64),
            lens=np.zeros(M),
            where=np.full(N, -1, dtype=np.int64),
            posn=np.zeros(N, dtype=np.int64),
            caps=caps_for(inst),
            starts=np.asarray(inst.starts, dtype=np.int64),
            ends=np.asarray(inst.ends, dtype=np.int64),
            rewards=np.asarray(inst.rewards, dtype=np.float64),
            D=inst.num_depots,
        )

    def state_from(self, solution: Solution) -> GranularState:
        st = self.empty_state()
        for j, tour in enumerate(solution.tours):
            n = len(tour)
            st.T[j, :n] = np.asarray(tour, dtype=np.int64) + st.D
            st.cnt[j] = n
            st.where[list(tour)] = j
            st.posn[list(tour)] = np.arange(n)
            st.lens[j] = gk.tour_len_nb(self.geo, st.starts[j], st.ends[j], st.T, j, n)
        return st

    def grow(self) -> None:
        size = 2 * self.hk.shape[0]
        for name in ("hk", "hn", "hv"):
            old = getattr(self, name)
            new = np.empty(size, dtype=old.dtype)
            new[: self.hsize[0]] = old[: self.hsize[0]]
            setattr(self, name, new)

    def heap(self) -> tuple[np.ndarray, ...]:
        """The kernels' heap tuple ``(ver, nkey, aver, far, hk, hn, hv, hsize)`` (built anew: :meth:`grow`
        replaces the heap arrays)."""
        return (self.ver, self.nkey, self.aver, self.far, self.hk, self.hn, self.hv, self.hsize)

    def push_all(self, st: GranularState) -> int:
        return int(gk.push_all_nb(self.geo, self.nbr, st.arrays(), self.heap(), self.ratio))

    def drain(self, st: GranularState, deadline: float | None) -> tuple[int, bool]:
        """Insert from the heap until it is empty or the deadline passes: ``(insertions, stopped_by_time)``."""
        total = 0
        while True:
            if deadline is not None and time.perf_counter() >= deadline:
                return total, True
            got, code = gk.fill_nb(
                self.geo,
                self.nbr,
                self.rptr,
                self.ridx,
                st.arrays(),
                self.heap(),
                self.ratio,
                self.improve_max,
                self.ls_moves,
                POPS_PER_CHECK,
            )
            total += int(got)
            if code == 0:
                return total, False
            if code == 2:  # the heap overflowed: grow it and push every node again
                self.grow()
                self.hsize[1] = 0
                self.push_all(st)

    def improve_all(self, st: GranularState, deadline: float | None, agents=None) -> int:
        """Re-optimise every tour that changed since the last call (or those of ``agents``): the kernel's dense
        2-opt + or-opt up to ``improve_max`` nodes, granular moves around every node beyond; returns how many
        tours changed. (A tour this left as it was is a local optimum of these moves: it is skipped until it
        changes.)"""
        changed = 0
        D = st.D
        if agents is None:
            last = self._improved
            agents = (
                range(st.cnt.shape[0])
                if last is None or last[0].shape != st.lens.shape
                else np.flatnonzero((st.lens != last[0]) | (st.cnt != last[1]))
            )
        for j in agents:
            n = int(st.cnt[j])
            if n < 3:
                continue
            if deadline is not None and time.perf_counter() >= deadline:
                break
            if n <= self.improve_max:
                changed += bool(
                    gk.improve_tour_nb(
                        self.geo, self.nbr, st.T, st.cnt, st.lens, st.starts, st.ends, int(j), -1, st.posn
                    )
                )
                continue
            nodes = st.T[j, :n] - D
            self.queue[:n] = nodes
            self.inq[nodes] = True
            moves = gk.local_search_nb(
                self.geo,
                self.nbr,
                st.T,
                st.cnt,
                st.lens,
                st.caps,
                st.starts,
                st.ends,
                st.where,
                st.posn,
                int(j),
                self.queue,
                n,
                self.inq,
                50 * n,
            )
            changed += bool(moves)
        self._improved = (st.lens.copy(), st.cnt.copy())
        return changed

    def far_sweep(self, st: GranularState) -> int:
        """Push every unvisited node's best position over all tours where it beats its candidate positions
        (:func:`~solvers.routing.granular.far_sweep_nb`); returns how many."""
        return int(gk.far_sweep_nb(self.geo, st.arrays(), self.heap(), self.ratio))

    def fill(self, st: GranularState, deadline: float | None, max_rounds: int = 8) -> tuple[int, bool, int]:
        """Rounds of insertion until a round inserts nothing: ``(insertions, stopped_by_time, rounds)``.

        A round pushes every node, inserts from the heap and re-optimises the tours; once a round inserts
        nothing from the candidate positions, a full sweep (:meth:`far_sweep`, at most :data:`FAR_SWEEPS`
        times, and only while it costs at most :data:`FAR_SWEEP_WORK` checks) offers each unvisited node its best
        position over all tours, and the rounds go on."""
        total = 0
        rounds = 0
        sweeps = 0
        while rounds < max_rounds + sweeps:
            rounds += 1
            pushed = self.push_all(st)
            got, timed_out = self.drain(st, deadline) if pushed else (0, False)
            total += got
            if timed_out:
                return total, True, rounds
            changed = self.improve_all(st, deadline)
            if got == 0 and not changed:
                served = int(st.cnt.sum())
                work = served * (st.where.shape[0] - served)
                if sweeps >= FAR_SWEEPS or work > FAR_SWEEP_WORK or not self.far_sweep(st):
                    break
                sweeps += 1
                got, timed_out = self.drain(st, deadline)
                total += got
                if timed_out:
                    return total, True, rounds
                self.improve_all(st, deadline)
        return total, bool(deadline is not None and time.perf_counter() >= deadline), rounds
