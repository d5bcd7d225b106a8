"""mssbcr.network: a street-network instance (above DENSE_LIMIT) answers legs, neighbours and depot rows exactly
as the dense all-pairs matrix of the same graph does; from_graph keeps its checks and messages in both modes."""

from __future__ import annotations

import pickle
import re

import networkx as nx
import numpy as np
import pytest
import scipy.sparse as sp

import mssbcr
import mssbcr.instance
import mssbcr.network
from mssbcr import Instance
from mssbcr.exceptions import InstanceTooLargeError, InvalidInstanceError, InvalidParameterError
from mssbcr.network import StreetNetwork, build_from_graph, street_grid

BIG = [1e9]  # one agent that reaches everything: no warnings


def _both(monkeypatch, graph, depots, sites, **kw):
    """The dense instance of the graph and its network-backed twin (DENSE_LIMIT lowered below its size)."""
    kw.setdefault("rewards", [1.0] * len(sites))
    kw.setdefault("budgets", BIG * len(depots))
    dense = Instance.from_graph(graph, depots, sites, **kw)
    with monkeypatch.context() as m:
        m.setattr(mssbcr.instance, "DENSE_LIMIT", 1)
        net = Instance.from_graph(graph, depots, sites, **kw)
        assert net.distances is None and isinstance(net.network, StreetNetwork) and net.metric == "network"
        with pytest.raises(InstanceTooLargeError, match="above DENSE_LIMIT = 1"):
            _ = net.dist
    assert dense.distances is not None and dense.network is None
    return dense, net


def _all_legs(inst):
    L = inst.num_locations
    a, b = np.meshgrid(np.arange(L), np.arange(L), indexing="ij")
    return inst.legs(a, b)


def _nearest(sub, k):
    """Each row's k nearest other columns of a dense matrix, by (distance, index): a full sort, the reference."""
    sub = np.array(sub, dtype=float)
    np.fill_diagonal(sub, np.inf)
    order = np.lexsort((np.broadcast_to(np.arange(sub.shape[1]), sub.shape), sub), axis=1)[:, :k]
    return order, np.take_along_axis(sub, order, axis=1)


def _agree(dense, net, exact_back=True):
    """Every distance the network instance gives equals the dense matrix's (site -> depot legs: equal to
    its own back rows, and to the matrix up to rounding unless ``exact_back``)."""
    M, D, N = dense.dist, dense.num_depots, dense.num_nodes
    np.testing.assert_array_equal(net.network.all_pairs(), M)
    out, back = net.depot_distances()
    np.testing.assert_array_equal(out, M[:D, D:])
    legs = _all_legs(net)  # before any neighbour table: targeted Dijkstra rows
    np.testing.assert_array_equal(legs[D:, :D], back.T)  # the checker and the depot rows agree bit for bit
    if exact_back:
        np.testing.assert_array_equal(back, M[D:, :D].T)
        np.testing.assert_array_equal(legs, M)
    else:
        np.testing.assert_allclose(back, M[D:, :D].T, rtol=1e-12)
        np.testing.assert_array_equal(legs[:, D:], M[:, D:])
        np.testing.assert_array_equal(legs[:D, :D], M[:D, :D])
    for k in (1, 3, N - 1, N + 4):
        idx, d = net.neighbours(k)
        ridx, rd = _nearest(M[D:, D:], min(k, N - 1))
        np.testing.assert_array_equal(idx, ridx)
        np.testing.assert_array_equal(d, rd)
        assert idx.dtype == np.int64 and d.dtype == np.float64 and not idx.flags.writeable
    np.testing.assert_array_equal(_all_legs(net)[:, D:], M[:, D:])  # now also read from the neighbour tables
    assert net.diagnostics() == dense.diagnostics()


def _nx_matrix(graph, locs, weight="weight"):
    return np.array([[nx.single_source_dijkstra_path_length(graph, s, weight=weight)[t] for t in locs] for s in locs])


def test_undirected_grid_with_shared_nodes_agrees_with_the_dense_matrix(monkeypatch):
    g = street_grid(6, 7)  # unit weights: many ties, broken by site index
    rng = np.random.default_rng(3)
    sites = rng.choice(42, 14, replace=False).tolist()
    sites += [sites[0], sites[5], sites[5]]  # sites sharing a graph node (distance 0 to each other)
    depots = [sites[2], 41]  # a depot on a site's node
    dense, net = _both(monkeypatch, g, depots, sites)
    np.testing.assert_array_equal(dense.dist, _nx_matrix(g, depots + sites))
    assert not net.network.directed
    out, back = net.network.depot_rows(2)
    assert back is out  # undirected: one set of rows
    _agree(dense, net)
    idx, d = net.neighbours(3)
    assert idx[0].tolist()[0] == 14 and d[0, 0] == 0.0  # site 0's twin (site 14) comes first, at 0
    assert idx[5, :2].tolist() == [15, 16] and d[5, :2].tolist() == [0.0, 0.0]


def test_jittered_grid_agrees_with_the_dense_matrix(monkeypatch):
    g = street_grid(7, 6, spacing=2.5, jitter=0.3, seed=4)  # Euclidean float weights
    rng = np.random.default_rng(5)
    nodes = rng.choice(42, 20, replace=False).tolist()
    dense, net = _both(monkeypatch, g, nodes[:3], nodes[3:])
    np.testing.assert_array_equal(dense.dist, _nx_matrix(g, nodes))  # exactly networkx's Dijkstra
    _agree(dense, net, exact_back=False)


def _one_way_city():
    """A 5 x 6 grid whose rows are one-way streets (alternately east and west), columns two-way with
    heavier uphill arcs: asymmetric, strongly connected, weights sums of dyadic numbers (exact in floats)."""
    g = street_grid(5, 6).to_directed()
    for r in range(5):
        for c in range(5):
            u, v = r * 6 + c, r * 6 + c + 1
            g.remove_edge(*((v, u) if r % 2 == 0 else (u, v)))
    for r in range(4):
        for c in range(6):
            g[r * 6 + c][(r + 1) * 6 + c]["weight"] = 1.5
    return g


def test_one_way_streets_agree_with_the_dense_matrix(monkeypatch):
    g = _one_way_city()
    sites = [3, 7, 8, 14, 20, 21, 22, 28, 29, 0, 7]
    depots = [0, 17, 25]
    dense, net = _both(monkeypatch, g, depots, sites)
    assert net.network.directed
    M = dense.dist
    np.testing.assert_array_equal(M, _nx_matrix(g, depots + sites))
    assert not np.array_equal(M, M.T)
    _agree(dense, net)


def test_multigraph_keeps_the_lightest_parallel_edge_and_weighs_missing_attributes_one(monkeypatch):
    g = nx.MultiGraph()
    g.add_edge("a", "b", weight=4.0)
    g.add_edge("a", "b", weight=2.0)
    g.add_edge("b", "c")  # no weight attribute: 1.0
    g.add_edge("c", "c", weight=0.0)  # a self-loop changes nothing
    g.add_edge("c", "d", weight=0.0)  # a zero-length street is a street
    for v in "abcd":
        g.nodes[v]["pos"] = (0.0, 0.0)
    dense, net = _both(monkeypatch, g, ["a"], ["b", "c", "d"])
    np.testing.assert_array_equal(dense.dist[0], [0.0, 2.0, 3.0, 3.0])
    np.testing.assert_array_equal(dense.dist, _nx_matrix(g, list("abcd")))
    _agree(dense, net)


def test_sparse_matrix_input(monkeypatch):
    g = _one_way_city()
    order = list(range(30))
    A = nx.to_scipy_sparse_array(g, nodelist=order, weight="weight", format="csr")
    xy = np.array([g.nodes[v]["pos"] for v in order])
    depots, sites = [0, 17], [3, 8, 14, 22, 29]
    ref = Instance.from_graph(g, depots, sites, [1.0] * 5, BIG * 2)
    dense, net = _both(monkeypatch, A, depots, sites, pos=xy)
    assert dense == ref  # the same distances and the coordinates from the (n, 2) array
    assert net.network.directed
    _agree(dense, net)
    by_map = Instance.from_graph(A, depots, sites, {s: 1.0 for s in sites}, BIG * 2, pos={v: xy[v] for v in order})
    assert by_map == ref
    sym = sp.csr_matrix(nx.to_scipy_sparse_array(street_grid(3, 3), nodelist=range(9)))
    with monkeypatch.context() as m:
        m.setattr(mssbcr.instance, "DENSE_LIMIT", 1)
        undirected = Instance.from_graph(sym, [0], [4, 8], [1.0, 1.0], BIG, pos=np.zeros((9, 2)))
    assert not undirected.network.directed  # a symmetric matrix is an undirected graph
    assert Instance.from_graph(sym, [0], [4, 8], [1.0, 1.0], BIG, pos=None).coords.shape == (3, 2)  # MDS


def test_pickle_round_trip_drops_the_caches_and_keeps_every_answer(monkeypatch):
    g = street_grid(5, 5, jitter=0.2, seed=1)
    dense, net = _both(monkeypatch, g, [0, 24], [3, 7, 12, 13, 18, 21])
    want_idx, want_d = net.neighbours(3)
    want_legs = _all_legs(net)
    again = pickle.loads(pickle.dumps(net))
    assert again == net and again.network == net.network
    assert again.network._knn == {} and again.network._rows == {}  # the network's caches stay behind
    copy = pickle.loads(pickle.dumps(net.network))
    assert copy == net.network and copy.num_locations == 8 and not copy.data.flags.writeable
    with monkeypatch.context() as m:
        m.setattr(mssbcr.instance, "DENSE_LIMIT", 1)
        fresh = Instance(depots=net.depots, nodes=net.nodes, rewards=net.rewards, budgets=net.budgets, network=copy)
    for inst in (again, fresh):
        np.testing.assert_array_equal(_all_legs(inst), want_legs)
        idx, d = inst.neighbours(3)
        np.testing.assert_array_equal(idx, want_idx)
        np.testing.assert_array_equal(d, want_d)
    assert net.replace(name="other").network is net.network
    assert net != dense and net == net.replace()
    with pytest.raises(TypeError):
        hash(net.network)


def test_legs_cache_is_bounded_and_chunked_rows_are_the_same(monkeypatch):
    g = street_grid(8, 8, jitter=0.1, seed=2)
    rng = np.random.default_rng(0)
    nodes = rng.choice(64, 30, replace=False).tolist()
    dense, net = _both(monkeypatch, g, nodes[:2], nodes[2:])
    monkeypatch.setattr(mssbcr.network, "LEG_ROWS_CACHED", 3)
    monkeypatch.setattr(mssbcr.network, "_CHUNK_BYTES", 8 * 64 * 2)  # two Dijkstra rows per chunk
    network = net.network
    a = rng.integers(2, 30, 200)
    b = rng.integers(2, 30, 200)
    np.testing.assert_array_equal(network.legs(a, b), dense.dist[a, b])
    assert len(network._rows) <= 3
    np.testing.assert_array_equal(network.legs(a.reshape(10, 20), b.reshape(10, 20)), dense.dist[a, b].reshape(10, 20))
    np.testing.assert_array_equal(network.all_pairs(), dense.dist)
    assert network.legs(np.zeros(0, dtype=int), np.zeros(0, dtype=int)).shape == (0,)


# ------------------------------------------------------------------------------------- from_graph errors
def _street():
    g = nx.Graph()
    for u, v, w in [("a", "b", 1.0), ("b", "c", 1.0), ("c", "d", 2.0)]:
        g.add_edge(u, v, weight=w)
    for k, v in enumerate("abcd"):
        g.nodes[v]["pos"] = (float(k), 0.0)
    return g


def _with(graph, edit):
    edit(graph)
    return graph


@pytest.mark.parametrize("limit", [5_000, 1], ids=["dense", "network"])
@pytest.mark.parametrize(
    ("graph", "kwargs", "message"),
    [
        (_street(), dict(depots=["a"], sites=["z"]), "sites[0] = 'z' is not a node of the graph"),
        (_street(), dict(depots=["q"], sites=["b"]), "depots[0] = 'q' is not a node of the graph"),
        (
            _with(_street(), lambda g: g.add_edge("c", "d", weight=float("nan"))),
            dict(depots=["a"], sites=["b"]),
            "edge ('c', 'd') weight must be finite and >= 0, got nan",
        ),
        (
            _with(_street(), lambda g: g.add_edge("c", "d", weight="3")),
            dict(depots=["a"], sites=["b"]),
            "edge ('c', 'd') weight must be finite and >= 0, got '3'",
        ),
        (
            _with(_street(), lambda g: g.add_edge("c", "d", cost=-1)),
            dict(depots=["a"], sites=["b"], weight="cost"),
            "edge ('c', 'd') cost must be finite and >= 0, got -1",
        ),
        (
            _with(_street(), lambda g: g.add_node("island", pos=(0, 0))),
            dict(depots=["a"], sites=["b", "island"]),
            "graph node 'island' cannot be reached from 'a'",
        ),
        (
            nx.DiGraph([("a", "b")]),
            dict(depots=["a"], sites=["b"], pos=None),
            "graph node 'a' cannot be reached from 'b'",
        ),
        (
            nx.DiGraph([("b", "a")]),
            dict(depots=["a"], sites=["b"], pos=None),
            "graph node 'b' cannot be reached from 'a'",
        ),
        (_street(), dict(depots=["a"], sites=["b"], rewards="calls"), "site 'b' has no attribute 'calls'"),
        (_street(), dict(depots=["a"], sites=["b", "c"], rewards={"b": 1.0}), "rewards has no entry for site 'c'"),
    ],
)
def test_from_graph_errors_in_both_modes(monkeypatch, limit, graph, kwargs, message):
    kwargs = dict(rewards=[1.0] * len(kwargs["sites"]), budgets=[1.0]) | kwargs
    monkeypatch.setattr(mssbcr.instance, "DENSE_LIMIT", limit)
    with pytest.raises(InvalidInstanceError, match=re.escape(message)):
        Instance.from_graph(graph, **kwargs)


def test_positions_are_required_above_the_dense_limit(monkeypatch):
    monkeypatch.setattr(mssbcr.instance, "DENSE_LIMIT", 2)
    g = _street()
    for pos, why in [(None, "pos is None"), ("xy", "graph node 'a' has no attribute 'xy'")]:
        with pytest.raises(
            InvalidInstanceError,
            match=re.escape(
                f"pos (node positions) is required above DENSE_LIMIT = 2 locations, got 3 locations and no positions "
                f"({why})"
            ),
        ):
            Instance.from_graph(g, ["a"], ["b", "c"], [1.0, 1.0], [1.0], pos=pos)
    del g.nodes["c"]["pos"]
    with pytest.raises(InvalidInstanceError, match="graph node 'c' has no attribute 'pos'"):
        Instance.from_graph(g, ["a"], ["b", "c"], [1.0, 1.0], [1.0])
    assert Instance.from_graph(g, ["a"], ["b"], [1.0], [9.0]).metric == "matrix"  # 2 locations: dense, has pos


@pytest.mark.parametrize(
    ("graph", "kwargs", "message"),
    [
        (
            sp.csr_matrix(np.ones((3, 3))),
            dict(sites=[3]),
            "sites[0] = 3 is not a node of the graph (node indices 0..2)",
        ),
        (sp.csr_matrix(np.ones((3, 3))), dict(sites=[True]), "sites[0] = True is not a node of the graph"),
        (sp.csr_matrix(np.ones((3, 3))), dict(depots=["0"]), "depots[0] = '0' is not a node of the graph"),
        (sp.csr_matrix(np.ones((3, 2))), {}, "graph must be a square matrix, got shape (3, 2)"),
        (
            sp.csr_matrix([[0.0, -2.0], [1.0, 0.0]]),
            dict(sites=[1]),
            "edge (0, 1) weight must be finite and >= 0, got -2.0",
        ),
        (sp.csr_matrix([[0.0, 1.0], [0.0, 0.0]]), dict(sites=[1]), "graph node 0 cannot be reached from 1"),
        (
            sp.csr_matrix(np.ones((3, 3))),
            dict(rewards="calls"),
            "rewards must be a sequence or a mapping when graph is a sparse matrix (it has no node attributes)",
        ),
        (
            sp.csr_matrix(np.ones((3, 3))),
            dict(pos=np.zeros((2, 2))),
            "pos must have one row per graph node (3, 2), got shape (2, 2)",
        ),
    ],
)
def test_from_graph_errors_for_a_sparse_matrix(graph, kwargs, message):
    kwargs = dict(depots=[0], sites=[1, 2], rewards=[1.0] * len(kwargs.get("sites", [1, 2])), budgets=[1.0]) | kwargs
    with pytest.raises(InvalidInstanceError, match=re.escape(message)):
        Instance.from_graph(graph, **kwargs)


def test_build_from_graph_returns_instance_keywords(monkeypatch):
    monkeypatch.setattr(mssbcr.instance, "DENSE_LIMIT", 2)
    kw = build_from_graph(_street(), ["a"], ["b", "d"], [1.0, 2.0], [9.0], name="s")
    assert set(kw) == {"depots", "nodes", "rewards", "budgets", "starts", "ends", "name", "network"}
    assert kw["network"].locations.tolist() == [0, 1, 3]
    assert Instance(**kw).legs([0, 2], [2, 1]).tolist() == [4.0, 3.0]


# ------------------------------------------------------------------------------------- StreetNetwork itself
@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((np.ones((2, 2)), [0]), "graph must be a scipy sparse matrix, got array("),
        ((sp.csr_matrix(np.ones((2, 3))), [0]), "graph must be a square matrix, got shape (2, 3)"),
        ((sp.csr_matrix([[0.0, np.inf], [1.0, 0.0]]), [0]), "edge (0, 1) weight must be finite and >= 0, got inf"),
        ((sp.csr_matrix((0, 0)), []), "graph must have at least one node, got a 0 x 0 matrix"),
        ((sp.csr_matrix(np.ones((2, 2))), [0, 2]), "locations[1] must be a graph node in [0, 1], got 2"),
        (
            (sp.csr_matrix(np.ones((2, 2))), [0.0, 1.0]),
            "locations must hold integer graph node indices, got dtype float64",
        ),
        (
            (sp.csr_matrix(np.ones((2, 2))), [[0]]),
            "locations must be a 1-D array of graph node indices, got shape (1, 1)",
        ),
        (
            (sp.csr_matrix([[0.0, 1.0], [0.0, 0.0]]), [0], False),
            "directed=False needs a symmetric graph, but edge (0, 1) weighs 1.0 and edge (1, 0) is missing",
        ),
        (
            (sp.csr_matrix([[0.0, 1.0], [2.0, 0.0]]), [0], False),
            "directed=False needs a symmetric graph, but edge (0, 1) weighs 1.0 and edge (1, 0) weighs 2.0",
        ),
        ((sp.csr_matrix(np.ones((2, 2))), [0], "yes"), "directed must be True or False, got 'yes'"),
    ],
)
def test_street_network_validates_its_input(args, message):
    with pytest.raises(InvalidInstanceError, match=re.escape(message)):
        StreetNetwork(*args)


def test_street_network_merges_duplicates_and_keeps_zero_arcs():
    coo = sp.coo_matrix(([5.0, 2.0, 0.0, 1.0], ([0, 0, 1, 2], [1, 1, 2, 0])), shape=(3, 3))  # 0->1 twice
    net = StreetNetwork(coo, [0, 1, 2, 2])
    assert net.num_arcs == 3 and net.num_graph_nodes == 3 and net.directed
    np.testing.assert_array_equal(net.all_pairs(), [[0, 2, 2, 2], [1, 0, 0, 0], [1, 3, 0, 0], [1, 3, 0, 0]])
    assert net == StreetNetwork(sp.csr_matrix(([2.0, 0.0, 1.0], ([0, 1, 2], [1, 2, 0])), shape=(3, 3)), [0, 1, 2, 2])
    assert net != StreetNetwork(coo, [0, 1, 2, 1]) and "3 graph nodes" in repr(net)
    assert net.legs(np.array([[1, 3]]), np.array([[3, 1]])).tolist() == [[0.0, 3.0]]


def test_neighbours_and_legs_refuse_what_they_cannot_answer():
    island = sp.csr_matrix(([1.0, 1.0], ([0, 1], [1, 0])), shape=(3, 3))  # node 2 has no street
    net = StreetNetwork(island, [0, 1, 2, 0], directed=False)
    with pytest.raises(InvalidInstanceError, match=re.escape("site 1 (location 2) reaches fewer than k = 1 other")):
        net.neighbours(1, 1)
    assert net.legs(np.array([2]), np.array([0])).tolist() == [np.inf]  # unreachable: inf, as scipy says
    with pytest.raises(InvalidParameterError, match=re.escape("k must be an integer in [1, 2], got 3")):
        net.neighbours(1, 3)
    with pytest.raises(InvalidParameterError, match=re.escape("D must be an integer in [1, 4], got 0")):
        net.depot_rows(0)
    with pytest.raises(InvalidInstanceError, match=re.escape("legs a and b must have one shape, got (2,) and (1,)")):
        net.legs(np.array([0, 1]), np.array([1]))
    with pytest.raises(InvalidInstanceError, match=re.escape("legs b[0] must be a location in [0, 3], got 4")):
        net.legs(np.array([0]), np.array([4]))
    with pytest.raises(InvalidInstanceError, match=re.escape("legs a must hold integer location indices, got dtype")):
        net.legs(np.array([0.5]), np.array([1]))


# ------------------------------------------------------------------------------------- street_grid
def test_street_grid():
    g = street_grid(3, 4, spacing=2.0)
    assert g.number_of_nodes() == 12 and g.number_of_edges() == 3 * 3 + 2 * 4
    assert g.nodes[5]["pos"] == (2.0, 2.0)  # row 1, column 1
    assert {w for _, _, w in g.edges(data="weight")} == {2.0}
    j = street_grid(3, 4, jitter=0.25, seed=7)
    assert nx.utils.graphs_equal(j, street_grid(3, 4, jitter=0.25, seed=7))
    for u, v, w in j.edges(data="weight"):
        assert w == pytest.approx(np.hypot(*np.subtract(j.nodes[u]["pos"], j.nodes[v]["pos"])))
        assert 0.5 <= w <= 1.5
    for kwargs, message in [
        (dict(rows=0, cols=2), "rows must be an integer >= 1, got 0"),
        (dict(rows=2, cols=2, spacing=0.0), "spacing must be a finite number > 0, got 0.0"),
        (dict(rows=2, cols=2, jitter=0.5), "jitter must be a number in [0, 0.5), got 0.5"),
    ]:
        with pytest.raises(InvalidParameterError, match=re.escape(message)):
            street_grid(**kwargs)


def test_package_exports_the_module():
    assert mssbcr.network.StreetNetwork is StreetNetwork and mssbcr.network.street_grid is street_grid
