"""``bnp`` (branch-and-price) against the brute-force oracle, its pricing against plain route enumeration, and
the exact-backend contract."""

from __future__ import annotations

import itertools
import time

import numpy as np
import pytest
from exact_contract import *  # noqa: F403  (the shared contract tests)
from exact_instances import line_single_agent, random_instance, uniform

import mssbcr
from mssbcr import FEASIBILITY_TOL, InvalidParameterError, Status
from tests.timing import load_factor

pytest.importorskip("highspy")
pytest.importorskip("numba")


@pytest.fixture
def method() -> str:
    return "bnp"


def _random_small(seed: int) -> mssbcr.Instance:
    """N <= 8, M <= 4: explicit asymmetric non-metric integer matrices, perturbed Euclidean matrices or plain
    Euclidean; start != end, shared depots (identical agents), zero budgets, zero and integer rewards."""
    rng = np.random.default_rng(seed)
    N, M, kind, D = int(rng.integers(0, 9)), int(rng.integers(1, 5)), int(rng.integers(0, 5)), int(rng.integers(1, 4))
    starts = rng.integers(0, D, size=M)
    ends = starts.copy() if rng.random() < 0.5 else rng.integers(0, D, size=M)
    if rng.random() < 0.4:  # identical agents: one type, one shared pricing
        starts[:] = starts[0]
        ends[:] = ends[0]
    depots, nodes = rng.random((D, 2)), rng.random((N, 2))
    rewards = rng.uniform(0, 1, N) if rng.random() < 0.5 else rng.integers(0, 5, N).astype(float)
    if N and rng.random() < 0.2:
        rewards[rng.integers(0, N)] = 0.0
    dist = None
    if kind == 0:  # integer, asymmetric, no triangle inequality, zero-length arcs
        dist = rng.integers(0, 10, size=(D + N, D + N)).astype(float)
        np.fill_diagonal(dist, 0.0)
        budgets = rng.integers(0, 25, size=M).astype(float)
    elif kind == 1:
        c = np.concatenate([depots, nodes])
        dist = np.linalg.norm(c[:, None] - c[None], axis=-1) * rng.uniform(0.5, 1.5, size=(D + N, D + N))
        np.fill_diagonal(dist, 0.0)
        budgets = rng.uniform(0, 2.5, size=M)
    else:
        budgets = rng.uniform(0, 2.5, size=M)
    if rng.random() < 0.1:
        budgets[0] = 0.0
    if rng.random() < 0.4:
        budgets[:] = budgets[0]
    return mssbcr.Instance(
        depots=depots,
        nodes=nodes,
        rewards=rewards,
        budgets=budgets,
        starts=starts,
        ends=ends,
        distances=dist,
        name=f"small{seed}",
    )


# seeds 166 and 245 needed arc branching with the pricing's first label order, 2520 needs it with the
# shortest-first order; the rest is a random draw (all agree on 2000 seeds offline)
SEEDS = [166, 245, 2520, *range(40)]


@pytest.mark.parametrize("seed", SEEDS)
def test_random_small_agrees_with_bruteforce(seed):
    inst = _random_small(seed)
    oracle = mssbcr.solve(inst, method="bruteforce")
    # no warm start and no master MIP: the tree alone must find and prove the optimum
    res = mssbcr.solve(inst, method="bnp", time_limit=30, warm_start=False, root_mip=False)
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9, abs=1e-12)
    assert res.bound >= oracle.reward - 1e-9


def test_arc_branching_is_exercised():
    # an instance whose node branching leaves a fractional arc (rare: one of the first 3,000 seeds with the
    # pricing's shortest-first label order; which one depends on the order in which ties among routes arrive, and
    # on the heuristic columns: this one with the filled LP routes alone, improve_moves=0)
    res = mssbcr.solve(
        _random_small(2520), method="bnp", time_limit=30, warm_start=False, root_mip=False, improve_moves=0
    )
    assert res.stats.get("branch_arc", 0) >= 1 and res.status is Status.OPTIMAL


# ------------------------------------------------------------------------------------------------ pricing


def _best_route(cs, cc, ce, prize, budget, value=None):
    """Max prize (or ``value(route)``) over every elementary route start -> ... -> end of length <= budget (plain
    enumeration)."""
    n = len(cs)
    best = 0.0
    for k in range(1, n + 1):
        for perm in itertools.permutations(range(n), k):
            L = cs[perm[0]] + sum(cc[a, b] for a, b in itertools.pairwise(perm)) + ce[perm[-1]]
            if L <= budget:
                best = max(best, float(sum(prize[list(perm)])) if value is None else value(list(perm)))
    return best


@pytest.mark.parametrize("seed", range(12))
def test_pricing_finds_the_best_route(seed):
    from solvers.exact._common import shortest_paths
    from solvers.exact._pricing import Graph, bidir_pricing, label_pricing, ng_bits

    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(1, 7))
    metric = seed % 2 == 0
    if metric:
        pts = rng.random((n + 2, 2))
        full = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        prize = rng.uniform(0.05, 1.0, n)  # the metric pricing sees positive prizes only
    else:
        full = rng.integers(0, 6, size=(n + 2, n + 2)).astype(float)
        np.fill_diagonal(full, 0.0)
        prize = rng.uniform(-0.5, 1.0, n)
    sp = shortest_paths(full)
    s, e = 0, 1
    cs, ce = full[s, 2:].copy(), full[2:, e].copy()
    cc = full[2:, 2:].copy()
    np.fill_diagonal(cc, np.inf)
    budget = float(rng.uniform(0.5, 2.5) if metric else rng.integers(0, 14))
    truth = _best_route(cs, cc, ce, prize, budget)
    skip = 1e-12 if metric else -1.0
    spl, tail, head = sp[2:, 2:].copy(), sp[2:, e].copy(), sp[s, 2:].copy()
    g = Graph(cs, cc, ce, spl, tail, head, prize)
    succ = np.tile(np.arange(n, dtype=np.int64), (n, 1))
    stop = np.zeros(1, dtype=np.int64)
    ng = ng_bits(np.ones((n, n), dtype=bool))  # full neighbourhoods: elementary labelling
    mono = label_pricing(g, budget, 0.0, succ, n, 5, 10**9, 10**6, skip, ng, stop)
    bi = bidir_pricing(g, budget, 0.0, 5, 10**9, 10**6, skip, ng, stop)
    for vals, _, m, ub, _, complete, _ in (mono, bi):
        assert complete
        assert ub == pytest.approx(max(truth, 0.0), abs=1e-12)
        assert (vals[:m].max() if m else 0.0) == pytest.approx(truth if truth > 0 else 0.0, abs=1e-12)
    # a stop flag or a work limit that ends the search early still gives a valid bound
    halted = np.ones(1, dtype=np.int64)
    assert label_pricing(g, budget, 0.0, succ, n, 5, 10**9, 10**6, skip, ng, halted)[3] >= truth
    assert bidir_pricing(g, budget, 0.0, 5, 10**9, 10**6, skip, ng, halted)[3] >= truth
    for cut in (
        label_pricing(g, budget, 0.0, succ, n, 5, 3, 10**6, skip, ng, stop),
        bidir_pricing(g, budget, 0.0, 5, 3, 10**6, skip, ng, stop),
    ):
        assert cut[3] >= truth - 1e-12


def _pricing_case(seed: int):
    """A local pricing graph of 3..7 vertices: metric (positive prizes) for even seeds, else a non-metric integer
    matrix with prizes of both signs; ``(cs, cc, ce, sp, tail, head, prize, budget, skip)``."""
    from solvers.exact._common import shortest_paths

    rng = np.random.default_rng(500 + seed)
    n = int(rng.integers(3, 8))
    if seed % 2 == 0:
        pts = rng.random((n + 2, 2))
        full = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        prize, budget, skip = rng.uniform(0.05, 1.0, n), float(rng.uniform(1.0, 3.0)), 1e-12
    else:
        full = rng.integers(0, 6, size=(n + 2, n + 2)).astype(float)
        np.fill_diagonal(full, 0.0)
        prize, budget, skip = rng.uniform(-0.5, 1.0, n), float(rng.integers(4, 16)), -1.0
    sp = shortest_paths(full)
    cc = full[2:, 2:].copy()
    np.fill_diagonal(cc, np.inf)
    return (
        full[0, 2:].copy(),
        cc,
        full[2:, 1].copy(),
        sp[2:, 2:].copy(),
        sp[2:, 1].copy(),
        sp[0, 2:].copy(),
        prize,
        budget,
        skip,
    )


def _best_completion(v, cc, ce, prize, rest):
    """Max prize collected after ``v`` by an elementary path ``v -> ... -> end`` of length <= ``rest``."""
    n = len(ce)
    best = 0.0 if ce[v] <= rest else -np.inf
    others = [u for u in range(n) if u != v]
    for k in range(1, len(others) + 1):
        for perm in itertools.permutations(others, k):
            L = cc[v, perm[0]] + sum(cc[a, b] for a, b in itertools.pairwise(perm)) + ce[perm[-1]]
            if L <= rest:
                best = max(best, float(sum(prize[list(perm)])))
    return best


def _completion_case(rng, seed: int):
    """``(n, cc, ce, prize)`` of 2-6 vertices: metric with positive prizes (seeds 0 mod 3) or integer non-metric
    with prizes of both signs; for seeds 1 mod 4 the arc 0 -> 1 removed (as branching does)."""
    n = int(rng.integers(2, 7))
    if seed % 3 == 0:
        pts = rng.random((n + 1, 2))
        full = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        prize = rng.uniform(0.05, 1.0, n)
    else:
        full = rng.integers(1, 6, size=(n + 1, n + 1)).astype(float)
        prize = rng.uniform(-0.5, 1.0, n)
    cc, ce = full[:n, :n].copy(), full[:n, n].copy()
    np.fill_diagonal(cc, np.inf)
    if seed % 4 == 1:
        cc[0, 1] = np.inf
    return n, cc, ce, prize


@pytest.mark.parametrize("seed", range(24))
def test_qpath_table_bounds_every_elementary_completion(seed):
    """The q-path completion bound is a relaxation: for every vertex and remaining length, the table's entry at
    that length's bucket is at least the best elementary completion (metric, integer non-metric, negative
    prizes, forbidden arcs), and it is off where an arc is shorter than an eighth of a bucket."""
    from solvers.exact._pricing import _QPATH_EPS, QPATH_BUCKETS, _qpath_table

    rng = np.random.default_rng(700 + seed)
    n, cc, ce, prize = _completion_case(rng, seed)
    budget = float(rng.uniform(0.5, 3.0) if seed % 3 == 0 else rng.integers(2, 14))
    go, stopped = np.zeros(1, dtype=np.int64), np.ones(1, dtype=np.int64)
    assert _qpath_table(cc, ce, prize, budget, QPATH_BUCKETS, stopped)[1] <= 0.0  # asked to stop: the bound is off
    F, delta = _qpath_table(cc, ce, prize, budget, QPATH_BUCKETS, go)
    assert delta > 0.0
    for v in range(n):
        for rest in rng.uniform(0.0, budget, 6):
            k = min(F.shape[1] - 1, int(np.floor(rest / delta + _QPATH_EPS)))
            truth = _best_completion(v, cc, ce, prize, rest)
            assert max(F[v, k], 0.0) >= truth - 1e-12, (v, rest)
    cc[0, 1] = 1e-9 * budget  # almost coincident vertices: no bucket width works, the bound is off
    assert _qpath_table(cc, ce, prize, budget, QPATH_BUCKETS, go)[1] <= 0.0


@pytest.mark.parametrize("seed", range(24))
def test_ngpath_table_bounds_every_elementary_completion_its_memory_allows(seed):
    """The ng-path completion bound is a relaxation: for every vertex, memory state and remaining length, the
    table's entry is at least the best elementary completion that avoids the vertices the state remembers
    (metric, integer non-metric, negative prizes, forbidden arcs, ng-neighbourhoods of every size), and more
    memory never raises it."""
    from solvers.exact._pricing import _QPATH_EPS, ng_bits
    from solvers.exact._pricing.bounds import _ng_nearest, _ngpath_table

    rng = np.random.default_rng(800 + seed)
    n, cc, ce, prize = _completion_case(rng, seed)
    mask = rng.random((n, n)) < 0.6
    np.fill_diagonal(mask, True)
    N = _ng_nearest(cc, ng_bits(mask), 3)
    for v in range(n):  # each vertex's memory is within its neighbourhood, nearest first
        assert all(mask[v, u] and u != v for u in N[v] if u >= 0)
    budget = float(rng.uniform(0.5, 3.0) if seed % 3 == 0 else rng.integers(2, 14))
    F, delta = _ngpath_table(cc, ce, prize, budget, 64, np.zeros(1, dtype=np.int64), N)
    assert delta > 0.0 and F.shape[1] == 8
    for v in range(n):
        for st in range(8):
            assert np.all(F[v, st] <= F[v, 0] + 1e-12)
            banned = {int(N[v, i]) for i in range(3) if (st >> i) & 1 and N[v, i] >= 0}
            for rest in rng.uniform(0.0, budget, 4):
                k = min(F.shape[2] - 1, int(np.floor(rest / delta + _QPATH_EPS)))
                ok = [u for u in range(n) if u not in banned]
                sub = np.ix_(ok, ok)
                w = ok.index(v)
                truth = _best_completion(w, cc[sub], ce[ok], prize[ok], rest)
                assert max(F[v, st, k], 0.0) >= truth - 1e-12, (v, st, rest)


def _ngpath_reference(cc, ce, prize, delta, K, N):
    """The ng-path table's recursion as written in its docstring, every state and move in plain loops."""
    n, m = N.shape
    W = [[int(max(1, np.floor(cc[v, u] / delta - 1e-6))) if v != u and cc[v, u] < np.inf else K + 1 for u in range(n)]
         for v in range(n)]  # fmt: skip
    wE = [int(max(0, np.floor(ce[v] / delta - 1e-6))) if ce[v] < np.inf else K + 1 for v in range(n)]

    def move(v, st, x):  # the state at x after v -> x, None if x is v or remembered
        remembered = {int(N[v, i]) for i in range(m) if (st >> i) & 1}
        if x == v or x in remembered:
            return None
        return sum(1 << j for j in range(m) if N[x, j] >= 0 and int(N[x, j]) in remembered | {v})

    best = np.full((n, 1 << m, K + 1, n + 1), -np.inf)  # [v, state, k, first vertex (n: none)]
    for k in range(K + 1):
        for v in range(n):
            for st in range(1 << m):
                if wE[v] <= k:
                    best[v, st, k, n] = 0.0
                for x in range(n):
                    s2 = move(v, st, x)
                    if s2 is None or W[v][x] > k:
                        continue
                    rest = best[x, s2, k - W[v][x]]
                    f = max(rest[y] for y in range(n + 1) if y != v)  # not straight back to v
                    best[v, st, k, x] = prize[x] + f
    return best.max(axis=3)


@pytest.mark.parametrize("seed", range(10))
def test_ngpath_table_is_its_recursion(seed):
    """The ng-path table (which scans the moves that no state changes once per vertex) equals its recursion
    evaluated state by state, on random graphs with removed arcs, prizes of both signs and partial
    neighbourhoods."""
    from solvers.exact._pricing import ng_bits
    from solvers.exact._pricing.bounds import _ng_nearest, _ngpath_table

    rng = np.random.default_rng(1300 + seed)
    n = int(rng.integers(3, 8))
    cc = rng.integers(1, 7, size=(n, n)).astype(float)
    np.fill_diagonal(cc, np.inf)
    cc[rng.integers(0, n, 2), rng.integers(0, n, 2)] = np.inf
    ce = rng.integers(0, 5, size=n).astype(float)
    prize = rng.uniform(-0.5, 1.0, n)
    mask = rng.random((n, n)) < 0.7
    np.fill_diagonal(mask, True)
    N = _ng_nearest(cc, ng_bits(mask), 3)
    F, delta = _ngpath_table(cc, ce, prize, 12.0, 12, np.zeros(1, dtype=np.int64), N)
    ref = _ngpath_reference(cc, ce, prize, delta, F.shape[2] - 1, N)
    assert np.array_equal(np.isinf(F), np.isinf(ref))
    assert np.allclose(F[np.isfinite(F)], ref[np.isfinite(ref)], atol=1e-12)


@pytest.mark.parametrize("seed", range(12))
def test_pricing_with_and_without_the_qpath_bound_agree(seed):
    from solvers.exact._pricing import Graph, bidir_pricing, label_pricing, ng_bits

    cs, cc, ce, spl, tail, head, prize, budget, skip = _pricing_case(seed)
    g = Graph(cs, cc, ce, spl, tail, head, prize)
    n = len(cs)
    succ = np.tile(np.arange(n, dtype=np.int64), (n, 1))
    stop = np.zeros(1, dtype=np.int64)
    ng = ng_bits(np.ones((n, n), dtype=bool))
    truth = max(_best_route(cs, cc, ce, prize, budget), 0.0)
    for qb in (0, 64):
        for out in (
            label_pricing(g, budget, 0.0, succ, n, 3, 10**7, 20_000, skip, ng, stop, qb),
            bidir_pricing(g, budget, 0.0, 3, 10**7, 20_000, skip, ng, stop, qb),
        ):
            vals, _, m, ub, _, complete, _ = out
            assert ub >= truth - 1e-12
            if complete:
                assert (vals[:m].max() if m else 0.0) == pytest.approx(truth, abs=1e-12)


@pytest.mark.parametrize("seed", range(24))
def test_join_table_bounds_every_route_through_a_backward_label(seed):
    """The join bound is a relaxation: for every elementary suffix ``w -> ... -> end`` no longer than half the
    budget (a backward label and its extensions' start), its prize plus the table's entry at its vertex and
    remaining half is at least the best elementary route that ends with it (metric, integer non-metric, prizes of
    both signs, a removed arc), with the forward labels of a complete elementary forward search."""
    from solvers.exact._pricing import Graph, ng_bits
    from solvers.exact._pricing.bounds import NG_WALK, _bucket_width, _join_at, _join_table, _ng_nearest, _ng_state
    from solvers.exact._pricing.search import _no_join, _prologue, _reverse, _search, no_cuts

    cs, cc, ce, spl, tail, head, prize, budget, skip = _pricing_case(seed)
    n = len(cs)
    cc[cc == 0.0] = 1.0  # (a zero-length arc turns the buckets off; the shortest paths stay lower bounds)
    if seed % 4 == 1:
        cc[0, 1] = np.inf
    g = Graph(cs, cc, ce, spl, tail, head, prize)
    ng, stop = ng_bits(np.ones((n, n), dtype=bool)), np.zeros(1, dtype=np.int64)
    cS, sig, cM = no_cuts(n)
    K = 10**5  # the K best never fill: no forward label is cut by a threshold
    kv, kf, kb = np.full(K, -np.inf), np.full(K, -1, dtype=np.int32), np.full(K, -1, dtype=np.int32)
    every = np.zeros((1, 1), dtype=np.int64)
    half_b = 0.5 * budget * (1.0 + 1e-12) + 1e-300
    pre = _prologue(g, n, 1, budget, 64, stop, ng, NG_WALK)
    fwd = _search(False, g, budget, 0.5 * budget, skip, ng, kv, kf, kb, -np.inf, False, 10**12, 10**7, stop, every, n,
                  True, True, pre, cS, sig, cM, np.zeros((1, 1, 1)), -1, -1.0, False, _no_join(1))  # fmt: skip
    assert fwd[13]
    delta = _bucket_width(cc, budget, 64)
    assert delta > 0.0
    N = _ng_nearest(cc, ng, 3)
    H, hK = _join_table(fwd[0], fwd[1], fwd[2], fwd[9], _reverse(g), budget - half_b, half_b, delta, stop, N)
    assert hK >= 0
    for k in range(1, n + 1):
        for suf in itertools.permutations(range(n), k):
            Lb = sum(cc[a, b] for a, b in itertools.pairwise(suf)) + ce[suf[-1]]
            if not Lb <= half_b:
                continue
            Pb = float(prize[list(suf)].sum())
            best = -np.inf  # the best elementary route ending with suf
            others = [u for u in range(n) if u not in suf]
            for j in range(len(others) + 1):
                for pre in itertools.permutations(others, j):
                    path = list(pre) + list(suf)
                    L = cs[path[0]] + sum(cc[a, b] for a, b in itertools.pairwise(path)) + ce[path[-1]]
                    if L <= budget:
                        best = max(best, float(prize[path].sum()))
            if best > -np.inf:
                Ub = np.zeros(1, dtype=np.uint64)  # an elementary backward label remembers all it visited
                for u in suf:
                    Ub[0] |= np.uint64(1) << np.uint64(u)
                st = _ng_state(N, suf[0], Ub)
                assert Pb + _join_at(H, hK, delta, suf[0], st, half_b, Lb) >= best - 1e-9, (suf, Lb)


@pytest.mark.parametrize("seed", range(16))
def test_pricing_with_and_without_the_join_bound_agree(seed):
    """The backward labels joined as they come and cut by the forward labels' join bound (``join_bound``): on graphs
    of 14-22 vertices (metric and integer non-metric with prizes of both signs, removed arcs, for seeds 2 mod 4
    subset-row cut duals), elementary labelling finds the same best value and bound with it as without it; with
    small ng-neighbourhoods (odd seeds) every route either returns is what it says (its length within the budget,
    its value its prizes less its cut payments). (Joined before dominance can remove a backward label, the ng-routes
    found may be better ones: only the elementary best is the same.)"""
    from solvers.exact._common import shortest_paths
    from solvers.exact._pricing import Graph, bidir_pricing, cut_bits, ng_bits

    rng = np.random.default_rng(900 + seed)
    n = int(rng.integers(14, 23))
    if seed % 4 in (0, 2):
        pts = rng.random((n + 2, 2))
        full = np.linalg.norm(pts[:, None] - pts[None], axis=-1)
        prize, budget, skip = rng.uniform(0.05, 1.0, n), float(rng.uniform(1.0, 2.5)), 1e-12
    else:
        full = rng.integers(1, 9, size=(n + 2, n + 2)).astype(float)
        np.fill_diagonal(full, 0.0)
        prize, budget, skip = rng.uniform(-0.5, 1.0, n), float(rng.integers(8, 20)), -1.0
    sp = shortest_paths(full)
    cc = full[2:, 2:].copy()
    np.fill_diagonal(cc, np.inf)
    if seed % 3 == 1:
        cc[rng.integers(0, n, 6), rng.integers(0, n, 6)] = np.inf  # arcs that branching removed
    g = Graph(full[0, 2:].copy(), cc, full[2:, 1].copy(), sp[2:, 2:].copy(), sp[2:, 1].copy(), sp[0, 2:].copy(), prize)
    elementary = seed % 2 == 0
    if elementary:
        mask = np.ones((n, n), dtype=bool)
    else:
        near = np.argsort(full[2:, 2:] + full[2:, 2:].T, axis=1)[:, :4]
        mask = np.eye(n, dtype=bool)
        mask[np.arange(n)[:, None], near] = True
    member, duals, cuts = np.zeros((n, 0), dtype=bool), np.zeros(0), None
    if seed % 4 == 2:
        member = np.zeros((n, 3), dtype=bool)
        for c in range(3):
            member[rng.choice(n, 3, replace=False), c] = True
        duals = rng.uniform(0.1, 0.6, 3)
        cuts = cut_bits(member, duals)
    stop = np.zeros(1, dtype=np.int64)
    thr = float(rng.uniform(0.0, 1.0))
    runs = []
    for jb in (False, True):
        vals, routes, m, ub, _, complete, _ = bidir_pricing(
            g, budget, thr, 3, 10**10, 10**7, skip, ng_bits(mask), stop, 64, cuts, jb
        )
        assert complete
        for q in range(m):
            r = [int(v) for v in routes[q] if v >= 0]
            length = g.cs[r[0]] + sum(cc[a, b] for a, b in itertools.pairwise(r)) + g.ce[r[-1]]
            value = prize[r].sum() - sum(duals[k] * (member[r, k].sum() // 2) for k in range(len(duals)))
            assert length <= budget + 1e-9 and vals[q] == pytest.approx(value, abs=1e-9)
        runs.append((vals[:m].max() if m else thr, ub))
    if elementary:
        assert runs[1][0] == pytest.approx(runs[0][0], abs=1e-9)
        assert runs[1][1] == pytest.approx(runs[0][1], abs=1e-9)


@pytest.mark.parametrize("seed", range(16))
def test_ng_pricing_bounds_the_elementary_best_and_dssr_makes_it_exact(seed):
    """ng-route pricing with the smallest neighbourhoods (each vertex alone, so 2-cycles are allowed) bounds the
    best elementary route; growing the neighbourhoods on the returned cycles (bnp's DSSR) until no route repeats a
    vertex makes the bound exact."""
    from solvers.exact._pricing import Graph, bidir_pricing, label_pricing, ng_bits
    from solvers.exact.bnp.problem import _grow_ng

    cs, cc, ce, spl, tail, head, prize, budget, skip = _pricing_case(seed)
    g = Graph(cs, cc, ce, spl, tail, head, prize)
    n = len(cs)
    truth = max(_best_route(cs, cc, ce, prize, budget), 0.0)
    succ = np.tile(np.arange(n, dtype=np.int64), (n, 1))
    stop = np.zeros(1, dtype=np.int64)
    for bidir in (True, False):
        grown = np.eye(n, dtype=bool)
        for _ in range(n * n + 1):
            ng = ng_bits(grown)
            if bidir:  # zero-length cycles make labels without end: a label limit stops those runs
                out = bidir_pricing(g, budget, 0.0, 3, 10**7, 20_000, skip, ng, stop)
            else:
                out = label_pricing(g, budget, 0.0, succ, n, 3, 10**7, 20_000, skip, ng, stop)
            vals, routes, m, ub, _, complete, _ = out
            assert ub >= truth - 1e-12  # complete or not
            rows = [tuple(int(v) for v in routes[q][routes[q] >= 0]) for q in range(m)]
            cyclic = [r for r in rows if len(set(r)) < len(r)]
            if not cyclic:
                break
            _grow_ng(grown, cyclic)
        assert not cyclic and complete, "DSSR did not end"
        assert ub == pytest.approx(truth, abs=1e-12)
        assert (vals[:m].max() if m else 0.0) == pytest.approx(truth, abs=1e-12)


# seeds where ng_size=1 pricing returns cycles (non-metric: 5, 18, 20, 52, 78; metric: 13, 85, 246)
NG_SEEDS = [5, 13, 18, 20, 52, 78, 85, 246]


@pytest.mark.parametrize("memory", ["call", "solve", "columns"])
@pytest.mark.parametrize("seed", NG_SEEDS)
def test_ng_relaxed_pricing_agrees_with_bruteforce(seed, memory):
    """ng-routes of single-node neighbourhoods (cycles everywhere): re-priced until elementary (``call``,
    ``solve``: DSSR), or in the master as columns until a converged LP uses one (``columns``); either way the
    brute-force optimum, and no cycle in a solution."""
    inst = _random_small(seed)
    oracle = mssbcr.solve(inst, method="bruteforce")
    # without the q-path bound, which prunes many of the cycles (it bounds elementary completions only)
    mode = {"ng_columns": True} if memory == "columns" else {"ng_columns": False, "ng_memory": memory}
    res = mssbcr.solve(
        inst, method="bnp", time_limit=30, warm_start=False, root_mip=False, ng_size=1, qpath_buckets=0, **mode
    )
    # the relaxation found cycles, and none reached a solution
    key = "ng_cyclic_columns" if memory == "columns" else "ng_cyclic_routes"
    assert res.stats.get(key, 0) > 0
    if memory == "columns":  # every cyclic route pricing returned was an ng-route (the master's own test)
        assert res.stats.get("ng_rejected", 0) == 0
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9, abs=1e-12)
    assert res.bound >= oracle.reward - 1e-9


def test_ng_columns_leave_the_pool_when_a_converged_lp_uses_them():
    """With single-node neighbourhoods, some converged LP uses a cyclic column: the neighbourhoods grow on its
    cycle, the column (and every other pooled route no longer an ng-route) leaves, and the node converges again
    on elementary routes, with the brute-force optimum."""
    grown = 0
    for seed in NG_SEEDS:
        inst = _random_small(seed)
        res = mssbcr.solve(
            inst, method="bnp", time_limit=30, warm_start=False, root_mip=False, ng_size=1, qpath_buckets=0
        )
        assert res.status is Status.OPTIMAL
        assert res.reward == pytest.approx(mssbcr.solve(inst, method="bruteforce").reward, rel=1e-9, abs=1e-12)
        if res.stats.get("ng_grow_rounds", 0):
            assert res.stats["ng_dropped_columns"] >= res.stats["ng_grow_rounds"]
            grown += 1
    assert grown >= 2


def test_work_slices_make_the_path_independent_of_the_clock():
    """``slice_work``: exact pricing calls cut by a small work slice (doubled when a call ends without a column)
    still reach the brute-force optimum, and two runs take the same path (labels, calls, cut calls, bound), as
    long as the time limit does not end them."""
    for seed in (5, 13, 85):
        inst = _random_small(seed)
        oracle = mssbcr.solve(inst, method="bruteforce")
        kw = dict(time_limit=60, warm_start=False, root_mip=False, dive=False, slice_work=20, heuristic_neighbours=0)
        runs = [mssbcr.solve(inst, method="bnp", **kw) for _ in range(2)]
        for res in runs:
            assert res.status is Status.OPTIMAL
            assert res.reward == pytest.approx(oracle.reward, rel=1e-9, abs=1e-12)
        keys = ("labels_work", "exact_pricing_calls", "incomplete_pricing", "lp_solves", "nodes")
        assert runs[0].stats["incomplete_pricing"] > 0  # the slices did cut calls
        assert [runs[0].stats[k] for k in keys] == [runs[1].stats[k] for k in keys]
        assert runs[0].bound == runs[1].bound


# seeds where a node's LP falls below the incumbent, so its exact pricing runs at lifted thresholds (18, 75, 355:
# non-metric)
LIFT_SEEDS = [7, 18, 71, 75, 150, 355]


@pytest.mark.parametrize("seed", LIFT_SEEDS)
def test_lifted_pricing_thresholds_agree_with_bruteforce(seed):
    inst = _random_small(seed)
    oracle = mssbcr.solve(inst, method="bruteforce")
    res = mssbcr.solve(inst, method="bnp", time_limit=30, ng_size=1)
    assert res.stats.get("lifted_rounds", 0) > 0
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9, abs=1e-12)
    assert res.bound >= oracle.reward - 1e-9


def test_a_route_with_a_cycle_never_enters_the_master():
    from solvers.exact.bnp import BnpParams
    from solvers.exact.bnp.core import _BranchAndPrice

    inst = uniform(1, 4, 0)
    bp = _BranchAndPrice(inst, BnpParams(ng_columns=False, ng_size=1), mssbcr.Deadline.after(None), 0)
    assert bp.add_columns(0, [(0, 1, 0), (2, 3, 2, 3)]) == 0 and bp.col_route == []
    assert mssbcr.evaluate(inst, mssbcr.Solution([[0, 1]])).feasible  # so the route (0, 1) is a column
    assert bp.add_columns(0, [(0, 1)]) == 1 and bp.col_route == [(0, 1)]
    assert bp.add_columns(0, [(0, 1)]) == 0 and bp.col_route == [(0, 1)]  # already in the pool


def test_an_ng_route_column_is_never_part_of_an_integral_solution():
    """``ng_columns``: an ng-route through a node twice enters the pool (worth its visits), an LP value of 1/2 on it
    (plus float noise) gives no tour, and once a converged LP uses it, its cycle grows the neighbourhoods and the
    column leaves every LP; routes that are still ng-routes come in."""
    from solvers.exact.bnp import BnpParams
    from solvers.exact.bnp.core import _BranchAndPrice

    inst = mssbcr.Instance(
        depots=[[0.0, 0.0]],
        nodes=[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [0.0, 1.0]],
        rewards=[1, 2, 5, 1],
        budgets=[100.0],
    )
    bp = _BranchAndPrice(inst, BnpParams(ng_size=1), mssbcr.Deadline.after(None), 0)
    assert bp.add_columns(0, [(0, 1, 0)]) == 1 and bp.col_cyclic == [0]
    assert bp.col_reward == [4.0]  # node 0 twice
    x = np.zeros(bp.n_art + 1)
    x[bp.n_art] = 0.5 + 1e-12
    assert all(not tour for tour in bp.integral_solution(x).tours)
    allowed = np.ones((1, 4), dtype=bool)
    assert bp.column_ok(allowed, [set()]).tolist() == [True]
    assert bp.drop_cycles(x) == 1 and bp.ng[1, 0]
    assert bp.col_dead == [0] and bp.col_cyclic == [] and bp.column_ok(allowed, [set()]).tolist() == [False]
    assert bp.drop_cycles(x) == 0  # nothing cyclic is left in use
    assert bp.add_columns(0, [(0, 1, 2, 0), (1, 0, 1)]) == 2  # 2 forgets 0; 0 forgets 1
    assert bp.col_route[1:] == [(0, 1, 2, 0), (1, 0, 1)] and bp.col_cyclic == [1, 2]
    assert bp.add_columns(0, [(2, 0, 1, 0)]) == 0 and bp.stats["ng_rejected"] == 1  # 1 now remembers 0


# ------------------------------------------------------------------------------------------------ bounds


def test_bound_under_time_out_covers_the_optimum():
    pytest.importorskip("ortools")
    inst = uniform(3, 16, 3)
    opt = mssbcr.solve(inst, method="cpsat", time_limit=60)
    assert opt.status is Status.OPTIMAL
    mssbcr.solve(uniform(2, 5, 0), method="bnp", time_limit=5)
    for limit in (0.05, 0.3, 1.0):
        res = mssbcr.solve(inst, method="bnp", time_limit=limit)
        assert res.bound >= opt.reward - 1e-9 * max(1.0, opt.reward)
        assert res.reward <= opt.reward + 1e-9


def test_reward_unit_is_the_greatest_common_divisor_of_integer_rewards():
    from solvers.exact._common import reward_unit

    assert reward_unit(np.array([5.0, 10.0, 15.0, 0.0])) == 5.0
    assert reward_unit(np.array([6.0, 12.0, 18.0])) == 6.0
    assert reward_unit(np.array([5.0, 7.0])) == 1.0
    assert reward_unit(np.array([0.0, 0.0])) == 1.0 and reward_unit(np.zeros(0)) == 1.0
    assert reward_unit(np.array([5.0, 2.5])) == 0.0 and reward_unit(np.array([1.0, np.inf])) == 0.0


def _scaled_rewards(inst: mssbcr.Instance, unit: float) -> mssbcr.Instance:
    """``inst`` with integer rewards, each a multiple of ``unit`` (its rewards rounded up, times ``unit``)."""
    return inst.replace(rewards=np.ceil(np.asarray(inst.rewards) * 4) * unit)


@pytest.mark.parametrize("seed", [3, 11, 29, 75, 150])
@pytest.mark.parametrize("unit", [5.0, 6.0])
def test_bounds_are_floored_to_the_reward_unit(seed, unit):
    # every solution's value is a multiple of the rewards' gcd, so is every bound bnp reports; the answer stays exact
    inst = _scaled_rewards(_random_small(seed), unit)
    oracle = mssbcr.solve(inst, method="bruteforce")
    res = mssbcr.solve(inst, method="bnp", time_limit=30, warm_start=False, root_mip=False)
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9, abs=1e-12)
    assert res.bound >= oracle.reward - 1e-9 and res.bound % unit == 0.0


def test_the_lagrangian_bound_is_floored_to_the_reward_unit():
    from solvers.exact.bnp import BnpParams
    from solvers.exact.bnp.core import _BranchAndPrice

    rng = np.random.default_rng(5)
    for unit in (1.0, 5.0, 6.0):
        inst = _scaled_rewards(uniform(2, 12, 1), unit)
        bp = _BranchAndPrice(inst, BnpParams(), mssbcr.Deadline.after(None), 0)
        assert bp.unit == unit
        for _ in range(20):
            pi = rng.uniform(0, 3 * unit, inst.num_nodes)
            ubs = list(rng.uniform(-unit, 4 * unit, bp.T))
            raw = float(pi.sum()) + sum(len(ty.agents) * max(0.0, u) for ty, u in zip(bp.types, ubs, strict=True))
            val = bp.lagrangian(pi, np.zeros(inst.num_nodes, dtype=bool), ubs)
            assert val % unit == 0.0 and raw - unit < val and raw - 1e-9 <= val + unit


def test_bounds_under_time_out_are_multiples_of_the_reward_unit():
    inst = _scaled_rewards(uniform(3, 30, 4), 5.0)
    mssbcr.solve(uniform(2, 5, 0), method="bnp", time_limit=5)
    opt = mssbcr.solve(inst, method="bnp", time_limit=60)
    assert opt.status is Status.OPTIMAL
    for limit in (0.05, 0.3, 1.0):
        res = mssbcr.solve(inst, method="bnp", time_limit=limit)
        assert res.bound >= opt.reward - 1e-9 and res.bound % 5.0 == 0.0


def test_agrees_with_milp_on_nonmetric_open_instance():
    pytest.importorskip("cvxpy")
    inst = random_instance(3, 11, 53, non_metric=True, open_paths=True)
    a = mssbcr.solve(inst, method="bnp", time_limit=30)
    b = mssbcr.solve(inst, method="milp", time_limit=30)
    assert a.status is Status.OPTIMAL and b.status is Status.OPTIMAL
    assert a.reward == pytest.approx(b.reward, rel=1e-6)


def test_forward_only_pricing_agrees():
    inst = uniform(3, 14, 5)
    a = mssbcr.solve(inst, method="bnp", time_limit=30)
    b = mssbcr.solve(inst, method="bnp", time_limit=30, bidirectional=False, heuristic_neighbours=0)
    assert a.status is Status.OPTIMAL and b.status is Status.OPTIMAL
    assert a.reward == pytest.approx(b.reward, rel=1e-9)


def test_statistics_are_reported():
    res = mssbcr.solve(uniform(3, 14, 6), method="bnp", time_limit=30, warm_start=False)
    st = res.stats
    for key in ("root_bound", "root_gap", "columns", "nodes", "time_pricing", "time_master", "bound_trace"):
        assert key in st, key
    assert st["columns"] > 0 and st["nodes"] >= 1
    assert st["root_bound"] >= res.reward - 1e-9
    assert 0 < st["time_pricing"] + st["time_master"] <= res.runtime


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"workers": 0}, r"workers must be an integer in \[1, 2147483647\], got 0"),
        ({"warm_start": "yes"}, "warm_start must be True or False, got 'yes'"),
        ({"columns_per_pricing": 0}, r"columns_per_pricing must be an integer in \[1, 10000\], got 0"),
        ({"heuristic_neighbours": -1}, r"heuristic_neighbours must be an integer in \[0, 10000\], got -1"),
        ({"max_labels": 10}, r"max_labels must be an integer in \[1000, 1000000000\], got 10"),
        ({"bidirectional": 1}, "bidirectional must be True or False, got 1"),
        ({"ng_size": -1}, r"ng_size must be an integer in \[0, 1000000\], got -1"),
        ({"qpath_buckets": 5000}, r"qpath_buckets must be an integer in \[0, 4096\], got 5000"),
        ({"full_round_every": 0}, r"full_round_every must be an integer in \[1, 1000000\], got 0"),
        ({"compact_nodes": -1}, r"compact_nodes must be an integer in \[0, 1000000\], got -1"),
        ({"ng_memory": "forever"}, "ng_memory must be 'call' or 'solve', got 'forever'"),
        ({"enumeration_gap": -0.1}, r"enumeration_gap must be a number in \[0, 1\], got -0.1"),
        ({"node_enumeration": 1.5}, r"node_enumeration must be a number in \[0, 1\], got 1.5"),
        ({"enumeration_wait": -1}, r"enumeration_wait must be a number in \[0, 1\], got -1"),
        ({"node_enumeration": True}, r"node_enumeration must be a number in \[0, 1\], got True"),
        ({"enumeration_labels": 5}, r"enumeration_labels must be an integer in \[1000, 1000000000\], got 5"),
        ({"strong_branching": -1}, r"strong_branching must be an integer in \[0, 10000\], got -1"),
        ({"improve_columns": "yes"}, "improve_columns must be True or False, got 'yes'"),
        ({"arc_fixing": "on"}, "arc_fixing must be True or False, got 'on'"),
        ({"inherit_duals": 0}, "inherit_duals must be True or False, got 0"),
        ({"relaxed_pricing": "no"}, "relaxed_pricing must be True or False, got 'no'"),
        ({"bogus": 1}, r"unknown parameter\(s\) for method 'bnp': bogus"),
    ],
)
def test_parameters_are_validated(method, params, message):  # replaces the contract's version (its names)
    with pytest.raises(InvalidParameterError, match=message):
        mssbcr.solve(line_single_agent(), method=method, **params)


def test_budget_tolerance_matches_the_checker():
    # one node whose round trip is over the budget by less than the checker's tolerance: it must be taken
    x = 0.5 + 0.4 * FEASIBILITY_TOL
    d = np.array([[0.0, x], [x, 0.0]])
    inst = mssbcr.Instance(depots=[[0, 0]], nodes=[[0.5, 0]], rewards=[1.0], budgets=[1.0], distances=d)
    assert mssbcr.evaluate(inst, [[0]]).feasible
    res = mssbcr.solve(inst, method="bnp", time_limit=10, warm_start=False)
    assert res.status is Status.OPTIMAL and res.reward == mssbcr.solve(inst, method="bruteforce").reward > 0


def test_workers_can_change_between_calls():
    # HiGHS sizes one thread scheduler per process at its first run; bnp resets it so workers always applies
    inst = uniform(2, 8, 3)
    values = {mssbcr.solve(inst, method="bnp", time_limit=10, workers=w).reward for w in (2, 1, 2)}
    assert len(values) == 1


_SIGINT_CHILD = """
import signal, sys, time, mssbcr
# a runner started in the background may hand SIGINT down ignored: the child takes Python's own handler back
signal.signal(signal.SIGINT, signal.default_int_handler)
from mssbcr.generators import uniform
mssbcr.solve(uniform(2, 5, 0), method="bnp", time_limit=5)
print("solving", flush=True)
res = mssbcr.solve(uniform(6, 70, 4), method="bnp", time_limit=60, warm_start=False)
print("RETURNED", res.status.value, flush=True)
"""


def test_ctrl_c_raises_keyboard_interrupt_promptly(method):  # replaces the contract's version (its parameters)
    import signal
    import subprocess
    import sys

    proc = subprocess.Popen(
        [sys.executable, "-c", _SIGINT_CHILD], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    try:
        assert proc.stdout.readline().strip() == "solving"
        time.sleep(3.0)  # inside the pricing or the master by now
        assert proc.poll() is None, "the solve ended before the interrupt: pick a harder instance"
        t0 = time.perf_counter()
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=20)
        waited = time.perf_counter() - t0
    finally:
        if proc.poll() is None:
            proc.kill()
    assert "RETURNED" not in out, f"bnp turned Ctrl-C into a normal return: {out.strip()}"
    assert "KeyboardInterrupt" in err and proc.returncode != 0
    assert waited <= 3.0 * load_factor(), f"bnp took {waited:.2f} s to stop after Ctrl-C"


@pytest.mark.parametrize("every", [None, 1, 2])
def test_every_fourth_exact_round_prices_every_type(every):
    """With many agent types some type nearly always has columns, and a round that stops there gives no bound:
    every ``full_round_every``-th round in a row (default FULL_ROUND_EVERY) prices every type, so a Lagrangian
    bound exists."""
    from solvers.exact.bnp import FULL_ROUND_EVERY, BnpParams
    from solvers.exact.bnp.core import _BranchAndPrice

    inst = mssbcr.generators.uniform(4, 12, seed=3)  # four agents, four depots and budgets: four types
    prm = BnpParams() if every is None else BnpParams(full_round_every=every)
    k = FULL_ROUND_EVERY if every is None else every
    deadline = mssbcr.Deadline.after(30.0)
    bp = _BranchAndPrice(inst, prm, deadline, 0)
    assert bp.T == 4
    allowed, forb, forced, _ = bp.apply(())
    zero_pi, zero_mu = np.zeros(inst.num_nodes), np.zeros(bp.T)
    fulls = []
    for _ in range(2 * k):
        bp.col_keys.clear()  # every pricing finds its routes again as new columns (duals 0: all improve)
        improving, ubs, _, full = bp._exact_round(
            allowed, forb, forced, zero_pi, zero_mu, zero_pi, zero_mu, None, deadline
        )
        assert improving > 0
        fulls.append(full)
    assert fulls == ([False] * (k - 1) + [True]) * 2
    assert all(np.isfinite(u) for u in ubs)  # the full round bounds every type


@pytest.mark.parametrize("seed", range(3))
def test_hand_over_to_the_compact_model_keeps_the_answer_exact(monkeypatch, seed):
    """With no time of its own (COMPACT_SHARE tiny) the root cannot converge and the compact MILP takes over:
    the result is still the optimum, with the MILP named in the stats."""
    pytest.importorskip("cvxpy")
    import solvers.exact.bnp.solver as bnp_mod  # where run reads it

    monkeypatch.setattr(bnp_mod, "COMPACT_SHARE", 1e-9)
    inst = mssbcr.generators.uniform(2, 8, seed=40 + seed)
    oracle = mssbcr.solve(inst, method="bruteforce")
    res = mssbcr.solve(inst, method="bnp", time_limit=20.0, warm_start=False)  # no incumbent to prove
    assert res.stats["compact"] == "milp" and res.stats["compact_start"] < 5.0
    assert res.status is Status.OPTIMAL and res.reward == pytest.approx(oracle.reward, abs=1e-9)
    assert res.bound == pytest.approx(oracle.reward, abs=1e-6)
    # compact_nodes=0: no hand-over, branch-and-price alone (it proves these in its own time)
    alone = mssbcr.solve(inst, method="bnp", time_limit=20.0, compact_nodes=0)
    assert "compact" not in alone.stats and alone.reward == pytest.approx(oracle.reward, abs=1e-9)


def test_no_hand_over_when_the_root_converges_or_the_instance_is_large(monkeypatch):
    import solvers.exact.bnp.solver as bnp_mod  # where run reads it

    inst = mssbcr.generators.uniform(2, 8, seed=3)
    res = mssbcr.solve(inst, method="bnp", time_limit=20.0)  # proven within its share: nothing handed over
    assert res.status is Status.OPTIMAL and "compact" not in res.stats
    monkeypatch.setattr(bnp_mod, "COMPACT_SHARE", 1e-9)
    res = mssbcr.solve(inst, method="bnp", time_limit=20.0, compact_nodes=3, warm_start=False)  # 8 nodes > 3
    assert res.status is Status.OPTIMAL and "compact" not in res.stats


def test_a_slow_tree_or_an_unconverged_root_is_handed_over():
    from solvers.exact.bnp import COMPACT_MIN_NODES
    from solvers.exact.bnp.solver import _hand_over

    assert _hand_over(False, 10**6)  # the root's pricing never converged
    assert _hand_over(True, COMPACT_MIN_NODES - 1)  # converged, but each node is expensive
    assert not _hand_over(True, COMPACT_MIN_NODES)  # a tree that moves stays with branch-and-price


def test_which_instances_may_hand_over():
    from solvers.exact.bnp import COMPACT_LONG_NODES, COMPACT_LONG_ROUTE
    from solvers.exact.bnp.solver import _may_hand_over

    assert _may_hand_over(33, 5, 40) and not _may_hand_over(41, 5, 40)  # small graphs
    assert _may_hand_over(COMPACT_LONG_NODES, COMPACT_LONG_ROUTE, 40)  # up to 64 nodes with long routes (TOP set 6)
    assert not _may_hand_over(50, COMPACT_LONG_ROUTE - 1, 40)  # <5,50>: routes of at most 17 nodes
    assert not _may_hand_over(COMPACT_LONG_NODES + 1, 60, 40)  # <10,100>: the MILP is hopeless there
    assert not _may_hand_over(10, 5, 0) and not _may_hand_over(0, 0, 40)  # off; nothing reachable


# ------------------------------------------------------------------------------------- reduced-cost fixing


@pytest.mark.parametrize("seed", range(24))
def test_arc_bounds_bound_every_route_through_the_arc(seed):
    """Reduced-cost fixing's arc bounds are a relaxation: every elementary route that fits the budget collects at
    most the bound of each of its arcs, those from the start depot and to the end included (metric, integer
    non-metric, negative prizes, a removed arc, start != end)."""
    from solvers.exact._pricing.bounds import arc_bounds

    rng = np.random.default_rng(900 + seed)
    n, cc, ce, prize = _completion_case(rng, seed)
    cs = rng.permutation(ce) if seed % 2 else ce.copy()  # start != end: another depot's arcs
    budget = float(rng.uniform(0.5, 3.0) if seed % 3 == 0 else rng.integers(2, 14))
    A = arc_bounds(cs, cc, ce, prize, budget, 64)
    assert A is not None and A.shape == (n + 1, n + 1) and not (A == np.inf).any()
    assert (A[n, :n][cs > budget] == -np.inf).all() and (A[:n, n][ce > budget] == -np.inf).all()  # no route fits
    seen = 0
    for k in range(1, n + 1):
        for perm in itertools.permutations(range(n), k):
            L = cs[perm[0]] + sum(cc[a, b] for a, b in itertools.pairwise(perm)) + ce[perm[-1]]
            if not L <= budget:
                continue
            p = float(prize[list(perm)].sum())
            for a, b in itertools.pairwise((n, *perm, n)):  # (n: the depot, as a row the start, as a column the end)
                assert p <= A[a, b] + 1e-9, (perm, a, b)
            seen += 1
    assert seen > 0 or not np.isfinite(A).any()


def test_detours_through_left_out_vertices_are_shortest_paths():
    from solvers.exact.bnp.fixing import _through

    M = np.array([[np.inf, np.inf, 5.0, 1.0], [1.0, np.inf, np.inf, 9.0], [np.inf, 1.0, np.inf, 1.0],
                  [2.0, 7.0, 3.0, np.inf]])  # fmt: skip
    _through(M, 1, 3)  # vertices 1 and 2 may be passed through; 0 may not
    assert M[0, 1] == 6.0  # 0 -> 2 -> 1
    assert M[3, 1] == 4.0  # start -> 2 -> 1
    assert M[2, 0] == 2.0  # 2 -> 1 -> 0
    assert M[0, 3] == 1.0  # kept: the direct arc is shorter


@pytest.mark.parametrize("seed", SEEDS)
def test_arc_fixing_agrees_with_bruteforce(seed):
    inst = _random_small(seed)
    oracle = mssbcr.solve(inst, method="bruteforce")
    res = mssbcr.solve(inst, method="bnp", time_limit=30, arc_fixing=True)
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9, abs=1e-12)
    assert res.bound >= oracle.reward - 1e-9


#: Instances whose tree branches after the root without cuts, MIP or dive (TOP files: metric; random ones:
#: non-metric, open paths, one type per agent).
TREE_INSTANCES = [
    pytest.param(lambda: _top("p2.2.k"), id="p2.2.k"),
    pytest.param(lambda: _top("p3.2.l"), id="p3.2.l"),
    pytest.param(lambda: random_instance(3, 30, 11, non_metric=True, open_paths=True), id="nonmetric-open"),
    pytest.param(lambda: random_instance(2, 30, 5, non_metric=True), id="nonmetric"),
]


@pytest.mark.parametrize("inst", TREE_INSTANCES)
def test_the_tree_after_fixed_arcs_keeps_the_optimum(inst):
    """Without subset-row cuts, master MIP or dive the tree branches after the root with arcs fixed (metric TOP
    files: with the detours through the vertices the pricing leaves out; non-metric, open paths, one type per
    agent); the optimum is the one found without fixing."""
    inst = inst()
    kw = dict(time_limit=60, sr_cuts=0, root_mip=False, dive=False)
    a = mssbcr.solve(inst, method="bnp", arc_fixing=True, **kw)
    b = mssbcr.solve(inst, method="bnp", arc_fixing=False, **kw)
    assert a.status is Status.OPTIMAL and b.status is Status.OPTIMAL, (a.summary(), b.summary())
    assert a.reward == pytest.approx(b.reward, rel=1e-9)
    assert a.stats["arcs_fixed"] > 0 and a.stats["nodes"] > 1 and "arcs_fixed" not in b.stats
    assert "arcs_fixed" not in mssbcr.solve(inst, method="bnp", **kw).stats  # (off by default)


@pytest.mark.parametrize("inst", TREE_INSTANCES)
def test_child_nodes_start_from_their_parents_duals(inst, monkeypatch):
    """With ``inherit_duals`` every node after the root starts its smoothing at a center, the duals its parent
    ended with (every one a vector over the nodes and one over the types); without it none does; the optimum
    is the same."""
    from solvers.exact.bnp.colgen import ColumnGeneration

    inst = inst()
    real = ColumnGeneration.column_generation
    seen: list = []

    def spy(self, *args, **kwargs):
        start = args[8] if len(args) > 8 else kwargs.get("center0")
        out = real(self, *args, **kwargs)
        seen.append((self, start, self.node_center))  # (the end: what its children get)
        return out

    monkeypatch.setattr(ColumnGeneration, "column_generation", spy)
    kw = dict(time_limit=60, sr_cuts=0, root_mip=False, dive=False, seed=0)
    res = {}
    for on in (True, False):
        seen.clear()
        res[on] = mssbcr.solve(inst, method="bnp", inherit_duals=on, **kw)
        calls = [(a, b) for bp, a, b in seen if bp is seen[-1][0]]  # (not a warm-up solve's)
        starts, ends = [a for a, _ in calls], [b for _, b in calls]
        assert res[on].stats["nodes"] > 1 and len(calls) == res[on].stats["nodes"]
        assert starts[0] is None  # the root
        if on:
            assert all(c is not None for c in starts[1:]) and ends[0] is not None
            assert any(c is ends[0] for c in starts[1:])  # the root's children: the root's own center
            assert all(len(c[0]) == inst.num_nodes and len(c[1]) >= 1 for c in starts[1:])
        else:
            assert all(c is None for c in starts)
    assert res[True].status is Status.OPTIMAL and res[False].status is Status.OPTIMAL
    assert res[True].reward == pytest.approx(res[False].reward, rel=1e-9)


@pytest.mark.parametrize("inst", TREE_INSTANCES)
def test_enumerating_tree_nodes_keeps_the_optimum(inst, monkeypatch):
    """With ``node_enumeration=1`` every converged tree node with a gap lists its subtree's routes (its forced
    nodes' rows ``= 1``, its arcs and vertices only) and solves their packing: the optimum is the one the tree
    finds without it, a proven packing's bound is at most the optimum, and on the TOP files some enumerations
    finish, at nodes with forced nodes where the tree is deeper than one branching."""
    from solvers.exact.bnp.enumeration import Enumeration

    inst = inst()
    real = Enumeration.enumerate_node
    seen: list = []

    def spy(self, state, lag, allowed, within, forb=None, forced=None, max_labels=None):
        self.stats.pop("enumeration_mip", None)
        out = real(self, state, lag, allowed, within, forb, forced, max_labels)
        seen.append((forced is not None and bool(forced.any()), out, self.stats.get("enumeration_mip")))
        return out

    monkeypatch.setattr(Enumeration, "enumerate_node", spy)
    kw = dict(time_limit=60, sr_cuts=0, root_mip=False, dive=False, seed=0)
    ref = mssbcr.solve(inst, method="bnp", node_enumeration=0.0, **kw)
    assert not seen and "node_enumerations" not in ref.stats
    res = mssbcr.solve(inst, method="bnp", node_enumeration=1.0, **kw)
    assert ref.status is Status.OPTIMAL and res.status is Status.OPTIMAL, (ref.summary(), res.summary())
    assert res.reward == pytest.approx(ref.reward, rel=1e-9)
    assert res.stats.get("node_enumerations", 0) == len(seen)
    done = [(f, out, mip) for f, out, mip in seen if out is not None]
    assert len(done) == len(seen) - res.stats.get("node_enumerations_open", 0)
    assert all(out <= ref.reward + 1e-9 for _, out, mip in done if mip == "Optimal")  # (a subtree's optimum)
    if inst.name.startswith("p"):  # the TOP files' trees have gaps whose lists are short: some finish
        assert done and (any(f for f, _, _ in done) or res.stats["nodes"] <= 3)


def _top(name: str) -> mssbcr.Instance:
    from pathlib import Path

    from mssbcr.top import read_top

    return read_top(Path(__file__).resolve().parents[3] / "instances/top/chao1996" / f"{name}.txt")
