"""Street networks: exact shortest-path distances on a sparse graph, computed where they are needed.

A :class:`StreetNetwork` holds a street graph as CSR arrays (non-negative finite weights) and the graph node of
each location (depots first, then sites, as everywhere in the toolkit). It answers the questions a city-scale
:class:`~mssbcr.Instance` asks without ever building the dense ``(L, L)`` matrix:

- :meth:`StreetNetwork.depot_rows`: ``(D, N)`` distances depot -> site and site -> depot (``2 D`` Dijkstra runs,
  ``D`` on an undirected graph);
- :meth:`StreetNetwork.neighbours`: each site's ``k`` nearest other sites, one bounded Dijkstra per site that
  stops once ``k`` other sites are settled (a numba kernel over the CSR arrays);
- :meth:`StreetNetwork.legs`: any other distances, read from the tables above or from one Dijkstra per
  distinct source that stops once that source's targets are settled (what it settled is kept in a small LRU
  cache of rows).

Every value is a Dijkstra label ``d[v] = min_u fl(d[u] + w(u, v))``, which any correct Dijkstra computes bit for
bit alike (networkx's, scipy's, the kernel here); so a row from a location equals networkx's
``single_source_dijkstra_path_length`` exactly. Distances *to* a depot (``back`` rows) come from a Dijkstra on the
reversed graph, which adds the same weights in the opposite order: on non-integer weights they may differ from
the forward row of the site in the last bit; :meth:`legs` reads site -> depot legs from those rows once
:meth:`depot_rows` has been asked for (an :class:`~mssbcr.Instance` does so when it is built), so that the
checker and the depot tables agree exactly.

:func:`build_from_graph` does the work of :meth:`mssbcr.Instance.from_graph`; :func:`street_grid` makes a
Manhattan-like test city.
"""

from __future__ import annotations

from collections import OrderedDict
from typing import Any

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import dijkstra

from ._network_kernels import _kernel
from .exceptions import InvalidInstanceError, InvalidParameterError, shown

#: Dijkstra rows are computed in chunks of at most this many bytes of ``(chunk, graph nodes)`` float64 output.
_CHUNK_BYTES = 100_000_000

#: How many single-source rows (distances to the locations a Dijkstra settled) :meth:`StreetNetwork.legs` keeps.
LEG_ROWS_CACHED = 256


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


def _index_dtype(n: int, nnz: int) -> type:
    return np.int32 if max(n, nnz) < 2**31 - 1 else np.int64


def _canonical(rows: np.ndarray, cols: np.ndarray, w: np.ndarray, n: int) -> tuple[np.ndarray, ...]:
    """CSR arrays ``(indptr, indices, data)`` of the arcs ``rows -> cols`` weighing ``w``: self-loops dropped
    (they never shorten a path), parallel arcs merged to the lightest, columns sorted within each row.
    Explicit zero weights stay arcs (scipy's csgraph reads a stored zero as an arc of length 0)."""
    rows = np.asarray(rows, dtype=np.int64)
    cols = np.asarray(cols, dtype=np.int64)
    w = np.asarray(w, dtype=np.float64)
    keep = rows != cols
    rows, cols, w = rows[keep], cols[keep], w[keep]
    order = np.lexsort((w, cols, rows))
    rows, cols, w = rows[order], cols[order], w[order]
    if rows.size:
        first = np.empty(rows.size, dtype=bool)
        first[0] = True
        first[1:] = (rows[1:] != rows[:-1]) | (cols[1:] != cols[:-1])
        rows, cols, w = rows[first], cols[first], w[first]
    itype = _index_dtype(n, rows.size)
    indptr: np.ndarray = np.zeros(n + 1, dtype=itype)
    np.cumsum(np.bincount(rows, minlength=n), out=indptr[1:])
    return indptr, cols.astype(itype), w


def _asymmetry(indptr: np.ndarray, indices: np.ndarray, data: np.ndarray, n: int) -> str | None:
    """A message naming the first arc ``(u, v)`` whose reverse ``(v, u)`` is missing or weighs differently."""
    rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(indptr))
    cols = indices.astype(np.int64)
    keys = rows * n + cols  # sorted: canonical CSR
    rkeys = cols * n + rows
    order = np.argsort(rkeys, kind="stable")
    rk, rw = rkeys[order], data[order]
    pos = np.minimum(np.searchsorted(rk, keys), max(rk.size - 1, 0))
    ok = (rk[pos] == keys) & (rw[pos] == data) if rk.size else np.ones(0, dtype=bool)
    bad = np.flatnonzero(~ok)
    if not bad.size:
        return None
    t = int(bad[0])
    u, v, w = int(rows[t]), int(cols[t]), float(data[t])
    back = "is missing" if rk[pos[t]] != keys[t] else f"weighs {float(rw[pos[t]])!r}"
    return f"directed=False needs a symmetric graph, but edge ({u}, {v}) weighs {w!r} and edge ({v}, {u}) {back}"


def _sparse_arcs(graph: Any, weight: str = "weight") -> tuple[int, np.ndarray, np.ndarray, np.ndarray]:
    """``(n, rows, cols, weights)`` of a scipy sparse matrix, every weight checked finite and >= 0."""
    shape = graph.shape
    if len(shape) != 2 or shape[0] != shape[1]:
        raise InvalidInstanceError(f"graph must be a square matrix, got shape {tuple(shape)}")
    coo = sp.coo_matrix(graph)
    kind = coo.data.dtype.kind
    if kind not in "biuf":
        raise InvalidInstanceError(f"graph weights must be real numbers, got dtype {coo.data.dtype}")
    rows, cols = coo.row.astype(np.int64), coo.col.astype(np.int64)
    w = coo.data.astype(np.float64)
    bad = np.flatnonzero(~(np.isfinite(w) & (w >= 0)))
    if bad.size:
        t = bad[np.lexsort((cols[bad], rows[bad]))[0]]
        raise InvalidInstanceError(
            f"edge ({int(rows[t])}, {int(cols[t])}) {weight} must be finite and >= 0, got {float(w[t])!r}"
        )
    return int(shape[0]), rows, cols, w


def _check_locations(locations: Any, n: int) -> np.ndarray:
    try:
        loc = np.asarray(locations)
    except (TypeError, ValueError, OverflowError):
        raise InvalidInstanceError(
            f"locations must be a 1-D array of graph node indices, got {shown(locations)}"
        ) from None
    if loc.ndim != 1:
        raise InvalidInstanceError(f"locations must be a 1-D array of graph node indices, got shape {loc.shape}")
    if loc.size and loc.dtype.kind not in "iu":
        raise InvalidInstanceError(
            f"locations must hold integer graph node indices, got dtype {loc.dtype} ({shown(loc.tolist()[0])} first)"
        )
    loc = loc.astype(np.int64)
    bad = np.flatnonzero((loc < 0) | (loc >= n))
    if bad.size:
        j = int(bad[0])
        raise InvalidInstanceError(f"locations[{j}] must be a graph node in [0, {n - 1}], got {int(loc[j])}")
    return loc


def _check_count(name: str, value: Any, lo: int, hi: int) -> int:
    from .params import check_int

    check_int(name, value, lo, hi, numpy=True)
    return int(value)


def _field(name: str, doc: str) -> Any:
    """A read-only property returning the private attribute ``name``."""
    return property(lambda self: getattr(self, name), doc=doc)


class StreetNetwork:
    """A sparse street graph (scipy CSR, non-negative finite weights) and the graph node of each location.

    Parameters
    ----------
    graph:
        ``(n, n)`` scipy sparse matrix or array: entry ``(u, v)`` is the length of the street arc ``u -> v``;
        a stored zero is an arc of length 0, a missing entry no arc. Parallel entries (duplicates of a COO
        matrix) keep the lightest; self-loops are dropped.
    locations:
        ``(L,)`` graph node of each location, depots first then sites (several may share a node).
    directed:
        ``False`` declares the graph symmetric (an undirected street graph; checked): distances to a depot then
        equal distances from it and half the Dijkstra runs are saved.

    Immutable: the CSR arrays and ``locations`` are read-only; what it computes is cached on the object and
    dropped when it is pickled (for multiprocessing and dask), except the number of depots it was asked about.
    """

    def __init__(self, graph: Any, locations: Any, directed: bool = True) -> None:
        if not sp.issparse(graph):
            raise InvalidInstanceError(f"graph must be a scipy sparse matrix, got {shown(graph)}")
        if not isinstance(directed, bool | np.bool_):
            raise InvalidInstanceError(f"directed must be True or False, got {shown(directed)}")
        n, rows, cols, w = _sparse_arcs(graph)
        if n == 0:
            raise InvalidInstanceError("graph must have at least one node, got a 0 x 0 matrix")
        loc = _check_locations(locations, n)
        indptr, indices, data = _canonical(rows, cols, w, n)
        if not directed:
            problem = _asymmetry(indptr, indices, data, n)
            if problem is not None:
                raise InvalidInstanceError(problem)
        self._set(indptr, indices, data, loc, bool(directed), None)

    @classmethod
    def _from_canonical(cls, indptr, indices, data, locations, directed) -> StreetNetwork:
        """From arrays already checked and made canonical by :func:`_canonical` (no second validation)."""
        self = cls.__new__(cls)
        self._set(indptr, indices, data, np.asarray(locations, dtype=np.int64), directed, None)
        return self

    def _set(self, indptr, indices, data, locations, directed, depots) -> None:
        self._indptr = _readonly(indptr)
        self._indices = _readonly(indices)
        self._data = _readonly(np.asarray(data, dtype=np.float64))
        self._locations = _readonly(locations)
        self._directed = bool(directed)
        self._D: int | None = depots  # the number of depots last asked about (depot_rows, neighbours, ...)
        self._csr: Any = None
        self._csr_t: Any = None
        self._depot_out: dict[int, tuple[np.ndarray, np.ndarray]] = {}
        self._depot_back: dict[int, np.ndarray] = {}
        self._knn: dict[tuple[int, int], tuple[np.ndarray, np.ndarray]] = {}
        self._rows: OrderedDict[int, np.ndarray] = OrderedDict()  # graph node -> (L,) row, NaN where unknown
        self._loc_map: tuple[np.ndarray, np.ndarray] | None = None

    # ------------------------------------------------------------------ views
    @property
    def num_locations(self) -> int:
        """L, the number of locations (depots + sites)."""
        return int(self._locations.shape[0])

    @property
    def num_graph_nodes(self) -> int:
        """n, the number of graph nodes."""
        return int(self._indptr.shape[0] - 1)

    @property
    def num_arcs(self) -> int:
        """The number of stored arcs (an undirected edge counts twice)."""
        return int(self._indices.shape[0])

    directed = _field("_directed", "``False`` for a symmetric (undirected) graph.")
    locations = _field("_locations", "``(L,)`` read-only graph node of each location.")
    indptr = _field("_indptr", "Read-only CSR row pointers.")
    indices = _field("_indices", "Read-only CSR column indices (sorted within each row).")
    data = _field("_data", "Read-only CSR arc lengths.")

    def to_scipy(self) -> sp.csr_matrix:
        """The graph as a new scipy CSR matrix."""
        n = self.num_graph_nodes
        return sp.csr_matrix((self._data.copy(), self._indices.copy(), self._indptr.copy()), shape=(n, n))

    def _graph(self, transpose: bool = False) -> Any:
        if self._csr is None:
            self._csr = self.to_scipy()  # writable copies: scipy's Cython rejects read-only buffers
        if not transpose or not self._directed:
            return self._csr
        if self._csr_t is None:
            n = self.num_graph_nodes
            rows = np.repeat(np.arange(n, dtype=np.int64), np.diff(self._indptr))
            indptr, indices, data = _canonical(self._indices, rows, self._data, n)
            self._csr_t = sp.csr_matrix((data, indices, indptr), shape=(n, n))
        return self._csr_t

    def _location_rows(self, nodes: np.ndarray, transpose: bool = False, out: np.ndarray | None = None) -> np.ndarray:
        """``(len(nodes), L)``: distances from each graph node in ``nodes`` to every location (to each node from
        every location with ``transpose``), Dijkstra in chunks of about :data:`_CHUNK_BYTES`."""
        nodes = np.asarray(nodes, dtype=np.int64)
        g = self._graph(transpose)
        n, L = self.num_graph_nodes, self.num_locations
        if out is None:
            out = np.empty((nodes.size, L))
        step = max(1, int(_CHUNK_BYTES // (8 * n)))
        for lo in range(0, nodes.size, step):
            chunk = nodes[lo : lo + step]
            uniq, inv = np.unique(chunk, return_inverse=True)
            full = dijkstra(g, directed=True, indices=uniq)
            out[lo : lo + chunk.size] = full[:, self._locations][inv]
            del full
        return out

    def _check_depots(self, D: Any) -> int:
        D = _check_count("D", D, 1, self.num_locations)
        self._D = D
        return D

    # ------------------------------------------------------------------ distances
    def all_pairs(self) -> np.ndarray:
        """``(L, L)`` exact shortest-path distances between locations (row ``a``: from location ``a``), zero
        diagonal; a new writable array. ``L`` Dijkstra runs; ``L * L`` floats."""
        d = self._location_rows(self._locations)
        np.fill_diagonal(d, 0.0)
        return d

    def _out(self, D: int) -> tuple[np.ndarray, np.ndarray]:
        if D not in self._depot_out:
            rows = self._location_rows(self._locations[:D])  # a depot's own entry is 0: its source node
            self._depot_out[D] = (_readonly(rows[:, D:]), _readonly(rows[:, :D]))
        return self._depot_out[D]

    def _back(self, D: int) -> np.ndarray:
        if not self._directed:
            return self._out(D)[0]
        if D not in self._depot_back:
            rows = self._location_rows(self._locations[:D], transpose=True)
            self._depot_back[D] = _readonly(rows[:, D:])
        return self._depot_back[D]

    def depot_rows(self, D: int) -> tuple[np.ndarray, np.ndarray]:
        """``(out, back)``, each ``(D, N)`` read-only: ``out[k, i]`` from depot ``k`` to site ``i``,
        ``back[k, i]`` from site ``i`` to depot ``k`` (a Dijkstra on the reversed graph; ``back is out`` on an
        undirected graph). Cached per ``D``."""
        D = self._check_depots(D)
        return self._out(D)[0], self._back(D)

    def depot_depot(self, D: int) -> np.ndarray:
        """``(D, D)`` read-only distances between depots (from the rows of :meth:`depot_rows`)."""
        D = self._check_depots(D)
        return self._out(D)[1]

    def neighbours(self, D: int, k: int) -> tuple[np.ndarray, np.ndarray]:
        """``(idx, d)``, each ``(N, k)`` read-only: for every site its ``k`` nearest other sites (site indices
        ``0..N-1``, not locations) and the exact distances from it, nearest first, ties by lower index.

        One bounded Dijkstra per site, stopped once ``k`` other sites (and every tie of the ``k``-th) are
        settled: about ``k * n / N`` nodes each on an even city, memory ``O(n + nnz)``. Sites on one graph node
        are at distance 0 from each other. Cached per ``(D, k)``; a smaller ``k`` is sliced from a larger table.
        """
        D = self._check_depots(D)
        N = self.num_locations - D
        k = _check_count("k", k, 1, max(N - 1, 1))
        if N < 2:
            raise InvalidParameterError(f"k must be at most the number of other sites ({N - 1}), got {k}")
        key = (D, k)
        if key in self._knn:
            return self._knn[key]
        for (d0, k0), (idx, dd) in self._knn.items():
            if d0 == D and k0 > k:  # the first k of a (distance, index)-sorted table are the k nearest
                self._knn[key] = (_readonly(idx[:, :k]), _readonly(dd[:, :k]))
                return self._knn[key]
        site_node = np.ascontiguousarray(self._locations[D:])
        order = np.argsort(site_node, kind="stable").astype(np.int64)
        node_ptr = np.zeros(self.num_graph_nodes + 1, dtype=np.int64)
        np.cumsum(np.bincount(site_node, minlength=self.num_graph_nodes), out=node_ptr[1:])
        idx = np.empty((N, k), dtype=np.int64)
        dd = np.empty((N, k), dtype=np.float64)
        short = _kernel("knn")(self._indptr, self._indices, self._data, site_node, node_ptr, order, k, idx, dd)
        if short >= 0:
            raise InvalidInstanceError(
                f"site {short} (location {D + short}) reaches fewer than k = {k} other sites on the street graph"
            )
        self._knn[key] = (_readonly(idx), _readonly(dd))
        return self._knn[key]

    def _row_capacity(self) -> int:
        """How many leg rows are cached: :data:`LEG_ROWS_CACHED`, fewer when ``L`` is so large that they
        would pass about 25 MB."""
        return max(1, min(LEG_ROWS_CACHED, int(25_000_000 // (8 * max(self.num_locations, 1)))))

    def _far_legs(self, src_node: np.ndarray, dst_loc: np.ndarray) -> np.ndarray:
        """Distances from graph nodes ``src_node[t]`` to locations ``dst_loc[t]``: from the cached rows where
        they hold the entry, else one Dijkstra per distinct source that stops once its targets are settled;
        what it settles (every location up to the farthest target) is kept in that source's row."""
        L = self.num_locations
        vals = np.empty(src_node.size)
        uniq, inv = np.unique(src_node, return_inverse=True)
        cap = self._row_capacity()
        if self._loc_map is None:
            order = np.argsort(self._locations, kind="stable").astype(np.int64)
            ptr = np.zeros(self.num_graph_nodes + 1, dtype=np.int64)
            np.cumsum(np.bincount(self._locations, minlength=self.num_graph_nodes), out=ptr[1:])
            self._loc_map = (ptr, order)
        loc_ptr, loc_ids = self._loc_map
        for lo in range(0, uniq.size, cap):
            group = uniq[lo : lo + cap]
            sel = np.flatnonzero((inv >= lo) & (inv < lo + cap))
            g = inv[sel] - lo
            rows = np.full((group.size, L), np.nan)  # NaN: not known yet
            for t, v in enumerate(group.tolist()):
                cached = self._rows.get(v)
                if cached is not None:
                    rows[t] = cached
            got = rows[g, dst_loc[sel]]
            need = np.flatnonzero(np.isnan(got))
            if need.size:
                ng = g[need]
                runs = np.unique(ng)
                run_of = np.full(group.size, -1, dtype=np.int64)
                run_of[runs] = np.arange(runs.size)
                rg = run_of[ng]
                order = np.argsort(rg, kind="stable")
                tnodes = np.ascontiguousarray(self._locations[dst_loc[sel[need]][order]])
                tptr = np.zeros(runs.size + 1, dtype=np.int64)
                np.cumsum(np.bincount(rg, minlength=runs.size), out=tptr[1:])
                fresh = np.full((runs.size, L), np.nan)
                complete = np.zeros(runs.size, dtype=np.bool_)
                _kernel("rows")(
                    self._indptr,
                    self._indices,
                    self._data,
                    loc_ptr,
                    loc_ids,
                    np.ascontiguousarray(group[runs]),
                    tptr,
                    tnodes,
                    fresh,
                    complete,
                )
                fresh[complete] = np.where(np.isnan(fresh[complete]), np.inf, fresh[complete])
                rows[runs] = np.where(np.isnan(fresh), rows[runs], fresh)
                got[need] = rows[ng, dst_loc[sel[need]]]
            vals[sel] = got
            for t, v in enumerate(group.tolist()):
                row = rows[t].copy()
                row.setflags(write=False)
                self._rows[v] = row
                self._rows.move_to_end(v)
            while len(self._rows) > cap:
                self._rows.popitem(last=False)
        return vals

    def legs(self, a: Any, b: Any) -> np.ndarray:
        """Exact distances from location ``a[t]`` to location ``b[t]`` (int arrays of one shape), 0 where
        ``a == b``; a new float64 array of that shape.

        Read from what is computed already: the depot rows (once :meth:`depot_rows` or :meth:`neighbours` named
        the number of depots; a site -> depot leg then always comes from the ``back`` rows) and the neighbour
        tables; else from the cached rows of the sources (an LRU of :data:`LEG_ROWS_CACHED`), else one Dijkstra
        per distinct source, stopped once its targets are settled.
        """
        a = np.asarray(a)
        b = np.asarray(b)
        L = self.num_locations
        for name, arr in (("a", a), ("b", b)):
            if arr.size and arr.dtype.kind not in "iu":
                raise InvalidInstanceError(f"legs {name} must hold integer location indices, got dtype {arr.dtype}")
        if a.shape != b.shape:
            raise InvalidInstanceError(f"legs a and b must have one shape, got {a.shape} and {b.shape}")
        fa = a.astype(np.int64).ravel()
        fb = b.astype(np.int64).ravel()
        for name, arr in (("a", fa), ("b", fb)):
            bad = np.flatnonzero((arr < 0) | (arr >= L))
            if bad.size:
                raise InvalidInstanceError(
                    f"legs {name}[{int(bad[0])}] must be a location in [0, {L - 1}], got {int(arr[bad[0]])}"
                )
        out = np.zeros(fa.shape, dtype=np.float64)
        todo = fa != fb
        D = self._D
        if D is not None and todo.any():
            m = todo & (fa < D)
            if m.any():
                rows, dd = self._out(D)
                to_site = m & (fb >= D)
                out[to_site] = rows[fa[to_site], fb[to_site] - D]
                to_depot = m & (fb < D)
                out[to_depot] = dd[fa[to_depot], fb[to_depot]]
                todo &= ~m
            m = todo & (fb < D)
            if m.any():
                out[m] = self._back(D)[fb[m], fa[m] - D]
                todo &= ~m
            for (d0, _k), (idx, nd) in list(self._knn.items()):
                rest = np.flatnonzero(todo)
                if not rest.size:
                    break
                if d0 != D:
                    continue
                step = max(1, 4_000_000 // max(idx.shape[1], 1))
                for lo in range(0, rest.size, step):
                    part = rest[lo : lo + step]
                    sa, sb = fa[part] - D, fb[part] - D
                    hit = idx[sa] == sb[:, None]
                    found = hit.any(axis=1)
                    col = hit.argmax(axis=1)
                    out[part[found]] = nd[sa[found], col[found]]
                    todo[part[found]] = False
        rest = np.flatnonzero(todo)
        if rest.size:
            out[rest] = self._far_legs(self._locations[fa[rest]], fb[rest])
        return out.reshape(a.shape)

    # ------------------------------------------------------------------ equality and pickling
    def __eq__(self, other: object) -> bool:
        if not isinstance(other, StreetNetwork):
            return NotImplemented
        return self._directed == other._directed and all(
            x.shape == y.shape and np.array_equal(x, y)
            for x, y in (
                (self._locations, other._locations),
                (self._indptr, other._indptr),
                (self._indices, other._indices),
                (self._data, other._data),
            )
        )

    __hash__ = None  # type: ignore[assignment]

    def __getstate__(self) -> dict[str, Any]:
        return {
            "indptr": self._indptr,
            "indices": self._indices,
            "data": self._data,
            "locations": self._locations,
            "directed": self._directed,
            "depots": self._D,
        }

    def __setstate__(self, state: dict[str, Any]) -> None:
        self._set(
            state["indptr"], state["indices"], state["data"], state["locations"], state["directed"], state["depots"]
        )

    def __repr__(self) -> str:
        return (
            f"StreetNetwork({self.num_graph_nodes:,} graph nodes, {self.num_arcs:,} arcs, "
            f"{self.num_locations:,} locations, directed={self._directed})"
        )


# ------------------------------------------------------------------------------------- from a graph


def warmup() -> None:
    """Compile (or load from numba's cache) the kernels, outside any time limit."""
    net = StreetNetwork(sp.csr_matrix(np.array([[0.0, 1.0], [1.0, 0.0]])), [0, 0, 1], directed=False)
    net.neighbours(1, 1)
    net.legs(np.array([1]), np.array([2]))


# ------------------------------------------------------------------------------------- StreetNetwork


# the builders live in .graphs; re-exported here (graphs imports StreetNetwork from this module)
from .graphs import build_from_graph, street_grid  # noqa: E402

__all__ = ["StreetNetwork", "build_from_graph", "street_grid", "warmup"]
