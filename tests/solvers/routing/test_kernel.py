"""The routing kernel against brute force on tiny tours, symmetric and asymmetric."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mssbcr import InvalidParameterError
from mssbcr.solution import tour_length as checker_length
from mssbcr.solution import within_budget
from solvers.routing import (
    best_insertion,
    build_tour,
    improve_tour,
    insertion_costs,
    is_symmetric,
    or_opt,
    removal_gains,
    tour_length,
    trim_to_budget,
    two_opt,
)


def euclid(n: int, seed: int) -> np.ndarray:
    pts = np.random.default_rng(seed).random((n, 2))
    d = np.sqrt(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(-1))
    d.setflags(write=False)  # like Instance.dist
    return d


def asym(n: int, seed: int) -> np.ndarray:
    """A strongly asymmetric matrix: Euclidean plus a random one-way toll."""
    rng = np.random.default_rng(seed)
    d = euclid(n, seed) + rng.random((n, n)) * 0.7
    np.fill_diagonal(d, 0.0)
    return d


def naive_length(d, s, e, tour) -> float:
    if len(tour) == 0:
        return 0.0
    path = [s, *tour, e]
    return float(sum(d[a, b] for a, b in itertools.pairwise(path)))


def brute(d, s, e, locs) -> float:
    return min(naive_length(d, s, e, p) for p in itertools.permutations(locs))


# --------------------------------------------------------------------------- lengths
def test_empty_tour_has_length_zero_even_between_distinct_depots():
    d = euclid(5, 0)
    assert tour_length(d, 0, 1, []) == 0.0
    assert tour_length(d, 0, 1, np.empty(0, dtype=np.int64)) == 0.0


def test_one_node_tour_length():
    d = asym(5, 1)
    assert tour_length(d, 0, 1, [3]) == pytest.approx(d[0, 3] + d[3, 1], abs=0)


@pytest.mark.parametrize("maker", [euclid, asym])
def test_length_matches_naive_sum(maker):
    d = maker(9, 2)
    tour = [5, 2, 8, 3]
    assert tour_length(d, 0, 1, tour) == pytest.approx(naive_length(d, 0, 1, tour), rel=1e-15)


def test_asymmetric_length_depends_on_direction():
    d = asym(6, 3)
    fwd = tour_length(d, 0, 0, [1, 2, 3])
    back = tour_length(d, 0, 0, [3, 2, 1])
    assert fwd != pytest.approx(back)


# --------------------------------------------------------------------------- construction and improvement
@pytest.mark.parametrize("maker", [euclid, asym])
@pytest.mark.parametrize("method", ["cheapest", "farthest", "nearest"])
@pytest.mark.parametrize("ends", [(0, 0), (0, 1)])
def test_build_tour_visits_all_and_reports_its_length(maker, method, ends):
    d = maker(10, 4)
    s, e = ends
    locs = np.arange(2, 10)
    for improve in (False, True):
        tour, length = build_tour(d, s, e, locs, method=method, improve=improve)
        assert sorted(tour.tolist()) == locs.tolist()
        assert length == pytest.approx(naive_length(d, s, e, tour), rel=1e-12)


@pytest.mark.parametrize("seed", range(6))
def test_build_and_improve_is_optimal_on_tiny_euclidean_tours(seed):
    # 2-opt + or-opt reaches the optimum on almost every 6-node Euclidean tour; these seeds are such tours,
    # checked against brute force over all 720 orders.
    d = euclid(8, seed)
    locs = list(range(2, 8))
    _, length = build_tour(d, 0, 1, locs)
    assert length == pytest.approx(brute(d, 0, 1, locs), rel=1e-12)


@pytest.mark.parametrize("seed", range(10))
def test_asymmetric_improvement_never_worse_and_close_to_brute_force(seed):
    d = asym(8, seed)
    locs = list(range(1, 8))
    start = np.random.default_rng(seed).permutation(locs)
    tour, length = improve_tour(d, 0, 0, start)
    assert length <= naive_length(d, 0, 0, start) + 1e-12
    assert length == pytest.approx(naive_length(d, 0, 0, tour), rel=1e-12)
    assert length <= 1.25 * brute(d, 0, 0, locs)


def test_two_opt_accounts_for_the_reversed_segment_on_asymmetric_matrices():
    # A one-way street: 1 -> 2 -> 3 is cheap, 3 -> 2 -> 1 is expensive. Reversing [1, 2, 3] gives shorter
    # depot edges but an expensive interior; a 2-opt that ignores the interior would take it.
    d = np.full((4, 4), 10.0)
    np.fill_diagonal(d, 0.0)
    d[1, 2] = d[2, 3] = 1.0  # forward interior: 2
    d[0, 1] = 3.0
    d[3, 0] = 3.0  # route 0-1-2-3-0 = 8
    d[0, 3] = 1.0
    d[1, 0] = 1.0  # reversed depot edges: 2, interior 20: 22
    tour, length = two_opt(d, 0, 0, [1, 2, 3])
    assert tour.tolist() == [1, 2, 3]
    assert length == 8.0
    # the reverse order is improved back to the cheap direction
    tour, length = improve_tour(d, 0, 0, [3, 2, 1])
    assert length == 8.0
    assert tour.tolist() == [1, 2, 3]


@settings(max_examples=40, deadline=None, derandomize=True)
@given(
    n=st.integers(0, 9),
    seed=st.integers(0, 10_000),
    symmetric=st.booleans(),
    ends=st.sampled_from([(0, 0), (0, 1)]),
)
def test_local_searches_never_lengthen_and_keep_the_nodes(n, seed, symmetric, ends):
    d = euclid(12, seed) if symmetric else asym(12, seed)
    s, e = ends
    tour = np.random.default_rng(seed).permutation(np.arange(2, 12))[:n]
    before = naive_length(d, s, e, tour)
    for fn in (two_opt, or_opt, improve_tour):
        out, length = fn(d, s, e, tour)
        assert sorted(out.tolist()) == sorted(tour.tolist())
        assert length <= before + 1e-12
        assert length == pytest.approx(naive_length(d, s, e, out), rel=1e-12, abs=1e-15)


def test_or_opt_moves_a_misplaced_node():
    # points on a line 0..5; tour visits 4 too early
    x = np.arange(6, dtype=float)
    d = np.abs(x[:, None] - x[None, :])
    tour, length = or_opt(d, 0, 5, [1, 4, 2, 3])
    assert tour.tolist() == [1, 2, 3, 4]
    assert length == 5.0


def test_improve_tour_max_iter_zero_returns_input():
    d = euclid(9, 5)
    tour = [8, 2, 7, 3, 6]
    out, length = improve_tour(d, 0, 0, tour, max_iter=0)
    assert out.tolist() == tour
    assert length == pytest.approx(naive_length(d, 0, 0, tour))


def test_one_node_tours_are_left_alone():
    d = asym(4, 6)
    for fn in (two_opt, or_opt, improve_tour):
        out, length = fn(d, 0, 1, [2])
        assert out.tolist() == [2]
        assert length == d[0, 2] + d[2, 1]


def test_build_tour_of_nothing_is_empty():
    d = euclid(4, 7)
    tour, length = build_tour(d, 0, 1, [])
    assert tour.size == 0
    assert length == 0.0


# --------------------------------------------------------------------------- insertion and removal
def test_insertion_into_empty_tour_costs_the_out_and_back():
    d = asym(5, 8)
    p, delta = best_insertion(d, 0, 1, [], 3)
    assert p == 0
    assert delta == d[0, 3] + d[3, 1]


@pytest.mark.parametrize("maker", [euclid, asym])
def test_insertion_deltas_match_recomputed_lengths(maker):
    d = maker(11, 9)
    tour = [4, 7, 2, 9]
    base = naive_length(d, 0, 1, tour)
    for loc in (3, 5, 6, 8, 10):
        p, delta = best_insertion(d, 0, 1, tour, loc)
        all_deltas = [naive_length(d, 0, 1, [*tour[:q], loc, *tour[q:]]) - base for q in range(len(tour) + 1)]
        assert delta == pytest.approx(all_deltas[p], abs=1e-12)
        assert delta == pytest.approx(min(all_deltas), abs=1e-12)


def test_insertion_costs_is_vectorised_best_insertion():
    d = asym(11, 10)
    tour = [4, 7, 2]
    locs = [3, 5, 6, 10]
    pos, delta = insertion_costs(d, 0, 0, tour, locs)
    assert pos.dtype == np.int64
    assert delta.dtype == np.float64
    for k, loc in enumerate(locs):
        assert (int(pos[k]), float(delta[k])) == best_insertion(d, 0, 0, tour, loc)


@pytest.mark.parametrize("maker", [euclid, asym])
def test_removal_gains_match_recomputed_lengths(maker):
    d = maker(9, 11)
    tour = [3, 8, 5, 6]
    base = naive_length(d, 0, 1, tour)
    gains = removal_gains(d, 0, 1, tour)
    for p in range(len(tour)):
        rest = tour[:p] + tour[p + 1 :]
        assert gains[p] == pytest.approx(base - naive_length(d, 0, 1, rest), abs=1e-12)


def test_removing_the_only_node_saves_the_whole_tour():
    d = asym(5, 12)
    assert removal_gains(d, 0, 1, [4])[0] == d[0, 4] + d[4, 1]
    assert removal_gains(d, 0, 1, []).shape == (0,)


# --------------------------------------------------------------------------- trimming to a budget
def naive_trim(d, s, e, tour, rewards, budget):
    """The contract spelt out: drop the first position with the least reward per recomputed saving."""
    tour, rewards = list(tour), list(rewards)
    while tour and not within_budget(checker_length(d, s, e, tour), budget):
        base = naive_length(d, s, e, tour)
        keys = []
        for p in range(len(tour)):
            saved = base - naive_length(d, s, e, tour[:p] + tour[p + 1 :])
            keys.append(rewards[p] / saved if saved > 1e-12 else np.inf)
        p = int(np.argmin(keys))
        del tour[p], rewards[p]
    return tour


@pytest.mark.parametrize("maker", [euclid, asym])
@pytest.mark.parametrize("budget", [0.0, 0.9, 1.6, 2.5, 100.0])
def test_trim_to_budget_drops_the_least_reward_per_saving(maker, budget):
    d = maker(10, 21)
    tour = [3, 8, 5, 6, 9, 2, 4]
    rewards = np.random.default_rng(3).uniform(0.5, 2.0, len(tour))
    kept, length = trim_to_budget(d, 0, 1, tour, rewards, budget)
    assert kept.tolist() == naive_trim(d, 0, 1, tour, rewards, budget)
    assert length == checker_length(d, 0, 1, kept) and within_budget(length, budget)
    assert [v for v in tour if v in kept.tolist()] == kept.tolist()  # the order is kept


def test_trim_to_budget_on_a_non_metric_matrix_drops_a_detour_node_last():
    # the arc 0 -> 3 costs 10, the detour 0 -> 2 -> 3 costs 2: removing node 2 would lengthen the tour
    d = np.array([[0.0, 10.0, 1.0, 10.0], [10.0, 0.0, 1.0, 1.0], [1.0, 1.0, 0.0, 1.0], [10.0, 1.0, 1.0, 0.0]])
    kept, length = trim_to_budget(d, 0, 1, [2, 3], [0.1, 5.0], 2.5)
    assert kept.tolist() == [2] and length == 2.0  # node 3 goes (saving 1), though worth far more
    assert trim_to_budget(d, 0, 1, [2], [1.0], 0.5)[0].tolist() == []  # the only node saves the whole tour
    assert trim_to_budget(d, 0, 1, [2, 3], [1.0, 1.0], 7.0)[0].tolist() == [2, 3]  # within budget: as it was


def test_trim_to_budget_wants_one_reward_per_position():
    with pytest.raises(InvalidParameterError, match="rewards must hold one finite reward per tour position"):
        trim_to_budget(euclid(5, 0), 0, 0, [1, 2], [1.0], 1.0)


# --------------------------------------------------------------------------- validation and helpers
def test_is_symmetric():
    assert is_symmetric(euclid(6, 13))
    assert not is_symmetric(asym(6, 13))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda d: tour_length(d, 0, 9, [1]), "end must be a location index in \\[0, 4\\], got 9"),
        (lambda d: tour_length(d, 0, 0, [1, 7]), "tour holds location 7, outside \\[0, 4\\]"),
        (lambda d: tour_length(d, 0, 0, [1.5]), "tour must be a 1-D array of integer location indices"),
        (lambda d: build_tour(d, 0, 0, [1], method="random"), "method must be one of 'cheapest'"),
        (lambda d: best_insertion(d, 0, 0, [1], -1), "loc must be a location index in \\[0, 4\\], got -1"),
        (lambda d: improve_tour(d, 0, 0, [1], max_iter=-2), "max_iter must be None or an integer >= 0"),
        (lambda d: tour_length(d[:3], 0, 0, [1]), "dist must be a square 2-D matrix, got shape \\(3, 5\\)"),
    ],
)
def test_bad_arguments_raise_naming_them(call, message):
    with pytest.raises(InvalidParameterError, match=message):
        call(euclid(5, 14))


@pytest.mark.parametrize("symmetric", [True, False])
@pytest.mark.parametrize("seed", range(4))
def test_perturbation_never_lengthens_keeps_the_nodes_and_is_deterministic(seed, symmetric):
    from solvers.routing.kernel import make_route_nb, perturb_route_nb, route_length_nb

    rng = np.random.default_rng(seed)
    n = 30
    d = np.array(euclid(n + 2, seed)) if symmetric else rng.uniform(0.1, 1.0, size=(n + 2, n + 2))
    np.fill_diagonal(d, 0.0)
    tour, _ = build_tour(d, 0, 1, np.arange(2, n + 2))
    tour, before = improve_tour(d, 0, 1, tour)
    runs = []
    for _ in range(2):
        r = make_route_nb(0, 1, tour)
        kept = perturb_route_nb(d, r, r.shape[0], 20, seed)
        runs.append((r.copy(), kept))
        assert r[0] == 0 and r[-1] == 1 and sorted(r[1:-1]) == list(range(2, n + 2))
        assert route_length_nb(d, r, r.shape[0]) <= before + 1e-12
    assert np.array_equal(runs[0][0], runs[1][0]) and runs[0][1] == runs[1][1]


def test_perturbation_beats_the_local_searches_on_fifty_node_tours():
    """2-opt + or-opt stop about 4 % above LKH-3 at 50 nodes (benchmarks/tsp_lkh.py); 30 kicks come within
    0.2 %. Here: on five random tours the kicks shorten the locally optimal tour by more than 1 % on average."""
    from solvers.routing.kernel import make_route_nb, perturb_route_nb, route_length_nb

    gains = []
    for seed in range(5):
        d = euclid(51, 100 + seed)
        tour, plain = build_tour(d, 0, 0, np.arange(1, 51))
        r = make_route_nb(0, 0, tour)
        perturb_route_nb(d, r, r.shape[0], 30, seed)
        gains.append(1.0 - route_length_nb(d, r, r.shape[0]) / plain)
    assert min(gains) >= 0.0 and np.mean(gains) > 0.01


def test_perturbation_leaves_short_tours_to_the_local_searches():
    from solvers.routing.kernel import make_route_nb, perturb_route_nb

    d = euclid(7, 0)
    tour, _ = build_tour(d, 0, 0, np.arange(1, 6))
    r = make_route_nb(0, 0, tour)
    assert perturb_route_nb(d, r, r.shape[0], 50, 0) == 0  # fewer than six nodes: no kicks
    assert np.array_equal(r[1:-1], tour)
