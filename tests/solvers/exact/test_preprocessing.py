"""Preprocessing and root cuts never cut off an optimal tour: checked against the brute-force optima."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from exact_instances import NONMETRIC_FILES, TINY, random_instance

import mssbcr
from mssbcr import FEASIBILITY_TOL
from solvers.exact._common import agent_graphs, shortest_paths, symmetry_classes
from solvers.exact._cuts import pair_conflicts, root_cuts


def _relaxed(inst):
    return [float(b) + FEASIBILITY_TOL * max(1.0, float(b)) for b in inst.budgets]


@pytest.mark.parametrize(("name", "make"), TINY + NONMETRIC_FILES, ids=[n for n, _ in TINY + NONMETRIC_FILES])
def test_optimal_tours_survive_preprocessing_and_cuts(name, make):
    inst = make()
    opt = mssbcr.solve(inst, method="bruteforce").solution
    graphs = agent_graphs(inst, inst.dist, _relaxed(inst), preprocess=True)
    cuts = root_cuts(graphs, inst.rewards, inst.num_nodes, symmetry_classes(inst), seconds=5.0)
    for k, (g, tour) in enumerate(zip(graphs, opt.tours, strict=True)):
        vert = {int(i): v + 1 for v, i in enumerate(g.nodes)}
        assert set(tour) <= set(vert), f"{name}: agent {k} lost a node of the optimum"
        seq = [0, *(vert[i] for i in tour), 0] if tour else []
        arcs = set(g.arc_list())
        for u, v in itertools.pairwise(seq):
            assert (u, v) in arcs, f"{name}: agent {k} lost arc {(u, v)} of the optimum"
        visited = set(tour)
        for kk, i, j in cuts.pairs:
            assert not (kk == k and i in visited and j in visited), f"{name}: pair cut {(i, j)} is wrong"
        for kk, S, v in cuts.gsecs:
            if kk == k and v in visited:
                seq_nodes = [-1, *tour, -1]
                enters = any(a not in S and b in S for a, b in itertools.pairwise(seq_nodes))
                assert enters, f"{name}: GSEC {sorted(S)} -> {v} cuts off the optimum"
        for kk, K, m in cuts.cliques:
            assert kk != k or len(visited & K) <= m, f"{name}: clique cut {sorted(K)} <= {m} is wrong"


def test_root_cuts_tighten_the_lp():
    inst = random_instance(3, 12, 60)
    graphs = agent_graphs(inst, inst.dist, _relaxed(inst), preprocess=True)
    cuts = root_cuts(graphs, inst.rewards, inst.num_nodes, [], seconds=10.0)
    opt = mssbcr.solve(inst, method="milp", time_limit=30, root_cuts=False).reward
    assert cuts.lp_bound_before >= cuts.lp_bound >= opt - 1e-6


def test_pair_conflicts_on_a_line():
    # one agent at 0 with budget 4 on a line: nodes at 1.5 and -1.5 (both: 6 > 4), and at 1 (fine with 1.5)
    inst = mssbcr.Instance(depots=[[0, 0]], nodes=[[1.5, 0], [-1.5, 0], [1, 0]], rewards=[1, 1, 1], budgets=[4.0])
    graphs = agent_graphs(inst, inst.dist, [4.0], preprocess=True)
    assert pair_conflicts(graphs) == [(0, 0, 1), (0, 1, 2)]


def test_pair_conflicts_bound_a_pair_by_the_shortest_path_not_the_direct_arc():
    # depot, a, b, c: the direct arc a -> b is 10, but a -> c -> b is 2, so 0 -> a -> c -> b -> 0 (length 4) fits
    # the budget 5; bounding the pair by the direct arc (1 + 10 + 1 > 5) called a and b a conflict
    d = [[0, 1, 1, 1], [1, 0, 10, 1], [1, 10, 0, 1], [1, 1, 1, 0]]
    inst = mssbcr.Instance(
        depots=[[0, 0]], nodes=[[0, 1], [1, 0], [1, 1]], rewards=[1, 1, 1], budgets=[5.0], distances=d
    )
    graphs = agent_graphs(inst, inst.dist, [5.0], preprocess=True)
    assert pair_conflicts(graphs) == []
    assert mssbcr.solve(inst, method="bruteforce").reward == 3.0
    # with a budget of 3.9 no tour serves all three: a and b (head 1 + path 2 + tail 1 = 4) do conflict
    tight = agent_graphs(inst, inst.dist, [3.9], preprocess=True)
    assert pair_conflicts(tight) == [(0, 0, 1)]


def test_depot_bounds_are_shortest_paths_through_nodes():
    # start depot 0 -> node 1 directly costs 9, via node 0 it costs 2: head must be 2 (a valid lower bound)
    from solvers.exact._common import depot_bounds

    d = [[0, 1, 9], [1, 0, 1], [9, 1, 0]]
    inst = mssbcr.Instance(depots=[[0, 0]], nodes=[[0, 1], [1, 0]], rewards=[1, 1], budgets=[5.0], distances=d)
    head, tail = depot_bounds(inst, inst.dist, metric=False)
    assert head.tolist() == [[1.0, 2.0]] and tail.tolist() == [[1.0, 2.0]]


def test_shortest_paths_fix_a_non_metric_matrix():
    d = np.array([[0.0, 5.0, 1.0], [5.0, 0.0, 1.0], [1.0, 1.0, 0.0]])
    assert shortest_paths(d)[0, 1] == 2.0


def four_far_nodes_and_a_hub() -> mssbcr.Instance:
    """Depot at the origin, budget 4, nodes 0-3 at distance 1.5 on the four half-axes (reward 1 each) and a
    hub, node 4, at (0.3, 0.3) (reward 0). Any tour through two of nodes 0-3 is >= 1.5 + 2.12 + 1.5 > 4, so
    they form a clique of the conflict graph; the hub's arcs let the LP split its route between them."""
    pts = [[1.5, 0], [-1.5, 0], [0, 1.5], [0, -1.5], [0.3, 0.3]]
    return mssbcr.Instance(depots=[[0, 0]], nodes=pts, rewards=[1, 1, 1, 1, 0], budgets=[4.0])


def test_clique_cuts_close_the_lp_of_pairwise_conflicting_nodes():
    inst = four_far_nodes_and_a_hub()
    graphs = agent_graphs(inst, inst.dist, [4.0], preprocess=True)
    # flow LP, pair cuts and GSECs: about 1.29 nodes of 0-3 in total; the clique cut leaves the optimum, 1
    plain = root_cuts(graphs, inst.rewards, inst.num_nodes, [], seconds=5.0, cliques=False)
    assert plain.lp_bound > 1.2
    assert plain.cliques == []
    cut = root_cuts(graphs, inst.rewards, inst.num_nodes, [], seconds=5.0)
    assert frozenset({0, 1, 2, 3}) in {K for _, K, _ in cut.cliques}
    assert cut.lp_bound == pytest.approx(1.0, abs=1e-6)
    assert mssbcr.solve(inst, method="bruteforce").reward == 1.0


def test_clique_cuts_on_an_aggregated_graph_allow_one_node_per_route():
    inst = four_far_nodes_and_a_hub()
    graphs = agent_graphs(inst, inst.dist, [4.0], preprocess=True)
    # one graph standing for two identical agents: no pair cuts, each clique allows two of its nodes
    plain = root_cuts(graphs, inst.rewards, inst.num_nodes, [], seconds=5.0, caps=[2], cliques=False)
    assert plain.lp_bound > 2.2
    cut = root_cuts(graphs, inst.rewards, inst.num_nodes, [], seconds=5.0, caps=[2])
    assert len(cut.pairs) == 0
    assert cut.cliques and all(m == 2 and len(K) >= 3 for _, K, m in cut.cliques)
    assert cut.lp_bound == pytest.approx(2.0, abs=1e-6)
    two = inst.replace(budgets=[4.0, 4.0], starts=[0, 0], ends=[0, 0])
    assert mssbcr.solve(two, method="bruteforce").reward == 2.0
    assert mssbcr.solve(two, method="milp", time_limit=10).reward == 2.0
