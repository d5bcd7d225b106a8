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
  :data:`POLISH_ROUNDS` times). Kicks are seeded by the agent index, so a rollout stays deterministic.

- **Stage V** (extension, ``exchange``): after Stage IV, each unvisited node (largest reward first) gets room
  by moving a visited node to another agent's tour, or is swapped in for a visited node of smaller reward, or
  goes in while the tour is pruned of nodes worth less in all (:func:`_exchange_nb`); then Stage IV again on
  what is left unvisited; with ``polish`` the tours are polished once more after any move.

All tour primitives (construction, 2-opt/or-opt, insertion costs) come from :mod:`solvers.routing.kernel`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from mssbcr.exceptions import InvalidParameterError
from mssbcr.instance import Instance
from mssbcr.params import check_bool, check_choice, check_int
from solvers.routing import kernel as rk
from solvers.routing.kernel import njit_cached

from .options import PRUNING_RULES

PRUNING_MODES = {name: code for code, name in enumerate(PRUNING_RULES)}  # the kernels' integer codes
#: Most Stage IV re-runs after polishing (each only while polishing freed length and Stage IV inserted).
POLISH_ROUNDS = 3
#: Most passes of Stage V's exchanges (each only while the previous one swapped).
EXCHANGE_PASSES = 5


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
      that bring unvisited nodes into the tours where they still fit (see :func:`_exchange_nb`).
    """

    alpha: float = 0.7
    pruning: str = "intended"
    improve: bool = True
    reoptimize: bool = False
    reinsert: bool = True
    polish: int = 0
    exchange: bool = False

    def __post_init__(self) -> None:
        a = self.alpha
        if isinstance(a, bool) or not isinstance(a, int | float) or not 0.0 <= a <= 1.0:
            raise InvalidParameterError(f"alpha must be a number in [0, 1], got {a!r}")
        check_choice("pruning", self.pruning, PRUNING_MODES)
        for name in ("improve", "reoptimize", "reinsert", "exchange"):
            check_bool(name, getattr(self, name))
        check_int("polish", self.polish, 0, 100_000, numpy=True)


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


# ---------------------------------------------------------------------------------------------- numba core
@njit_cached
def _prune_nb(dist, route, m, rew_loc, budget, alpha, mode, reoptimize, removed, n_removed):
    """Algorithm 1 on ``route[:m]`` in place; removed locations are appended to ``removed``.

    Returns ``(m, L, n_removed)``."""
    L = rk.route_length_nb(dist, route, m)
    while L > budget and m > 2:
        R = 0.0
        for p in range(1, m - 1):
            R += rew_loc[route[p]]
        best = -np.inf
        best_p = 1
        for p in range(1, m - 1):
            if m == 3:
                dL = L
            else:
                a = route[p - 1]
                x = route[p]
                b = route[p + 1]
                dL = dist[a, x] + dist[x, b] - dist[a, b]
            fl = dL / L if L > 0 else 0.0
            fr = rew_loc[route[p]] / R if R > 0 else 0.0
            if mode == 0:
                score = alpha * fl + (1.0 - alpha) * (1.0 - fr)
            elif mode == 1:
                score = alpha * (1.0 - fl) + (1.0 - alpha) * fr
            else:
                score = dL / max(rew_loc[route[p]], 1e-300)
            if score > best:
                best = score
                best_p = p
        removed[n_removed] = route[best_p]
        n_removed += 1
        for t in range(best_p, m - 1):
            route[t] = route[t + 1]
        m -= 1
        if reoptimize and m > 3:
            rk.improve_route_nb(dist, route, m, -1)
        L = rk.route_length_nb(dist, route, m)
    return m, L, n_removed


@njit_cached
def _reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, pool, n_pool, reoptimize):
    """Algorithm 2 over ``pool[:n_pool]`` (locations); routes updated in place. Returns the count inserted."""
    M = routes.shape[0]
    cost = np.empty((M, n_pool))
    pos = np.empty((M, n_pool), dtype=np.int64)
    alive = np.ones(n_pool, dtype=np.bool_)
    for j in range(M):
        m = ms[j]
        for u in range(n_pool):
            p, c = rk.best_insertion_nb(dist, routes[j, 0], routes[j, m - 1], routes[j, 1:], m - 2, pool[u])
            pos[j, u] = p
            cost[j, u] = c
    inserted = 0
    while True:
        best = 0.0
        bj = -1
        bu = -1
        for j in range(M):
            slack = budgets[j] - lengths[j]
            for u in range(n_pool):
                if not alive[u]:
                    continue
                c = cost[j, u]
                if c > slack:
                    continue
                phi = phi_loc[pool[u]]
                if phi <= 0.0:
                    continue
                g = np.inf if c <= 0.0 else phi / c
                if g > best:
                    best = g
                    bj = j
                    bu = u
        if bj < 0:
            break
        m = ms[bj]
        q = pos[bj, bu]  # tour position: between route[q] and route[q + 1]
        x = pool[bu]
        for t in range(m, q + 1, -1):
            routes[bj, t] = routes[bj, t - 1]
        routes[bj, q + 1] = x
        m += 1
        ms[bj] = m
        alive[bu] = False
        inserted += 1
        changed = False
        if reoptimize and m > 3:
            changed = rk.improve_route_nb(dist, routes[bj], m, -1) > 0
        lengths[bj] = rk.route_length_nb(dist, routes[bj], m)
        a = routes[bj, q]
        b = routes[bj, q + 2]
        for u in range(n_pool):
            if not alive[u]:
                continue
            y = pool[u]
            if changed or pos[bj, u] == q:
                # the best edge of u was broken (or the tour was re-optimised): rescan the tour
                pp, c = rk.best_insertion_nb(dist, routes[bj, 0], routes[bj, m - 1], routes[bj, 1:], m - 2, y)
                pos[bj, u] = pp
                cost[bj, u] = c
            else:  # only the two new edges (a, x) and (x, b) can beat the old best
                pos[bj, u], cost[bj, u] = rk.insertion_after_insert_nb(
                    dist, a, x, b, q, y, pos[bj, u], cost[bj, u], False
                )
    return inserted


@njit_cached
def _polish_reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, pool, n_pool, reoptimize, polish, before):
    """Polish every tour that Stage IV grew (``ms > before``), then run Stage IV again on the nodes of
    ``pool[:n_pool]`` still unvisited; repeat while a tour got shorter and Stage IV inserted (at most
    :data:`POLISH_ROUNDS` times). ``before`` is updated in place."""
    M = routes.shape[0]
    L = dist.shape[0]
    rest = np.empty(n_pool, dtype=np.int64)
    for _ in range(POLISH_ROUNDS):
        shorter = False
        for j in range(M):
            if ms[j] > before[j]:
                rk.perturb_route_nb(dist, routes[j], ms[j], polish, j)
                new = rk.route_length_nb(dist, routes[j], ms[j])
                if new < lengths[j]:
                    shorter = True
                lengths[j] = new
            before[j] = ms[j]
        if not shorter:
            return
        on = np.zeros(L, dtype=np.bool_)
        for j in range(M):
            for t in range(1, ms[j] - 1):
                on[routes[j, t]] = True
        n_rest = 0
        for u in range(n_pool):
            if not on[pool[u]]:
                rest[n_rest] = pool[u]
                n_rest += 1
        if n_rest == 0 or _reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, rest, n_rest, reoptimize) == 0:
            return


@njit_cached
def _insert_prune_nb(dist, r, m, length, u, e, budget, rew_loc, out, removed):
    """``r[:m]`` with ``u`` inserted after position ``e`` into ``out``, then the node (other than ``u``) of
    least reward per unit of length saved removed while the tour is over ``budget``; stops once the removed
    reward reaches ``u``'s. Returns ``(m, length, removed reward, n_removed)`` of ``out``."""
    n = 0
    for t in range(m):
        out[n] = r[t]
        n += 1
        if t == e:
            out[n] = u
            n += 1
    length += dist[r[e], u] + dist[u, r[e + 1]] - dist[r[e], r[e + 1]]
    lost = 0.0
    k = 0
    while length > budget and n > 3 and lost < rew_loc[u]:
        best = -np.inf
        bp = -1
        for p in range(1, n - 1):
            x = out[p]
            if x == u:
                continue
            dL = dist[out[p - 1], x] + dist[x, out[p + 1]] - dist[out[p - 1], out[p + 1]]
            score = dL / max(rew_loc[x], 1e-300)
            if score > best:
                best = score
                bp = p
        if bp < 0:
            break
        x = out[bp]
        length -= dist[out[bp - 1], x] + dist[x, out[bp + 1]] - dist[out[bp - 1], out[bp + 1]]
        lost += rew_loc[x]
        removed[k] = x
        k += 1
        for t in range(bp, n - 1):
            out[t] = out[t + 1]
        n -= 1
    return n, length, lost, k


@njit_cached
def _top3_nb(dist, r, m, u):
    """The three cheapest edges ``t`` of ``r[:m]`` (between ``r[t]`` and ``r[t + 1]``) to insert ``u`` into:
    ``(c1, e1, c2, e2, c3, e3)``, costs ascending (``e = -1``, ``c = inf`` where the tour has fewer edges)."""
    c1 = np.inf
    c2 = np.inf
    c3 = np.inf
    e1 = -1
    e2 = -1
    e3 = -1
    for t in range(m - 1):
        c = dist[r[t], u] + dist[u, r[t + 1]] - dist[r[t], r[t + 1]]
        if c < c1:
            c3, e3 = c2, e2
            c2, e2 = c1, e1
            c1, e1 = c, t
        elif c < c2:
            c3, e3 = c2, e2
            c2, e2 = c, t
        elif c < c3:
            c3, e3 = c, t
    return c1, e1, c2, e2, c3, e3


@njit_cached
def _without_nb(dist, r, p, u, c1, e1, c2, e2, c3, e3):
    """Length change of ``r`` when ``r[p]`` is shortcut and ``u`` inserted at its cheapest place of the
    shortened tour: ``(delta, e)``, ``e = -1`` when ``u`` takes ``r[p]``'s place, else the edge of ``r``."""
    a = r[p - 1]
    v = r[p]
    b = r[p + 1]
    ins = dist[a, u] + dist[u, b] - dist[a, b]
    e = -1
    if e1 >= 0 and e1 != p - 1 and e1 != p:
        if c1 < ins:
            ins, e = c1, e1
    elif e2 >= 0 and e2 != p - 1 and e2 != p:
        if c2 < ins:
            ins, e = c2, e2
    elif e3 >= 0 and e3 != p - 1 and e3 != p:
        if c3 < ins:
            ins, e = c3, e3
    return ins - (dist[a, v] + dist[v, b] - dist[a, b]), e


@njit_cached
def _replace_nb(r, m, p, u, e, tmp):
    """``r[:m]`` with ``r[p]`` removed and ``u`` inserted after ``r[e]`` (``e = -1``: at ``p``), in place."""
    if e < 0:
        r[p] = u
        return
    n = 0
    for t in range(m):
        if t != p:
            tmp[n] = r[t]
            n += 1
        if t == e:
            tmp[n] = u
            n += 1
    for t in range(m):
        r[t] = tmp[t]


@njit_cached
def _movable_nb(dist, routes, ms, lengths, budgets, tour_of, cost, movable, changed, n_changed):
    """``movable[x]``: visited location ``x`` fits into another agent's tour as the tours are now.

    ``cost[x, k]`` caches the cheapest insertion of ``x`` into tour ``k``; with ``n_changed < 0`` it is
    computed in full, else only for the tours ``changed[:n_changed]`` (every node's entry for them, and every
    entry of the nodes now in them), which is what a move changes. ``tour_of`` is refreshed."""
    M = routes.shape[0]
    L = dist.shape[0]
    was = tour_of.copy()
    tour_of[:] = -1
    for j in range(M):
        for t in range(1, ms[j] - 1):
            tour_of[routes[j, t]] = j
    hit = np.zeros(M, dtype=np.bool_)
    for i in range(max(n_changed, 0)):
        hit[changed[i]] = True
    for x in range(L):
        j = tour_of[x]
        movable[x] = False
        if j < 0:
            continue
        full = n_changed < 0 or hit[j] or was[x] != j
        for k in range(M):
            if k == j or not (full or hit[k]):
                continue
            _, c = rk.best_insertion_nb(dist, routes[k, 0], routes[k, ms[k] - 1], routes[k, 1:], ms[k] - 2, x)
            cost[x, k] = c
        for k in range(M):
            if k != j and cost[x, k] <= budgets[k] - lengths[k]:
                movable[x] = True
                break


@njit_cached
def _settle_nb(dist, r, m_old, m_new, backup, budget, reoptimize):
    """Finish a move on tour ``r`` (now ``m_new`` entries; ``backup[:m_old]`` is the tour before it):
    re-improve with ``reoptimize``, measure exactly, and restore the backup if rounding in the incremental
    lengths put the tour over ``budget``. Returns the new length, or ``-1.0`` if the move was undone."""
    if reoptimize and m_new > 3:
        rk.improve_route_nb(dist, r, m_new, -1)
    new = rk.route_length_nb(dist, r, m_new)
    if new > budget:
        r[:m_old] = backup[:m_old]
        return -1.0
    return new


@njit_cached
def _unvisited_nb(visited, phi_loc, pool):
    """The unvisited locations of positive ``phi`` into ``pool``, in index order; returns how many."""
    n = 0
    for x in range(visited.shape[0]):
        if not visited[x] and phi_loc[x] > 0.0:
            pool[n] = x
            n += 1
    return n


@njit_cached
def _exchange_nb(dist, routes, ms, lengths, budgets, rew_loc, phi_loc, visited, reoptimize):
    """Stage V (extension): make room for unvisited nodes, or swap them in for visited ones of less reward.

    Unvisited nodes ``u`` with ``phi > 0`` are taken by decreasing reward; for each, in this order:

    1. *relocate*: a visited ``v`` moves to another agent's tour where it fits (cheapest place), and ``u``
       takes its cheapest place in the tour ``v`` left, which must then fit (gain ``r_u``);
    2. *swap*: over every tour and every visited ``v`` with ``r_v < r_u``, the tour with ``v`` shortcut and
       ``u`` at its cheapest place must fit (the three cheapest edges of each tour are kept, so this is
       ``O(m)`` per tour); the largest gain ``r_u - r_v`` is taken (ties: the shorter tour);
    3. *1-for-k*: where no single swap fits, ``u`` goes in at its cheapest place of each tour and the tour is
       pruned by the ratio rule until it fits (:func:`_insert_prune_nb`); the tour that loses the least
       reward is taken if it loses less than ``r_u``.

    After each pass Stage IV runs on the nodes still unvisited (a swapped-out node may fit elsewhere); at
    most :data:`EXCHANGE_PASSES` passes, while a pass changes something. Every move is checked on the exact
    tour lengths (and undone if rounding put a tour over its budget). ``visited (L,)`` is updated in place.
    Returns the number of moves."""
    M = routes.shape[0]
    L = dist.shape[0]
    swaps = 0
    pool = np.empty(L, dtype=np.int64)
    tmp = np.empty(routes.shape[1] + 1, dtype=np.int64)
    out = np.empty(routes.shape[1], dtype=np.int64)
    backup = np.empty(routes.shape[1], dtype=np.int64)
    backup_k = np.empty(routes.shape[1], dtype=np.int64)
    movable = np.zeros(L, dtype=np.bool_)
    tour_of = np.full(L, -1, dtype=np.int64)
    cost = np.empty((L, M))
    changed = np.empty(2, dtype=np.int64)
    for _ in range(EXCHANGE_PASSES):
        n_pool = _unvisited_nb(visited, phi_loc, pool)
        if n_pool == 0:
            return swaps
        order = np.argsort(-rew_loc[pool[:n_pool]], kind="mergesort")
        swapped = False
        n_changed = -1  # every tour may have changed (Stage IV ran): the cache in full
        for k in range(n_pool):
            u = pool[order[k]]
            if visited[u]:
                continue
            if n_changed != 0 and M > 1:
                _movable_nb(dist, routes, ms, lengths, budgets, tour_of, cost, movable, changed, n_changed)
                n_changed = 0
            best_gain = 0.0
            best_len = np.inf
            bj = -1
            bp = -1
            be = -1
            rel_len = np.inf
            rj = -1
            rp = -1
            re = -1
            for j in range(M):
                m = ms[j]
                if m <= 2:
                    continue
                r = routes[j]
                c1, e1, c2, e2, c3, e3 = _top3_nb(dist, r, m, u)
                for p in range(1, m - 1):
                    v = r[p]
                    gain = rew_loc[u] - rew_loc[v]
                    if not movable[v] and (gain <= 0.0 or gain < best_gain):
                        continue
                    delta, e = _without_nb(dist, r, p, u, c1, e1, c2, e2, c3, e3)
                    new = lengths[j] + delta
                    if new > budgets[j]:
                        continue
                    if movable[v] and new < rel_len:
                        rel_len = new
                        rj = j
                        rp = p
                        re = e
                    if gain > 0.0 and gain >= best_gain and (gain > best_gain or new < best_len):
                        best_gain = gain
                        best_len = new
                        bj = j
                        bp = p
                        be = e
            if rj >= 0:  # 1. relocate v, u takes the room
                r = routes[rj]
                m = ms[rj]
                v = r[rp]
                backup[:m] = r[:m]
                _replace_nb(r, m, rp, u, re, tmp)
                bk = -1
                bq = -1
                bc = np.inf
                for kk in range(M):
                    if kk == rj:
                        continue
                    q, c = rk.best_insertion_nb(dist, routes[kk, 0], routes[kk, ms[kk] - 1], routes[kk, 1:],
                                                ms[kk] - 2, v)
                    if c <= budgets[kk] - lengths[kk] and c < bc:
                        bc = c
                        bk = kk
                        bq = q
                done = False
                if bk >= 0:
                    mk = ms[bk]
                    rk_ = routes[bk]
                    backup_k[:mk] = rk_[:mk]
                    for t in range(mk, bq + 1, -1):
                        rk_[t] = rk_[t - 1]
                    rk_[bq + 1] = v
                    if reoptimize:
                        if m > 3:
                            rk.improve_route_nb(dist, r, m, -1)
                        if mk + 1 > 3:
                            rk.improve_route_nb(dist, rk_, mk + 1, -1)
                    len_j = rk.route_length_nb(dist, r, m)
                    len_k = rk.route_length_nb(dist, rk_, mk + 1)
                    if len_j <= budgets[rj] and len_k <= budgets[bk]:
                        lengths[rj] = len_j
                        lengths[bk] = len_k
                        ms[bk] = mk + 1
                        done = True
                    else:
                        rk_[:mk] = backup_k[:mk]
                if done:
                    visited[u] = True
                    swaps += 1
                    swapped = True
                    changed[0] = rj
                    changed[1] = bk
                    n_changed = 2
                    continue
                r[:m] = backup[:m]
                movable[v] = False
            if bj < 0:
                # no single swap: u at its cheapest position, then the tour pruned until it fits (1-for-k)
                for j in range(M):
                    m = ms[j]
                    if m <= 3:
                        continue
                    r = routes[j]
                    e, _ = rk.best_insertion_nb(dist, r[0], r[m - 1], r[1:], m - 2, u)  # after r[e]
                    _, new, lost, _ = _insert_prune_nb(dist, r, m, lengths[j], u, e, budgets[j], rew_loc, tmp, out)
                    gain = rew_loc[u] - lost
                    better = gain > best_gain or (gain == best_gain and new < best_len)
                    if new <= budgets[j] and gain > 0.0 and better:
                        best_gain = gain
                        best_len = new
                        bj = j
                        be = e
                if bj < 0:
                    continue
                r = routes[bj]
                m = ms[bj]
                backup[:m] = r[:m]
                n, _, _, k_out = _insert_prune_nb(dist, r, m, lengths[bj], u, be, budgets[bj], rew_loc, tmp, out)
                for t in range(n):
                    r[t] = tmp[t]
            else:  # 2. swap
                r = routes[bj]
                m = ms[bj]
                backup[:m] = r[:m]
                out[0] = r[bp]
                k_out = 1
                n = m
                _replace_nb(r, m, bp, u, be, tmp)
            new = _settle_nb(dist, r, m, n, backup, budgets[bj], reoptimize)
            if new < 0.0:
                continue
            ms[bj] = n
            lengths[bj] = new
            visited[u] = True
            for t in range(k_out):
                visited[out[t]] = False
            swaps += 1
            swapped = True
            changed[0] = bj
            n_changed = 1
        if not swapped:
            return swaps
        n_pool = _unvisited_nb(visited, phi_loc, pool)
        if n_pool > 0 and _reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, pool, n_pool, reoptimize) > 0:
            for j in range(M):
                for t in range(1, ms[j] - 1):
                    visited[routes[j, t]] = True
    return swaps


@njit_cached
def rollout_nb(
    dist,
    starts,
    ends,
    budgets,
    rew_loc,
    phi_loc,
    D,
    assign,
    alpha,
    mode,
    improve,
    reoptimize,
    reinsert,
    polish,
    exchange,
    routes,
    ms,
    lengths,
):
    """Stages III-IV for one assignment ``assign (N,)``; fills ``routes (M, N+2)``, ``ms (M,)`` (route sizes,
    depots included) and ``lengths (M,)``; returns the total reward. ``polish``: kicks (0 = off);
    ``exchange``: Stage V after Stage IV."""
    M = budgets.shape[0]
    N = assign.shape[0]
    counts = np.zeros(M, dtype=np.int64)
    for i in range(N):
        if assign[i] >= 0:
            counts[assign[i]] += 1
    pool = np.empty(N, dtype=np.int64)
    n_pool = 0
    for i in range(N):
        if assign[i] < 0:
            pool[n_pool] = D + i
            n_pool += 1
    for j in range(M):
        locs = np.empty(counts[j], dtype=np.int64)
        k = 0
        for i in range(N):
            if assign[i] == j:
                locs[k] = D + i
                k += 1
        s = starts[j]
        e = ends[j]
        routes[j, 0] = s
        if k == 0:
            routes[j, 1] = e
            ms[j] = 2
            lengths[j] = 0.0
            continue
        tour = rk.build_tour_nb(dist, s, e, locs, rk.CHEAPEST)
        for t in range(k):
            routes[j, t + 1] = tour[t]
        routes[j, k + 1] = e
        m = k + 2
        if polish > 0:  # improves first, then kicks
            rk.perturb_route_nb(dist, routes[j], m, polish, j)
        elif improve and k > 1:
            rk.improve_route_nb(dist, routes[j], m, -1)
        m0 = m
        m, L, n_pool = _prune_nb(dist, routes[j], m, rew_loc, budgets[j], alpha, mode, reoptimize, pool, n_pool)
        if polish > 0 and m < m0:
            rk.perturb_route_nb(dist, routes[j], m, polish, j)
            L = rk.route_length_nb(dist, routes[j], m)
        ms[j] = m
        lengths[j] = L
    if reinsert and n_pool > 0:
        before = ms.copy() if polish > 0 else ms  # the route sizes before Stage IV (polish only)
        _reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, pool, n_pool, reoptimize)
        if polish > 0:
            _polish_reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, pool, n_pool, reoptimize, polish, before)
    if exchange and reinsert and n_pool > 0:
        again = np.zeros(M, dtype=np.int64)  # every tour may have changed: polish them all
        visited = np.zeros(dist.shape[0], dtype=np.bool_)
        for j in range(M):
            for t in range(1, ms[j] - 1):
                visited[routes[j, t]] = True
        if _exchange_nb(dist, routes, ms, lengths, budgets, rew_loc, phi_loc, visited, reoptimize) > 0 and polish > 0:
            every = np.arange(D, D + N, dtype=np.int64)  # a node swapped out may have been assigned
            _polish_reinsert_nb(dist, routes, ms, lengths, budgets, phi_loc, every, N, reoptimize, polish, again)
    total = 0.0
    for j in range(M):
        for t in range(1, ms[j] - 1):
            total += rew_loc[routes[j, t]]
    return total


@njit_cached
def rollout_many_nb(
    dist, starts, ends, budgets, rew_loc, phi_loc, D, assigns, alpha, mode, improve, reoptimize, reinsert, polish,
    exchange,
):
    """``rollout_nb`` for each row of ``assigns (S, N)``; returns the rewards ``(S,)``."""
    S = assigns.shape[0]
    M = budgets.shape[0]
    N = assigns.shape[1]
    out = np.empty(S)
    routes = np.empty((M, N + 2), dtype=np.int64)
    ms = np.empty(M, dtype=np.int64)
    lengths = np.empty(M)
    for s in range(S):
        out[s] = rollout_nb(
            dist,
            starts,
            ends,
            budgets,
            rew_loc,
            phi_loc,
            D,
            assigns[s],
            alpha,
            mode,
            improve,
            reoptimize,
            reinsert,
            polish,
            exchange,
            routes,
            ms,
            lengths,
        )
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
    return rollout_many_nb(
        arr.dist,
        arr.starts,
        arr.ends,
        arr.budgets,
        arr.rew_loc,
        arr.phi_loc,
        arr.D,
        a,
        float(cfg.alpha),
        PRUNING_MODES[cfg.pruning],
        cfg.improve,
        cfg.reoptimize,
        cfg.reinsert,
        int(cfg.polish),
        cfg.exchange,
    )


def rollout_tours(
    arr: InstanceArrays, assign: np.ndarray, cfg: RolloutConfig
) -> tuple[list[list[int]], np.ndarray, float]:
    """Stages III-IV for one assignment ``(N,)`` -> ``(tours of node indices, lengths (M,), reward)``."""
    a = _check_assign(arr, assign)
    M, N = arr.M, arr.N
    routes = np.empty((M, N + 2), dtype=np.int64)
    ms = np.empty(M, dtype=np.int64)
    lengths = np.empty(M)
    reward = rollout_nb(
        arr.dist,
        arr.starts,
        arr.ends,
        arr.budgets,
        arr.rew_loc,
        arr.phi_loc,
        arr.D,
        a,
        float(cfg.alpha),
        PRUNING_MODES[cfg.pruning],
        cfg.improve,
        cfg.reoptimize,
        cfg.reinsert,
        int(cfg.polish),
        cfg.exchange,
        routes,
        ms,
        lengths,
    )
    tours = [[int(v) - arr.D for v in routes[j, 1 : ms[j] - 1]] for j in range(M)]
    return tours, lengths.copy(), float(reward)
