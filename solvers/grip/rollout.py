"""Stages III-IV: from a node-to-agent assignment to feasible tours (numba).

Given an assignment ``assign (N,)`` (agent index per node, ``-1`` = unassigned):

- **Stage III** (per agent): a tour through its assigned nodes with the routing kernel (cheapest insertion,
  then 2-opt + or-opt when ``improve``), then *bi-criteria pruning* while the tour is over budget
  (Algorithm 1): for each node ``v`` of the tour, ``dL`` = length saved by shortcutting it (the whole length
  if it is the only node) and ``dR = r_v``; the node with the largest score is removed.

  * ``pruning="intended"`` (default): ``delta = alpha * dL / L + (1 - alpha) * (1 - dR / R)`` -- prefer
    nodes that save much length and cost little reward, which is what the text says the heuristic does
    ("removal of nodes that contribute least in terms of information per unit path cost").
  * ``pruning="printed"``: ``delta = alpha * (1 - dL / L) + (1 - alpha) * dR / R`` exactly as printed in
    Algorithm 1; with argmax it removes the node of *largest* reward and *smallest* saving, contradicting
    the text. Kept to measure it.
  * ``pruning="ratio"`` (extension): remove the node of largest ``dL / r_v`` (least reward per unit of
    length saved; zero-reward nodes first). Unlike the additive score it does not let ``1 - dR / R``
    dominate on long tours, where every ``dL / L`` is tiny.

  ``L`` and ``R`` are the current tour's length and reward (``dR / R = 0`` when ``R = 0``). After a removal
  the length is recomputed exactly; with ``reoptimize`` (extension) the tour is first re-improved by 2-opt +
  or-opt.
- **Stage IV** (Algorithm 2, ``reinsert``): over all unassigned nodes ``u``, all agents ``j`` and all
  insertion points, insert the move with the largest ``gamma = phi_u / dL`` (eq. 18-19) that keeps
  ``L_j + dL <= B_j``; repeat until none fits. ``gamma > 0`` is required (``gamma* = 0`` initially), so
  zero-reward nodes are never inserted; ``dL <= 0`` (possible on non-metric matrices) counts as an infinite
  ratio. The best insertion of every (agent, node) pair is cached; after an insertion of ``x`` between
  ``a`` and ``b`` only the changed agent's row is updated, by comparing the two new edges ``(a, x)``,
  ``(x, b)`` (a full rescan of that tour only for the nodes whose best edge was ``(a, b)``), so a round
  costs about ``O(M N)``. With
  ``reoptimize`` the changed tour is re-improved after each insertion (it may get shorter, so more may fit).

- **Polish** (extension, ``polish = K > 0``): every constructed tour gets ``K`` kicks of the kernel's iterated
  local search before pruning (2-opt + or-opt stop about 4 % above LKH-3 at 50 nodes; 30 kicks come within
  0.2 %, ``benchmarks/tsp_lkh.py``), a pruned tour again after its last removal, and after Stage IV every tour
  that gained nodes; while that shortens a tour, Stage IV runs again on the length freed (at most
  :data:`~solvers.grip.stages.POLISH_ROUNDS` times). Kicks are seeded by the agent index, so a rollout stays
  deterministic.

- **Stage V** (extension, ``exchange``): after Stage IV, each unvisited node (largest reward first) gets room
  by moving a visited node to another agent's tour, or is swapped in for a visited node of smaller reward, or
  goes in while the tour is pruned of nodes worth less in all (:func:`solvers.grip.exchange._exchange_nb`);
  then Stage IV again on what is left unvisited; with ``polish`` the tours are polished once more after any move.

The kernels: Stage III-IV in :mod:`solvers.grip.stages`, Stage V in :mod:`solvers.grip.exchange`, the
rollout itself (:func:`rollout_nb`, one call taking the instance and the options as two named tuples) here.
All tour primitives (construction, 2-opt/or-opt, insertion costs) come from :mod:`solvers.routing.kernel`.
"""

from __future__ import annotations

from collections import namedtuple
from dataclasses import dataclass
from typing import Any

import numpy as np

from mssbcr.exceptions import InvalidParameterError
from mssbcr.instance import Instance
from mssbcr.params import check_bool, check_choice, check_int
from solvers.routing import kernel as rk
from solvers.routing.kernel import njit_cached

from .exchange import _exchange_nb
from .options import PRUNING_RULES
from .stages import _polish_reinsert_nb, _prune_nb, _reinsert_nb

PRUNING_MODES = {name: code for code, name in enumerate(PRUNING_RULES)}  # the kernels' integer codes


@dataclass(frozen=True)
class RolloutConfig:
    """Stage III-IV options.

    - ``alpha``: the pruning trade-off (paper: 0.7).
    - ``pruning``: ``"intended"`` (default), ``"printed"`` or ``"ratio"`` (see the module docstring).
    - ``improve``: 2-opt + or-opt on each constructed tour (the paper uses "a standard TSP solver").
    - ``reoptimize``: extension -- re-improve a tour after every pruning removal and every reinsertion.
    - ``reinsert``: run Stage IV.
    - ``polish``: extension -- kicks of the routing kernel's iterated local search
      (:func:`~solvers.routing.kernel.perturb_route_nb`) on every tour before pruning and after Stage IV, with
      Stage IV run again on the length it frees (0 = off, the paper's pipeline).
    - ``exchange``: extension -- Stage V after Stage IV (needs ``reinsert``): relocate, swap and 1-for-k moves
      that bring unvisited nodes into the tours where they still fit (see :func:`solvers.grip.exchange._exchange_nb`).
    """

    alpha: float = 0.7
    pruning: str = "intended"
    improve: bool = True
    reoptimize: bool = False
    reinsert: bool = True
    polish: int = 0
    exchange: bool = False

    @classmethod
    def of(cls, options: Any, **fields: Any) -> RolloutConfig:
        """The rollout options of a GRIP parameters or training object (its ``alpha``, ``pruning``,
        ``reoptimize`` and ``polish``), with ``fields`` on top."""
        common = {name: getattr(options, name) for name in ("alpha", "pruning", "reoptimize", "polish")}
        return cls(**{**common, **fields})

    def __post_init__(self) -> None:
        a = self.alpha
        if isinstance(a, bool) or not isinstance(a, int | float) or not 0.0 <= a <= 1.0:
            raise InvalidParameterError(f"alpha must be a number in [0, 1], got {a!r}")
        check_choice("pruning", self.pruning, PRUNING_MODES)
        for name in ("improve", "reoptimize", "reinsert", "exchange"):
            check_bool(name, getattr(self, name))
        check_int("polish", self.polish, 0, 100_000, numpy=True)

    def kernel(self) -> KernelConfig:
        """These options as the kernels take them."""
        return KernelConfig(
            float(self.alpha),
            PRUNING_MODES[self.pruning],
            bool(self.improve),
            bool(self.reoptimize),
            bool(self.reinsert),
            int(self.polish),
            bool(self.exchange),
        )


@dataclass(frozen=True, eq=False)
class InstanceArrays:
    """The numeric view of an instance the numba stages use.

    ``dist (L, L)`` float64 C-contiguous; ``starts``/``ends (M,)`` int64 locations; ``budgets (M,)``;
    ``rew_loc``/``phi_loc (L,)``: reward / potential per location (0 at depots); ``D`` depots, ``N`` nodes.
    """

    dist: np.ndarray
    starts: np.ndarray
    ends: np.ndarray
    budgets: np.ndarray
    rew_loc: np.ndarray
    phi_loc: np.ndarray
    D: int
    N: int

    @property
    def M(self) -> int:
        return int(self.budgets.shape[0])

    def kernel(self) -> KernelInstance:
        """These arrays as the kernels take them."""
        return KernelInstance(self.dist, self.starts, self.ends, self.budgets, self.rew_loc, self.phi_loc, int(self.D))

    @classmethod
    def of(cls, instance: Instance, beta: float = 1.0) -> InstanceArrays:
        D = instance.num_depots
        rew = np.zeros(instance.num_locations)
        rew[D:] = instance.rewards
        return cls(
            dist=np.ascontiguousarray(instance.dist, dtype=np.float64),
            starts=np.ascontiguousarray(instance.starts, dtype=np.int64),
            ends=np.ascontiguousarray(instance.ends, dtype=np.int64),
            budgets=np.ascontiguousarray(instance.budgets, dtype=np.float64),
            rew_loc=rew,
            phi_loc=beta * rew,
            D=D,
            N=instance.num_nodes,
        )


KernelInstance = namedtuple("KernelInstance", ["dist", "starts", "ends", "budgets", "rew_loc", "phi_loc", "D"])
#: A :class:`RolloutConfig` as the kernels take it (:meth:`RolloutConfig.kernel`).
KernelConfig = namedtuple("KernelConfig", ["alpha", "mode", "improve", "reoptimize", "reinsert", "polish", "exchange"])


@njit_cached
def _stage_iii_nb(k, assign, o, routes, ms, lengths, pool):
    """Stage III for every agent: its assigned nodes toured (cheapest insertion, improved or polished) and
    pruned to its budget; the unassigned and the pruned locations into ``pool``. Returns their number."""
    M = k.budgets.shape[0]
    N = assign.shape[0]
    n_pool = 0
    for i in range(N):
        if assign[i] < 0:
            pool[n_pool] = k.D + i
            n_pool += 1
    for j in range(M):
        locs = k.D + np.flatnonzero(assign == j)
        n = locs.shape[0]
        routes[j, 0] = k.starts[j]
        if n == 0:
            routes[j, 1] = k.ends[j]
            ms[j] = 2
            lengths[j] = 0.0
            continue
        routes[j, 1 : n + 1] = rk.build_tour_nb(k.dist, k.starts[j], k.ends[j], locs, rk.CHEAPEST)[:n]
        routes[j, n + 1] = k.ends[j]
        m = n + 2
        if o.polish > 0:  # improves first, then kicks
            rk.perturb_route_nb(k.dist, routes[j], m, o.polish, j)
        elif o.improve and n > 1:
            rk.improve_route_nb(k.dist, routes[j], m, -1)
        m0 = m
        m, L, n_pool = _prune_nb(
            k.dist, routes[j], m, k.rew_loc, k.budgets[j], o.alpha, o.mode, o.reoptimize, pool, n_pool
        )
        if o.polish > 0 and m < m0:
            rk.perturb_route_nb(k.dist, routes[j], m, o.polish, j)
            L = rk.route_length_nb(k.dist, routes[j], m)
        ms[j] = m
        lengths[j] = L
    return n_pool


@njit_cached
def rollout_nb(k, assign, o, routes, ms, lengths):
    """Stages III-V for one assignment ``assign (N,)`` of the instance ``k`` (:data:`KernelInstance`) under
    the options ``o`` (:data:`KernelConfig`); fills ``routes (M, N+2)``, ``ms (M,)`` (route sizes, depots
    included) and ``lengths (M,)``; returns the total reward."""
    M = k.budgets.shape[0]
    N = assign.shape[0]
    pool = np.empty(N, dtype=np.int64)
    n_pool = _stage_iii_nb(k, assign, o, routes, ms, lengths, pool)
    if o.reinsert and n_pool > 0:
        before = ms.copy() if o.polish > 0 else ms  # the route sizes before Stage IV (polish only)
        _reinsert_nb(k.dist, routes, ms, lengths, k.budgets, k.phi_loc, pool, n_pool, o.reoptimize)
        if o.polish > 0:
            _polish_reinsert_nb(
                k.dist, routes, ms, lengths, k.budgets, k.phi_loc, pool, n_pool, o.reoptimize, o.polish, before
            )
    if o.exchange and o.reinsert and n_pool > 0:
        again = np.zeros(M, dtype=np.int64)  # every tour may have changed: polish them all
        visited = np.zeros(k.dist.shape[0], dtype=np.bool_)
        for j in range(M):
            for t in range(1, ms[j] - 1):
                visited[routes[j, t]] = True
        moved = _exchange_nb(k.dist, routes, ms, lengths, k.budgets, k.rew_loc, k.phi_loc, visited, o.reoptimize)
        if moved > 0 and o.polish > 0:
            every = np.arange(k.D, k.D + N, dtype=np.int64)  # a node swapped out may have been assigned
            _polish_reinsert_nb(
                k.dist, routes, ms, lengths, k.budgets, k.phi_loc, every, N, o.reoptimize, o.polish, again
            )
    total = 0.0
    for j in range(M):
        for t in range(1, ms[j] - 1):
            total += k.rew_loc[routes[j, t]]
    return total


@njit_cached
def rollout_many_nb(k, assigns, o):
    """``rollout_nb`` for each row of ``assigns (S, N)``; returns the rewards ``(S,)``."""
    S = assigns.shape[0]
    M = k.budgets.shape[0]
    N = assigns.shape[1]
    out = np.empty(S)
    routes = np.empty((M, N + 2), dtype=np.int64)
    ms = np.empty(M, dtype=np.int64)
    lengths = np.empty(M)
    for s in range(S):
        out[s] = rollout_nb(k, assigns[s], o, routes, ms, lengths)
    return out


# ---------------------------------------------------------------------------------------------- Python API
def _check_assign(arr: InstanceArrays, assign: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(assign, dtype=np.int64)
    if a.shape[-1] != arr.N:
        raise InvalidParameterError(f"assign must have one entry per node ({arr.N}), got shape {a.shape}")
    if a.size and (a.min() < -1 or a.max() >= arr.M):
        raise InvalidParameterError(f"assign entries must be agent indices in [-1, {arr.M - 1}]")
    return a


def rollout_rewards(arr: InstanceArrays, assigns: np.ndarray, cfg: RolloutConfig) -> np.ndarray:
    """Total reward after stages III-IV for each assignment row of ``assigns (S, N)`` -> ``(S,)``."""
    a = _check_assign(arr, assigns)
    if a.ndim != 2:
        raise InvalidParameterError(f"assigns must be 2-D (S, N), got shape {a.shape}")
    return rollout_many_nb(arr.kernel(), a, cfg.kernel())


def rollout_tours(
    arr: InstanceArrays, assign: np.ndarray, cfg: RolloutConfig
) -> tuple[list[list[int]], np.ndarray, float]:
    """Stages III-IV for one assignment ``(N,)`` -> ``(tours of node indices, lengths (M,), reward)``."""
    a = _check_assign(arr, assign)
    M, N = arr.M, arr.N
    routes = np.empty((M, N + 2), dtype=np.int64)
    ms = np.empty(M, dtype=np.int64)
    lengths = np.empty(M)
    reward = rollout_nb(arr.kernel(), a, cfg.kernel(), routes, ms, lengths)
    tours = [[int(v) - arr.D for v in routes[j, 1 : ms[j] - 1]] for j in range(M)]
    return tours, lengths.copy(), float(reward)
