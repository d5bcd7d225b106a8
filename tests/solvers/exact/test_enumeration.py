"""Route enumeration at the root of ``bnp`` (``solvers/exact/bnp/enumeration.py``): the kernel lists exactly
the routes a brute force lists, and a root closed by enumeration certifies the brute-force optimum."""

from __future__ import annotations

import itertools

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
        inst, method="bnp", time_limit=60, enumeration_gap=1.0, warm_start=False, root_mip=False, dive=False
    )
    assert res.status is Status.OPTIMAL, res.summary()
    assert res.reward == pytest.approx(oracle.reward, rel=1e-9)
    assert res.bound >= oracle.reward - 1e-9
    assert res.stats["root_bound"] > 1.01 * res.reward  # the root left a gap, and the enumeration closed it there
    assert res.stats["enumerated_routes"] > 0 and res.stats["nodes"] == 1 and res.stats["enumeration_mip"] == "Optimal"
