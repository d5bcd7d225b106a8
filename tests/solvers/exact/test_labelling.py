"""The labelling's store and order (issue 25): the shortest-first heap, the per-vertex segments, the sorted
unreachable test, and strong branching on the column pool. Each part is checked against the plain version it
replaced, on random inputs (non-metric and with infinite entries where the real graphs have them)."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from exact_instances import pricing_graph, uniform

import mssbcr
from mssbcr import Status

pytest.importorskip("highspy")
pytest.importorskip("numba")


@pytest.mark.parametrize("seed", range(20))
def test_sorted_unreachable_adds_exactly_the_vertices_the_plain_scan_adds(seed):
    from solvers.exact._pricing.labels import _reach_order, _unreachable, _unreachable_sorted

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 140))
    W = max(1, (n + 63) // 64)
    sp = rng.uniform(0, 3, (n, n)) * (rng.random((n, n)) < 0.9)
    sp[rng.random((n, n)) < 0.05] = np.inf
    tail = rng.uniform(0, 3, n)
    tail[rng.random(n) < 0.05] = np.inf
    if seed % 3 == 0:  # ties and values at the budget exactly
        sp = np.round(sp * 4) / 4
        tail = np.round(tail * 4) / 4
    uord, uval = _reach_order(sp, tail, n)
    for _ in range(50):
        x = int(rng.integers(0, n))
        budget = float(rng.uniform(0, 8))
        L1 = float(rng.choice([rng.uniform(0, budget), budget - 2.0, budget - 2.25, 0.0]))
        U0 = rng.integers(0, 2**63, W, dtype=np.int64).astype(np.uint64) * np.uint64(rng.random() < 0.5)
        a, b = U0.copy(), U0.copy()
        _unreachable(a, x, L1, sp, tail, budget, n)
        _unreachable_sorted(b, x, L1, sp, tail, budget, uord, uval)
        assert np.array_equal(a, b)


@pytest.mark.parametrize("seed", range(10))
def test_heap_pops_in_length_order(seed):
    from solvers.exact._pricing.search import _heap_pop, _heap_push

    rng = np.random.default_rng(seed)
    keys = rng.choice([rng.uniform(0, 10, 300), np.round(rng.uniform(0, 10, 300))])  # with ties
    hk, hi, hs = np.empty(300), np.empty(300, dtype=np.int32), 0
    popped = []
    for j, key in enumerate(keys):
        hs = _heap_push(hk, hi, hs, float(key), j)
        if rng.random() < 0.3:  # interleaved pops
            popped.append(keys[hi[0]])
            assert hk[0] == min(keys[hi[:hs]])
            key, j, hs = _heap_pop(hk, hi, hs)
            assert key == keys[j]
    while hs:
        popped.append(keys[hi[0]])
        assert hk[0] == min(keys[hi[:hs]])
        key, j, hs = _heap_pop(hk, hi, hs)
        assert key == keys[j]
    assert len(popped) == len(keys) and sorted(popped) == sorted(keys)


@pytest.mark.parametrize("seed", range(6))
def test_segments_hold_the_labels_the_linked_lists_hold(seed):
    """The same sequence of labels offered to the segment store and to a plain reference (each vertex's live
    labels in a Python list, the new label checked against all of them, dominated ones removed): the same
    verdicts and the same labels left alive. Odd seeds give the labels cut parities: a label odd in a cut the
    other is even in counts that cut's dual less."""
    from solvers.exact._pricing.labels import _covers, _dominated, _new_segments, _prize_bits, _seg_insert

    rng = np.random.default_rng(seed)
    n, W, cap = 5, 1, 4000
    prize = rng.uniform(-1, 2, n)
    pos, ppos = _prize_bits(prize, n, W)
    lL, lP, lU = np.empty(cap), np.empty(cap), np.empty((cap, W), dtype=np.uint64)
    lC = np.zeros((cap, 1), dtype=np.uint64)
    sig = np.zeros(64)
    sig[:3] = [0.0, 1.5, 4.0] if seed % 2 else 0.0

    def pen(a, b):  # the duals of the cuts odd in a and even in b
        return sum(sig[k] for k in range(3) if (int(a[0]) >> k) & 1 and not (int(b[0]) >> k) & 1)

    lists: list[list[int]] = [[] for _ in range(n)]  # the reference store
    s0, sn, sc, sL, sP, sI, end = _new_segments(n, 2)  # small segments: they move and the pool grows
    alive2 = np.zeros(cap, dtype=bool)
    count = 0
    for _ in range(cap):
        x = int(rng.integers(0, n))
        L1, P1 = float(rng.integers(0, 30)), float(rng.integers(0, 30))
        U = np.array([rng.integers(0, 32)], dtype=np.uint64)
        C = np.array([rng.integers(0, 8) if seed % 2 else 0], dtype=np.uint64)
        skip = bool(seed % 3 == 1)
        d1 = any(
            lL[e] <= L1
            and lP[e] - pen(lC[e], C) >= P1
            and _covers(lU[e], U, W, skip, lL[e] + 0.5 <= L1, lP[e] - pen(lC[e], C) - P1, pos, ppos)
            for e in lists[x]
        )
        d2, _w = _dominated(x, L1, P1, U, C, s0, sn, sL, sP, sI, lU, lC, sig, alive2, W, skip, 0.5, pos, ppos, seed % 2)
        assert d1 == d2
        if d1:
            continue
        lists[x] = [
            e
            for e in lists[x]
            if not (
                L1 <= lL[e]
                and P1 - pen(C, lC[e]) >= lP[e]
                and _covers(U, lU[e], W, skip, L1 + 0.5 <= lL[e], P1 - pen(C, lC[e]) - lP[e], pos, ppos)
            )
        ]
        lL[count], lP[count], lU[count], lC[count] = L1, P1, U, C
        lists[x].append(count)
        alive2[count] = True
        sL, sP, sI, end = _seg_insert(x, L1, P1, count, s0, sn, sc, sL, sP, sI, end)
        count += 1
    live = sorted(e for vertex in lists for e in vertex)
    assert live == [c for c in range(count) if alive2[c]]
    for x in range(n):  # a vertex's segment holds exactly its live labels
        held = sorted(int(i) for i in sI[s0[x] : s0[x] + sn[x]])
        assert held == sorted(lists[x])


def test_strong_branching_ranks_candidates_and_keeps_the_optimum():
    inst = uniform(3, 30, seed=5)  # a tree of 11 nodes
    weak = mssbcr.solve(inst, method="bnp", time_limit=60, strong_branching=1, warm_start=False, root_mip=False)
    strong = mssbcr.solve(inst, method="bnp", time_limit=60, warm_start=False, root_mip=False)
    assert weak.status is Status.OPTIMAL and strong.status is Status.OPTIMAL
    assert strong.reward == pytest.approx(weak.reward, rel=1e-9)
    assert strong.stats["nodes"] > 1 and strong.stats["strong_lps"] >= 2  # it branched, trying the pool
    assert "strong_lps" not in weak.stats


def test_candidates_start_with_the_single_candidate():
    from solvers.exact.bnp.branching import Kind, candidate, candidates

    rng = np.random.default_rng(0)
    routes = [tuple(rng.choice(12, size=int(rng.integers(1, 5)), replace=False)) for _ in range(30)]
    x = np.concatenate([np.zeros(12), rng.uniform(0, 0.6, 30)])
    rewards = rng.uniform(1, 5, 12)
    ranked = candidates(x, 12, [0] * 30, routes, rewards, 8)
    assert ranked and ranked[0] == candidate(x, 12, [0] * 30, routes, rewards)
    assert len(ranked) <= 8 and all(d.kind is Kind.RM_NODE for d in ranked)
    assert candidates(np.zeros(42), 12, [0] * 30, routes, rewards, 8) == []


@pytest.mark.parametrize("moves", [0, 10])
@pytest.mark.parametrize("seed", range(12))
def test_improved_routes_fit_the_budget_and_collect_what_they_say(seed, moves):
    from solvers.exact._pricing.improve import improve_routes

    rng = np.random.default_rng(seed)
    n = int(rng.integers(1, 30))
    pts = rng.random((n + 1, 2))
    D = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    if seed % 2:
        D = D * rng.uniform(0.3, 2.0, D.shape)  # asymmetric, no triangle inequality
    cc = D[1:, 1:].copy()
    np.fill_diagonal(cc, np.inf)
    cc[rng.random((n, n)) < 0.1] = np.inf  # arcs that branching removed
    cs, ce = D[0, 1:].copy(), D[1:, 0].copy()
    prize = rng.uniform(-1, 2, n)
    budget = float(rng.uniform(0.5, 4))
    seeds = np.full((6, n), -1, dtype=np.int32)
    for row in range(6):
        k = int(rng.integers(0, n + 1))
        seeds[row, :k] = rng.permutation(n)[:k]
    out, vals, m = improve_routes(cs, cc, ce, prize, budget, seeds, 0.0, moves)
    for q in range(m):
        r = out[q][out[q] >= 0]
        assert len(set(r.tolist())) == len(r) > 0 and (prize[r] > 0).all()
        L = cs[r[0]] + sum(cc[a, b] for a, b in itertools.pairwise(r)) + ce[r[-1]]
        assert L <= budget + 1e-9
        assert vals[q] == pytest.approx(prize[r].sum()) and vals[q] > 0.0


def test_searched_routes_beat_the_filled_ones():
    """``moves``: on a circle of sites whose seed visits them out of order, 2-opt untangles the route, the length
    saved takes more sites and an exchange swaps a poor site for a rich one; the searched route is emitted after
    the filled one of its seed and collects more."""
    from solvers.exact._pricing.improve import improve_routes

    n = 24
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False)
    pts = np.vstack([[0.0, 0.0], np.c_[np.cos(ang), np.sin(ang)]])
    D = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1))
    cc = D[1:, 1:].copy()
    np.fill_diagonal(cc, np.inf)
    cs, ce = D[0, 1:].copy(), D[1:, 0].copy()
    prize = np.linspace(1.0, 2.0, n)
    seeds = np.full((1, n), -1, dtype=np.int32)
    seeds[0, :6] = [0, 3, 1, 4, 2, 5]  # crossing itself
    budget = 6.0
    out0, vals0, m0 = improve_routes(cs, cc, ce, prize, budget, seeds, 0.0, 0)
    out, vals, m = improve_routes(cs, cc, ce, prize, budget, seeds, 0.0, 10)
    assert m0 == 1 and m == 2
    assert (out[0] == out0[0]).all() and vals[0] == vals0[0]
    assert vals[1] > vals[0] + 1.0
    r = out[1][out[1] >= 0]
    L = cs[r[0]] + sum(cc[a, b] for a, b in itertools.pairwise(r)) + ce[r[-1]]
    assert L <= budget + 1e-9 and len(set(r.tolist())) == len(r)


def test_improved_columns_keep_the_optimum():
    inst = uniform(3, 30, seed=5)
    off = mssbcr.solve(inst, method="bnp", time_limit=60, improve_columns=False, warm_start=False, root_mip=False)
    on = mssbcr.solve(inst, method="bnp", time_limit=60, warm_start=False, root_mip=False)
    assert on.status is Status.OPTIMAL and off.status is Status.OPTIMAL
    assert on.reward == pytest.approx(off.reward, rel=1e-9)
    assert on.stats.get("improve_rounds", 0) >= 1 and "improve_rounds" not in off.stats


def test_ng_route_follows_the_memory():
    """``ng_route``: a node may come back once it has left the memory (which after ``v`` keeps ``v`` and the
    remembered nodes in ``v``'s neighbourhood); growing the neighbourhoods on a route's cycles (DSSR) makes it no
    ng-route; elementary routes are ng-routes of any neighbourhoods."""
    from solvers.exact.bnp.problem import _grow_ng, ng_route

    ng = np.eye(5, dtype=bool)
    assert ng_route((0, 1, 0), ng)
    assert not ng_route((0, 0), ng)
    ng[1, 0] = True  # 1 remembers 0
    assert not ng_route((0, 1, 0), ng)
    assert ng_route((0, 1, 2, 0), ng)  # 2 forgets 0
    rng = np.random.default_rng(3)
    for _ in range(200):
        ng = rng.random((6, 6)) < 0.3
        np.fill_diagonal(ng, True)
        route = tuple(int(v) for v in rng.integers(0, 6, size=int(rng.integers(1, 9))))
        if len(set(route)) == len(route):
            assert ng_route(route, ng)
        elif ng_route(route, ng):
            _grow_ng(ng, [route])
            assert not ng_route(route, ng)


@pytest.mark.parametrize("seed", range(16))
def test_heuristic_dominance_finds_true_elementary_routes(seed):
    """``RELAXED``: the bidirectional labelling under the heuristic dominance, with elementary memory, returns
    elementary routes within the budget worth what it says, above the threshold and never above the exact
    pricing's best (odd seeds: with a subset-row cut whose dual the routes pay)."""
    from solvers.exact._pricing import bidir_pricing, cut_bits, ng_bits
    from solvers.exact._pricing.labels import RELAXED

    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 18))
    g = pricing_graph(rng, n, metric=seed % 4 != 3)
    budget, thr = float(rng.uniform(1.0, 3.0)), 0.0
    bits = ng_bits(np.ones((n, n), dtype=bool))
    cuts, S, dual = None, [], 0.0
    if seed % 2:
        S, dual = list(rng.choice(n, 3, replace=False)), float(rng.uniform(0.1, 0.6))
        member = np.zeros((n, 1), dtype=bool)
        member[S, 0] = True
        cuts = cut_bits(member, np.array([dual]))
    stop = np.zeros(1, np.int64)
    ex = bidir_pricing(g, budget, thr, 10, 2**62, 10**6, -1.0, bits, stop, 64, cuts)
    hv, hr, hm, _ub, _w, _c, _hl = bidir_pricing(g, budget, thr, 10, 2**62, 10**6, RELAXED, bits, stop, 64, cuts)
    assert ex[5]  # (the exact search finished: its best is the best)
    for q in range(hm):
        r = hr[q][hr[q] >= 0]
        assert len(set(r.tolist())) == len(r) > 0
        L = g.cs[r[0]] + sum(g.cc[a, b] for a, b in itertools.pairwise(r)) + g.ce[r[-1]]
        assert L <= budget * (1 + 1e-12) + 1e-12
        paid = dual * (sum(1 for v in r if v in S) // 2)
        assert hv[q] == pytest.approx(g.prize[r].sum() - paid, abs=1e-9)
        assert ex[2] > 0 and thr < hv[q] <= max(ex[0][: ex[2]]) + 1e-9


def test_heuristic_dominance_mostly_finds_the_best_route_with_far_fewer_labels():
    """Over 40 random graphs with an improving route: the heuristic dominance finds one on at least 90% of them
    (40 when written), the exact best on at least 40% (22), and stores fewer labels than the exact search on at
    least 90% (39)."""
    from solvers.exact._pricing import bidir_pricing, ng_bits
    from solvers.exact._pricing.labels import RELAXED

    rng = np.random.default_rng(11)
    found = best = fewer = tried = 0
    while tried < 40:
        n = int(rng.integers(10, 20))
        g = pricing_graph(rng, n, metric=tried % 4 != 3)
        budget = float(rng.uniform(1.5, 3.0))
        bits, stop = ng_bits(np.ones((n, n), dtype=bool)), np.zeros(1, np.int64)
        ex = bidir_pricing(g, budget, 0.0, 5, 2**62, 10**6, -1.0, bits, stop, 64)
        if ex[2] == 0 or not ex[5]:
            continue
        tried += 1
        hv, _hr, hm, _ub, _w, _c, hl = bidir_pricing(g, budget, 0.0, 5, 2**62, 10**6, RELAXED, bits, stop, 64)
        found += hm > 0
        best += hm > 0 and max(hv[:hm]) >= max(ex[0][: ex[2]]) - 1e-9
        fewer += hl < ex[6]
    assert found >= 36 and best >= 16 and fewer >= 36, (found, best, fewer)


def test_relaxed_pricing_keeps_the_optimum_and_prices_with_it():
    inst = uniform(3, 30, seed=5)
    kw = dict(time_limit=60, warm_start=False, root_mip=False, improve_columns=False, heuristic_neighbours=1)
    off = mssbcr.solve(inst, method="bnp", **kw)  # (off by default)
    on = mssbcr.solve(inst, method="bnp", relaxed_pricing=True, **kw)
    assert on.status is Status.OPTIMAL and off.status is Status.OPTIMAL
    assert on.reward == pytest.approx(off.reward, rel=1e-9)
    assert on.stats.get("relaxed_rounds", 0) >= 1 and "relaxed_rounds" not in off.stats
    assert on.stats["exact_pricing_calls"] < off.stats["exact_pricing_calls"]
