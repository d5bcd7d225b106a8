"""Subset-row cuts in branch-and-price: the pricing kernels with cut duals against brute force, the separation
against the cuts' definition, and ``bnp`` with cuts against the brute-force optimum."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import mssbcr
from mssbcr import Status


def _cut_case(seed: int):
    """The local pricing graph of ``test_bnp._pricing_case`` (3..7 vertices, metric with positive prizes for even
    seeds, else non-metric with prizes of both signs) and 1..5 random three-vertex cuts with duals."""
    from test_bnp import _pricing_case

    cs, cc, ce, sp, tail, head, prize, budget, skip = _pricing_case(seed)
    rng = np.random.default_rng(900 + seed)
    n = len(cs)
    C = int(rng.integers(1, 6))
    sets = [tuple(sorted(rng.choice(n, 3, replace=False).tolist())) for _ in range(C)]
    duals = rng.uniform(0.0, 0.8, C)
    return (cs, cc, ce, sp, tail, head, prize), budget, skip, sets, duals


def _value(route, prize, sets, duals, mems=None) -> float:
    """A route's reduced prize with the cuts' payments: ``sigma * floor(visits to S / 2)`` per cut, or with
    limited memories ``mems`` the count restarting at every vertex outside the memory (written here from the
    definition, apart from ``solvers.exact.bnp.cuts.coefficient``)."""
    pay = 0.0
    for q, (S, d) in enumerate(zip(sets, duals, strict=True)):
        if mems is None:
            pay += d * (sum(route.count(v) for v in S) // 2)
            continue
        parts, run = [], []  # the maximal runs of the route inside the memory
        for v in route:
            if v in mems[q]:
                run.append(v)
            else:
                parts.append(run)
                run = []
        parts.append(run)
        pay += d * sum(sum(1 for v in part if v in S) // 2 for part in parts)
    return float(sum(prize[list(route)])) - pay


def _best_route(g, budget, sets, duals, mems=None) -> float:
    """The best elementary route's reduced prize net of the cuts' payments (``test_bnp._best_route``)."""
    from test_bnp import _best_route as best

    cs, cc, ce, _sp, _tail, _head, prize = g
    return best(cs, cc, ce, prize, budget, lambda route: _value(route, prize, sets, duals, mems))


@pytest.mark.parametrize("limited", [False, True], ids=["full", "limited"])
@pytest.mark.parametrize("seed", range(30))
def test_pricing_with_cut_duals_finds_the_best_route(seed, limited):
    """Both kernels, with parity states per cut, find the best elementary route's prize net of the cut payments
    (metric with the skip rule, non-metric with negative prizes; full memory, or random limited memories whose
    outside vertices reset a cut's count), every returned value is its route's, and a search stopped early
    still bounds it."""
    from solvers.exact._pricing import Graph, bidir_pricing, cut_bits, label_pricing, ng_bits

    gt, budget, skip, sets, duals = _cut_case(seed)
    g = Graph(*gt)
    n = len(gt[0])
    member = np.zeros((n, len(sets)), dtype=bool)
    for c, S in enumerate(sets):
        member[list(S), c] = True
    mems = None
    if limited:
        rng = np.random.default_rng(700 + seed)
        memory = member | (rng.random(member.shape) < 0.4)
        mems = [frozenset(np.flatnonzero(memory[:, c]).tolist()) for c in range(len(sets))]
        cuts = cut_bits(member, duals, memory)
    else:
        cuts = cut_bits(member, duals)
    truth = _best_route(gt, budget, sets, duals, mems)
    succ = np.tile(np.arange(n, dtype=np.int64), (n, 1))
    stop = np.zeros(1, dtype=np.int64)
    ng = ng_bits(np.ones((n, n), dtype=bool))
    for qb in (0, 64):
        for out in (
            label_pricing(g, budget, 0.0, succ, n, 4, 10**8, 10**6, skip, ng, stop, qb, cuts),
            bidir_pricing(g, budget, 0.0, 4, 10**8, 10**6, skip, ng, stop, qb, cuts),
        ):
            vals, routes, m, ub, _, complete, _ = out
            assert complete
            assert ub == pytest.approx(truth, abs=1e-12)
            assert (vals[:m].max() if m else 0.0) == pytest.approx(truth, abs=1e-12)
            for q in range(m):
                route = [int(v) for v in routes[q][routes[q] >= 0]]
                assert vals[q] == pytest.approx(_value(route, gt[6], sets, duals, mems), abs=1e-12)
    halted = np.ones(1, dtype=np.int64)
    assert bidir_pricing(g, budget, 0.0, 4, 10**8, 10**6, skip, ng, halted, 64, cuts)[3] >= truth - 1e-12
    # without the cuts' duals the best is at least as good (payments only lower a route's prize)
    plain = bidir_pricing(g, budget, 0.0, 4, 10**8, 10**6, skip, ng, stop)[3]
    assert plain >= truth - 1e-12


@pytest.mark.parametrize("seed", range(6))
def test_separation_finds_exactly_the_violated_triples(seed):
    """``_violated`` against the cut's definition over every triple, and ``separate``'s choice: violated cuts
    only, most violated first, none already known, each node in at most ``PER_NODE``."""
    from solvers.exact.bnp.cuts import MIN_VIOLATION, PER_NODE, _violated, separate

    rng = np.random.default_rng(seed)
    n = 9
    routes = [tuple(rng.choice(n, int(rng.integers(1, 5)), replace=False).tolist()) for _ in range(12)]
    if seed % 2:
        routes.append((0, 1, 0))  # a cyclic ng-route: node 0 counts twice
    lam = rng.choice([0.0, 0.5, 1 / 3, 2 / 3, 1.0], len(routes))
    A = np.zeros((len(routes), n), dtype=np.int64)
    for r, route in enumerate(routes):
        for i in route:
            A[r, i] += 1
    triples, vals = _violated(A, lam, 0.0)
    truth = {}
    for S in itertools.combinations(range(n), 3):
        v = sum(x * (sum(route.count(i) for i in S) // 2) for route, x in zip(routes, lam, strict=True))
        if v > 1.0:
            truth[S] = v
    got = {tuple(int(i) for i in t): v for t, v in zip(triples, vals, strict=True)}
    assert got.keys() == truth.keys()
    for S, v in truth.items():
        assert got[S] == pytest.approx(v, abs=1e-12)
    known = set(list(truth)[:1])
    out = separate(routes, lam, known, 1000)
    assert all(S not in known and truth.get(S, 0.0) > 1.0 + MIN_VIOLATION for S in out)
    assert [truth[S] for S in out] == sorted((truth[S] for S in out), reverse=True)
    counts = {}
    for S in out:
        for i in S:
            counts[i] = counts.get(i, 0) + 1
    assert max(counts.values(), default=0) <= PER_NODE
    if truth and any(v > 1.0 + MIN_VIOLATION for S, v in truth.items() if S not in known):
        assert out  # something violated enough is found


def _cut_rows(before, sets, after, mems=None):
    """A master of 8 nodes with the columns ``before``, the cuts on ``sets`` (memories ``mems``), then the columns
    ``after``: ``(bp, {route: {row: coefficient}})`` read back from the master LP."""
    from solvers.exact.bnp import BnpParams
    from solvers.exact.bnp.core import _BranchAndPrice

    rng = np.random.default_rng(3)
    inst = mssbcr.Instance(
        depots=rng.random((1, 2)), nodes=rng.random((8, 2)), rewards=np.ones(8), budgets=[10.0, 10.0]
    )
    bp = _BranchAndPrice(inst, BnpParams(ng_size=1), mssbcr.Deadline.after(None), 0)
    bp.add_columns(0, before)
    bp.add_cuts(sets, mems)
    bp.add_columns(0, after)
    lp = bp.h.getLp()
    starts, index, value = (np.asarray(a) for a in (lp.a_matrix_.start_, lp.a_matrix_.index_, lp.a_matrix_.value_))
    out = {}
    for route in before + after:
        col = bp.col_keys[(0, route)]
        part = slice(starts[col], starts[col + 1])
        out[route] = dict(zip(index[part].tolist(), value[part].tolist(), strict=True))
    return bp, out


def test_cut_rows_hold_every_columns_coefficient():
    """A cut row added after columns holds their coefficients, and a column added after the cut gets its own:
    ``floor(visits to S / 2)``, read back from the master LP."""
    bp, cols = _cut_rows([(0, 1, 2), (1, 3), (4,), (2, 0)], [(0, 1, 2), (2, 3, 4)], [(0, 2, 1, 3), (3, 4, 5), (1, 5)])
    for route, rows in cols.items():
        for k, S in enumerate(bp.cuts):
            want = sum(route.count(i) for i in S) // 2
            assert rows.get(bp.N + bp.T + k, 0.0) == want, (route, S)
        assert bp.cut_coefficients(route) == [
            (k, float(sum(route.count(i) for i in S) // 2))
            for k, S in enumerate(bp.cuts)
            if sum(route.count(i) for i in S) >= 2
        ]


# seeds of exact_instances.random_instance (M = 2 + seed % 3, N = 15 + seed % 11, the kind by seed % 4) whose
# roots separate cuts; 1, 9, 10 and 37 are roots the cuts lower (51 of 120 seeds separate, all agree offline;
# with the searched heuristic columns, improve_moves, seed 11's root no longer separates and 13 took its place)
CUT_SEEDS = [1, 7, 9, 10, 13, 23, 31, 37]


def _with_and_without(seed: int):
    """``bnp`` with cuts (whatever the rewards) and without them on the random instance of ``seed``."""
    from exact_instances import random_instance

    kind = dict(open_paths=seed % 4 == 1, shared_depot=seed % 4 == 2, non_metric=seed % 4 == 3)
    inst = random_instance(2 + seed % 3, 15 + seed % 11, seed, **kind)
    common = dict(method="bnp", time_limit=60, warm_start=False, compact_nodes=0)
    cut = mssbcr.solve(inst, **common, sr_cuts=60, sr_per_round=10, sr_fractional=True)
    return cut, mssbcr.solve(inst, **common, sr_cuts=0)


@pytest.mark.parametrize("seed", CUT_SEEDS)
def test_bnp_with_cuts_agrees_with_bnp_without(seed):
    cut, plain = _with_and_without(seed)
    assert cut.stats["sr_cuts"] > 0
    assert cut.status is Status.OPTIMAL and plain.status is Status.OPTIMAL
    assert cut.reward == pytest.approx(plain.reward, rel=1e-9)
    assert cut.stats["root_bound"] <= plain.stats["root_bound"] + 1e-7  # (both are bounds on the same optimum)
    assert cut.stats["root_bound"] >= plain.reward - 1e-7


def test_cuts_tighten_roots():
    lower = 0
    for seed in (1, 9, 10, 37):
        cut, plain = _with_and_without(seed)
        lower += cut.stats["root_bound"] < plain.stats["root_bound"] - 1e-6
    assert lower >= 3


@pytest.mark.parametrize("seed", [71, 166, 398])
def test_bnp_with_cuts_agrees_with_bruteforce(seed):
    """Small instances (explicit non-metric matrices among them) whose roots separate cuts (full memory): the
    brute-force optimum."""
    from test_bnp import _random_small

    inst = _random_small(seed)
    res = mssbcr.solve(
        inst,
        method="bnp",
        time_limit=30,
        warm_start=False,
        compact_nodes=0,
        root_mip=False,
        sr_cuts=50,
        dive=False,
        sr_fractional=True,
        sr_memory="full",
    )
    assert res.stats.get("sr_cuts", 0) > 0
    assert res.status is Status.OPTIMAL
    assert res.reward == pytest.approx(mssbcr.solve(inst, method="bruteforce").reward, rel=1e-9, abs=1e-12)


def test_cuts_by_default_only_with_integer_rewards():
    """By default the root separates cuts where every reward is an integer (the floored bound turns a root within
    one unit into a proof), not where some reward is real (``sr_fractional`` separates them there too), and not on
    an instance that may go to the compact MILP (``compact_nodes=0`` here, else this one would)."""
    from exact_instances import random_instance

    inst = random_instance(2 + 37 % 3, 15 + 37 % 11, 37, open_paths=True)  # a root the cuts lower (above)
    real = mssbcr.solve(inst, method="bnp", time_limit=60, warm_start=False, compact_nodes=0)
    assert "sr_cuts" not in real.stats
    assert (
        mssbcr.solve(inst, method="bnp", time_limit=60, warm_start=False, compact_nodes=0, sr_fractional=True).stats[
            "sr_cuts"
        ]
        > 0
    )
    whole = inst.replace(rewards=np.round(10 * np.asarray(inst.rewards)))
    res = mssbcr.solve(whole, method="bnp", time_limit=60, warm_start=False, compact_nodes=0)
    plain = mssbcr.solve(whole, method="bnp", time_limit=60, warm_start=False, compact_nodes=0, sr_cuts=0)
    assert res.stats.get("sr_cuts", 0) > 0 and "sr_cuts" not in plain.stats
    assert res.status is Status.OPTIMAL and res.reward == pytest.approx(plain.reward)
    # an instance the compact MILP may take over (at most compact_nodes reachable nodes, a time limit): none
    assert "sr_cuts" not in mssbcr.solve(whole, method="bnp", time_limit=60, warm_start=False).stats


@pytest.mark.parametrize("seed", [1, 10])
def test_cuts_relaxed_when_the_root_takes_too_long_with_them(seed):
    """``sr_patience=0``: the root's first cuts are relaxed the moment column generation goes on after them (their
    duals are 0 from there, no more are separated), and the solve still proves the optimum without them."""
    from exact_instances import random_instance

    kind = dict(open_paths=seed % 4 == 1, shared_depot=seed % 4 == 2, non_metric=seed % 4 == 3)
    inst = random_instance(2 + seed % 3, 15 + seed % 11, seed, **kind)
    common = dict(method="bnp", time_limit=60, warm_start=False, compact_nodes=0, sr_fractional=True)
    relaxed = mssbcr.solve(inst, **common, sr_cuts=60, sr_per_round=10, sr_patience=0)
    kept = mssbcr.solve(inst, **common, sr_cuts=60, sr_per_round=10, sr_patience=float("inf"))
    plain = mssbcr.solve(inst, method="bnp", time_limit=60, warm_start=False, compact_nodes=0, sr_cuts=0)
    assert "sr_relaxed" in relaxed.stats and "sr_relaxed" not in kept.stats
    assert relaxed.stats["sr_rounds"] == 1 and 0 < relaxed.stats["sr_cuts"] <= 10
    assert relaxed.status is Status.OPTIMAL and kept.status is Status.OPTIMAL
    assert relaxed.reward == pytest.approx(plain.reward, rel=1e-9) == kept.reward
    assert relaxed.stats["root_bound"] >= plain.reward - 1e-7  # (every bound taken with the cuts stays valid)


@pytest.mark.parametrize("bad", [-1.0, "1", True, float("nan")])
def test_sr_patience_is_checked(bad):
    from exact_instances import random_instance

    with pytest.raises(mssbcr.InvalidParameterError, match="sr_patience"):
        mssbcr.solve(random_instance(2, 8, 0), method="bnp", time_limit=5, sr_patience=bad)


def _lm_coefficient(route, S, mem) -> int:
    """A route's coefficient in a limited-memory cut, from the definition: ``floor(visits to S / 2)`` summed over
    the maximal runs of the route inside the memory."""
    total, run = 0, 0
    for v in [*route, None]:
        if v is not None and v in mem:
            run += v in S
        else:
            total += run // 2
            run = 0
    return total


@pytest.mark.parametrize("seed", range(8))
def test_limited_memory_coefficients(seed):
    """``coefficient`` against the definition; never above the full-memory one; the memories of
    ``memories`` keep the full-memory coefficient of every route of the LP solution (so the cut stays as
    violated), and hold the cut's set."""
    from solvers.exact.bnp.cuts import coefficient, memories

    rng = np.random.default_rng(seed)
    n = 10
    routes = [tuple(rng.choice(n, int(rng.integers(1, 8)), replace=False).tolist()) for _ in range(15)]
    routes.append((0, 3, 1, 0, 2))  # a cyclic ng-route
    sets = [tuple(sorted(rng.choice(n, 3, replace=False).tolist())) for _ in range(6)]
    for S in sets:
        for _ in range(5):
            mem = frozenset(S) | frozenset(np.flatnonzero(rng.random(n) < 0.4).tolist())
            for r in routes:
                assert coefficient(r, S, mem) == _lm_coefficient(r, S, mem)
                assert coefficient(r, S, mem) <= coefficient(r, S, None) == sum(r.count(i) for i in S) // 2
    lam = np.where(rng.random(len(routes)) < 0.5, rng.uniform(0.1, 0.9, len(routes)), 0.0)
    mems = memories(routes, lam, sets)
    for S, mem in zip(sets, mems, strict=True):
        assert set(S) <= mem
        for c, r in enumerate(routes):
            if lam[c] > 0:
                assert coefficient(r, S, mem) == coefficient(r, S, None)


def test_limited_memory_cut_rows():
    """A limited-memory cut row holds each pooled column's limited-memory coefficient, before and after the
    cut went in, and :meth:`cut_coefficients` agrees."""
    mems = [frozenset({0, 1, 2}), frozenset({2, 3, 4, 7})]
    before = [(0, 5, 1, 2), (1, 3), (0, 1), (2, 6, 0)]
    after = [(0, 2, 6, 1, 3), (3, 7, 4, 5), (2, 4), (3, 5, 4)]
    bp, cols = _cut_rows(before, [(0, 1, 2), (2, 3, 4)], after, mems)
    for route, rows in cols.items():
        want = [_lm_coefficient(route, S, m) for S, m in zip(bp.cuts, mems, strict=True)]
        for k, w in enumerate(want):
            assert rows.get(bp.N + bp.T + k, 0.0) == w, (route, bp.cuts[k])
        assert bp.cut_coefficients(route) == [(k, float(w)) for k, w in enumerate(want) if w]
    assert bp.cut_coefficients((0, 5, 1, 2)) == [(0, 1.0)]  # 5 is outside the first memory: 0 and 1 pair up, 2 not
    assert bp.cut_coefficients((0, 2, 6, 1, 3)) == [(0, 1.0)]


@pytest.mark.parametrize("seed", CUT_SEEDS[:4])
def test_full_and_limited_memory_agree(seed):
    """``sr_memory="full"`` (the default), ``"limited"`` and ``"auto"`` all prove the optimum of the cut-free solve."""
    from exact_instances import random_instance

    kind = dict(open_paths=seed % 4 == 1, shared_depot=seed % 4 == 2, non_metric=seed % 4 == 3)
    inst = random_instance(2 + seed % 3, 15 + seed % 11, seed, **kind)
    common = dict(method="bnp", time_limit=60, warm_start=False, compact_nodes=0, sr_cuts=60, sr_per_round=10)
    full = mssbcr.solve(inst, **common, sr_fractional=True, sr_memory="full")
    limited = mssbcr.solve(inst, **common, sr_fractional=True, sr_memory="limited")
    plain = mssbcr.solve(inst, method="bnp", time_limit=60, warm_start=False, compact_nodes=0, sr_cuts=0)
    assert full.stats["sr_cuts"] > 0 and limited.stats["sr_cuts"] > 0
    assert full.stats["sr_memory"] == "full" and limited.stats["sr_memory"] == "limited"
    auto = mssbcr.solve(inst, **common, sr_fractional=True, sr_memory="auto")
    assert auto.stats["sr_memory"] == ("limited" if auto.stats["sr_route_nodes"] >= 17 else "full")
    assert auto.status is Status.OPTIMAL and auto.reward == pytest.approx(plain.reward, rel=1e-9)
    assert full.status is Status.OPTIMAL and limited.status is Status.OPTIMAL
    assert full.reward == pytest.approx(plain.reward, rel=1e-9) == limited.reward


@pytest.mark.parametrize("bad", ["partial", 1, None])
def test_sr_memory_is_checked(bad):
    from exact_instances import random_instance

    with pytest.raises(mssbcr.InvalidParameterError, match="sr_memory"):
        mssbcr.solve(random_instance(2, 8, 0), method="bnp", time_limit=5, sr_memory=bad)


@pytest.mark.parametrize("seed", [71, 166, 398])
def test_limited_memory_cuts_agree_with_bruteforce(seed):
    """As :func:`test_bnp_with_cuts_agrees_with_bruteforce`, the cuts' memories limited (metric and non-metric)."""
    from test_bnp import _random_small

    inst = _random_small(seed)
    res = mssbcr.solve(
        inst, method="bnp", time_limit=30, warm_start=False, compact_nodes=0, root_mip=False, sr_cuts=50,
        dive=False, sr_fractional=True, sr_memory="limited",
    )  # fmt: skip
    assert res.stats.get("sr_cuts", 0) > 0
    assert res.status is Status.OPTIMAL
    assert res.reward == pytest.approx(mssbcr.solve(inst, method="bruteforce").reward, rel=1e-9, abs=1e-12)
