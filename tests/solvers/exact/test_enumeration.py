"""Route enumeration at the root of ``bnp`` (``solvers/exact/bnp/enumeration.py``): the kernel lists exactly
the routes a brute force lists, and a root closed by enumeration certifies the brute-force optimum."""

from __future__ import annotations

import itertools
from pathlib import Path

import numpy as np
import pytest
from exact_instances import pricing_graph, random_instance, uniform

import mssbcr
from mssbcr import Status

pytest.importorskip("highspy")
pytest.importorskip("numba")


def _length(g, route):
    return g.cs[route[0]] + sum(g.cc[a, b] for a, b in itertools.pairwise(route)) + g.ce[route[-1]]


@pytest.mark.parametrize("seed", range(12))
def test_the_kernel_lists_every_route_above_the_threshold(seed):
    from solvers.exact._pricing.enumeration import enumerate_routes

    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 8))
    g = pricing_graph(rng, n, metric=seed % 3 != 0)
    budget, thr = float(rng.uniform(0.8, 2.5)), float(rng.uniform(-0.5, 1.5))
    stop = np.zeros(1, np.int64)
    starts, verts, prizes, lengths, complete, _ = enumerate_routes(g, budget, thr, 100_000, 100_000, stop, 64)
    assert complete
    got: dict[frozenset, list[float]] = {}
    for q in range(len(prizes)):
        route = tuple(verts[starts[q] : starts[q + 1]])
        assert prizes[q] == pytest.approx(g.prize[list(route)].sum())
        assert lengths[q] == pytest.approx(_length(g, route), rel=1e-12)
        got.setdefault(frozenset(route), []).append(_length(g, route))
    want: dict[frozenset, float] = {}
    for k in range(1, n + 1):
        for route in itertools.permutations(range(n), k):
            if _length(g, route) <= budget and g.prize[list(route)].sum() >= thr:
                want[frozenset(route)] = min(want.get(frozenset(route), np.inf), _length(g, route))
    assert set(got) == set(want)
    for s, lengths in got.items():  # one route per last vertex, the shortest among them the shortest of all
        assert min(lengths) == pytest.approx(want[s], rel=1e-12)


def _elementary_routes(g, budget, thr):
    """Every elementary route of ``g`` within ``budget`` with prize ``>= thr``, by depth-first search (arcs are
    positive: a path longer than the budget has no completion): ``{visited set: shortest length}``."""
    n, want = len(g.prize), {}

    def walk(route, length, prize):
        total = length + g.ce[route[-1]]
        if total <= budget and prize >= thr:
            key = frozenset(route)
            want[key] = min(want.get(key, np.inf), total)
        for x in range(n):
            if x not in route and length + g.cc[route[-1], x] <= budget:
                walk([*route, x], length + g.cc[route[-1], x], prize + g.prize[x])

    for x in range(n):
        if g.cs[x] <= budget:
            walk([x], g.cs[x], g.prize[x])
    return want


@pytest.mark.parametrize("seed", [100, 101, 103])
def test_the_kernel_lists_elementary_routes_through_vertices_past_the_53rd(seed):
    # a visited set with a vertex of index 53 or more once lost its low bits (numba unified the depot's int 0
    # with the uint64 set to float64): routes came back through vertex 0 twice and the packing MIP was not built
    from solvers.exact._pricing.enumeration import enumerate_routes

    rng = np.random.default_rng(seed)
    g = pricing_graph(rng, 70, metric=True)
    budget, thr = 0.55, 0.5
    starts, verts, prizes, lengths, complete, _ = enumerate_routes(
        g, budget, thr, 2_000_000, 500_000, np.zeros(1, np.int64), 64
    )
    assert complete
    routes = [tuple(int(v) for v in verts[starts[q] : starts[q + 1]]) for q in range(len(prizes))]
    assert all(len(set(r)) == len(r) for r in routes)
    assert any(max(r) - min(r) > 52 for r in routes)  # sets whose low bits a float64 loses
    want = _elementary_routes(g, budget, thr)
    got: dict[frozenset, float] = {}
    for r, length in zip(routes, lengths, strict=True):
        got[frozenset(r)] = min(got.get(frozenset(r), np.inf), float(length))
    assert set(got) == set(want)
    for key, length in got.items():
        assert length == pytest.approx(want[key], rel=1e-12)


def test_the_kernel_gives_up_past_its_label_limit():
    from solvers.exact._pricing.enumeration import enumerate_routes

    g = pricing_graph(np.random.default_rng(0), 12, metric=True)
    *_, complete, labels = enumerate_routes(g, 3.0, -10.0, 1000, 100_000, np.zeros(1, np.int64), 64)
    assert not complete and labels <= 1000


# roots 2-6% above the optimum (without a warm start or an incumbent search), metric and non-metric with open paths
@pytest.mark.parametrize(
    "inst",
    [uniform(2, 14, 34), *(random_instance(2, 9, s, non_metric=True, open_paths=True) for s in (26, 31, 38))],
    ids=["uniform-2x14", "nonmetric-open-26", "nonmetric-open-31", "nonmetric-open-38"],
)
def test_a_root_closed_by_enumeration_certifies_the_optimum(inst):
    oracle = mssbcr.solve(inst, method="milp" if inst.num_nodes > 9 else "bruteforce", time_limit=60)
    assert oracle.status is Status.OPTIMAL
    # no warm start and no incumbent search: the root leaves a gap that only the enumeration closes
    res = mssbcr.solve(
        inst,
        method="bnp",
        time_limit=60,
        enumeration_gap=1.0,
        enumeration_wait=0.0,
        warm_start=False,
        root_mip=False,
        dive=False,
    )
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9)
    assert res.bound >= oracle.reward - 1e-9
    assert res.stats["root_bound"] > 1.01 * res.reward  # the root left a gap, and the enumeration closed it there
    assert res.stats["enumerated_routes"] > 0 and res.stats["nodes"] == 1
    assert res.stats["enumeration_mip"] in ("Optimal", "optimal", "infeasible", "reduced")


@pytest.mark.parametrize(
    "inst",
    [uniform(2, 14, 34), *(random_instance(2, 9, s, non_metric=True, open_paths=True) for s in (26, 31))],
    ids=["uniform-2x14", "nonmetric-open-26", "nonmetric-open-31"],
)
def test_every_level_of_the_root_enumeration_certifies_a_valid_bound(inst, monkeypatch):
    # the root's enumeration lists above levels in turn (a quarter of the gap below the Lagrangian, then 1, 2, 4
    # units below the bound proved): each listing's bound holds for the optimum, and the last one proves it
    from solvers.exact.bnp.enumeration import Enumeration

    oracle = mssbcr.solve(inst, method="milp" if inst.num_nodes > 9 else "bruteforce", time_limit=60)
    calls: list[tuple[float | None, float | None]] = []
    real = Enumeration.enumerate_node

    def spy(self, state, lag, allowed, within, *args, **kw):
        out = real(self, state, lag, allowed, within, *args, **kw)
        calls.append((kw.get("level"), out))
        return out

    monkeypatch.setattr(Enumeration, "enumerate_node", spy)
    kw = dict(enumeration_gap=1.0, enumeration_wait=0.0, warm_start=False, root_mip=False, dive=False)
    res = mssbcr.solve(inst, method="bnp", time_limit=60, **kw)
    assert res.status is Status.OPTIMAL and res.reward == pytest.approx(oracle.reward, rel=1e-9)
    assert calls and calls[-1][1] is not None
    for level, bound in calls:
        assert bound is None or bound >= oracle.reward - 1e-9, (level, bound, oracle.reward)
        if level is not None and bound is not None and bound > oracle.reward + 1e-9:
            assert bound <= level + 1e-9  # (a level above the optimum: no listed packing beats it)
    assert res.stats["enumeration_levels"] == len(calls)


def _random_pool(seed: int, N: int = 7, K: int = 18, T: int = 2):
    """``K`` random columns over ``N`` nodes and ``T`` types (``(type, route)``), integer rewards 1-9."""
    rng = np.random.default_rng(seed)
    r = rng.integers(1, 10, N).astype(float)
    cols = []
    for _ in range(K):
        route = tuple(int(v) for v in rng.choice(N, int(rng.integers(1, 4)), replace=False))
        cols.append((int(rng.integers(0, T)), route))
    return r, cols, [int(m) for m in rng.integers(1, 3, T)]


def _packings(cols, m, N, forced=()):
    """Every packing of ``cols`` (node rows <= 1, the ``forced`` nodes' = 1, type ``t`` at most ``m[t]``)."""
    for k in range(len(cols) + 1):
        for S in itertools.combinations(range(len(cols)), k):
            nodes = [v for c in S for v in cols[c][1]]
            if len(nodes) != len(set(nodes)) or not set(forced) <= set(nodes):
                continue
            if all(sum(cols[c][0] == t for c in S) <= m[t] for t in range(len(m))):
                yield S


@pytest.mark.parametrize("seed", range(8))
def test_the_pool_reduction_keeps_every_column_of_a_better_packing(seed):
    """The pool's LP with its clique cuts (:func:`solvers.exact.bnp.packing.reduce_pool`) bounds every packing
    worth at least the target and keeps each of its columns, the target set near the best so that some columns
    go; every cut is a clique of the conflict graph."""
    from solvers.exact.bnp.packing import pool_matrix, reduce_pool

    r, cols, m = _random_pool(seed)
    N, T = r.size, len(m)
    A = pool_matrix(cols, N, T)
    cost = np.asarray(A[:N].T @ r)
    lo, hi = np.zeros(N + T), np.concatenate([np.ones(N), np.asarray(m, float)])
    values = {S: float(cost[list(S)].sum()) for S in _packings(cols, m, N)}
    best = max(values.values())
    for target in (best - 3, best, best + 1):
        out = reduce_pool(A, cost, lo, hi, N, sum(m), target, 1e-9, mssbcr.Deadline.after(None))
        assert out is not None
        bound, keep, cliques = out
        assert target > best or bound >= best - 1e-9
        for S, v in values.items():
            if v >= target:
                assert keep[list(S)].all(), (target, S)
        for q in cliques:  # (every clique cut's columns pairwise share a node, and are kept ones)
            assert keep[q].all()
            for a, b in itertools.combinations(q, 2):
                assert set(cols[a][1]) & set(cols[b][1]), (a, b)


@pytest.mark.parametrize("seed", range(6))
def test_the_cpsat_packing_is_the_brute_force_one(seed):
    """:func:`solvers.exact.bnp.packing.solve_cpsat` on small pools: the best packing worth at least the target, or
    infeasible where none is, with forced nodes too."""
    from solvers.exact.bnp.packing import pool_matrix, solve_cpsat

    r, cols, m = _random_pool(seed)
    N, T = r.size, len(m)
    A = pool_matrix(cols, N, T)
    w = np.rint(np.asarray(A[:N].T @ r)).astype(np.int64)
    hi = np.concatenate([np.ones(N), np.asarray(m, float)])
    for forced in ((), (int(seed % N),)):
        lo = np.zeros(N + T)
        lo[list(forced)] = 1.0
        values = [int(w[list(S)].sum()) for S in _packings(cols, m, N, forced)]
        best = max(values, default=None)
        for target in (best - 2, best, best + 1) if best is not None else (0,):
            status, chosen, bound = solve_cpsat(A, w, lo, hi, N, target, 1, mssbcr.Deadline.after(10.0))
            if best is None or target > best:
                assert status == "infeasible" and chosen is None
            else:
                assert status == "optimal" and bound == best and int(w[chosen].sum()) == best
                assert tuple(sorted(int(c) for c in chosen)) in set(_packings(cols, m, N, forced))


def test_a_cutoff_between_two_units_still_finds_the_optimum():
    """With integer rewards and a cutoff half a unit below the optimum, the root enumeration lists the routes of
    every solution above the cutoff (a better solution is worth the cutoff's floor plus one unit, not the cutoff
    plus one): the optimum is found and certified."""
    from mssbcr.top import read_top

    inst = read_top(Path(__file__).resolve().parents[3] / "instances" / "top" / "chao1996" / "p2.2.k.txt")
    ref = mssbcr.solve(inst, method="bnp", time_limit=60)
    assert ref.status is Status.OPTIMAL
    kw = dict(time_limit=60, enumeration_gap=1.0, enumeration_wait=0.0, warm_start=False, root_mip=False, dive=False)
    res = mssbcr.solve(inst, method="bnp", cutoff=ref.reward - 0.5, **kw)
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == ref.reward and res.stats.get("enumerated_routes", 0) > 0
