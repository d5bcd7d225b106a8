"""Preprocessing and root cuts never cut off an optimal tour: checked against the brute-force optima."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from exact_instances import TINY, random_instance

import mssbcr
from mssbcr import FEASIBILITY_TOL
from solvers.exact._common import agent_graphs, shortest_paths, symmetry_classes
from solvers.exact._cuts import pair_conflicts, root_cuts


def _relaxed(inst):
    return [float(b) + FEASIBILITY_TOL * max(1.0, float(b)) for b in inst.budgets]


@pytest.mark.parametrize(("name", "make"), TINY, ids=[n for n, _ in TINY])
def test_optimal_tours_survive_preprocessing_and_cuts(name, make):
    inst = make()
    opt = mssbcr.solve(inst, method="bruteforce").solution
    graphs = agent_graphs(inst, inst.dist, _relaxed(inst), preprocess=True)
    cuts = root_cuts(graphs, inst.rewards, inst.num_nodes, symmetry_classes(inst), seconds=5.0)
    for k, (g, tour) in enumerate(zip(graphs, opt.tours, strict=True)):
        vert = {int(i): v + 1 for v, i in enumerate(g.nodes)}
        assert set(tour) <= set(vert), f"{name}: agent {k} lost a node of the optimum"
        seq = [0, *(vert[i] for i in tour), 0] if tour else []
        arcs = set(g.arcs)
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


def test_shortest_paths_fix_a_non_metric_matrix():
    d = np.array([[0.0, 5.0, 1.0], [5.0, 0.0, 1.0], [1.0, 1.0, 0.0]])
    assert shortest_paths(d)[0, 1] == 2.0
