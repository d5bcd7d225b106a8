"""The numba kernels of :mod:`mssbcr.network`: bounded Dijkstra over CSR arrays (k nearest sites, and rows
of chosen targets), compiled lazily with numba's on-disk cache where one can be written."""

from __future__ import annotations

from typing import Any

import numpy as np

from ._heap import heap_pop, heap_push

# ------------------------------------------------------------------------------------- the numba kernel
# the kernels call these names: the Python functions until _kernel compiles them (then their numba versions)
_heap_pop = heap_pop
_heap_push = heap_push


def _knn_kernel_py(indptr, indices, data, site_node, node_ptr, node_sites, k, out_idx, out_d):  # pragma: no cover
    """For every site ``s``: its ``k`` nearest other sites by shortest-path distance from it, nearest first,
    ties by lower index, into ``out_idx[s]`` / ``out_d[s]``. One Dijkstra per site over the CSR arrays (binary
    heap, lazy deletion), stopped once ``k`` other sites are settled and every node at the ``k``-th distance is
    too (so ties are complete). Returns -1, or the first site that reaches fewer than ``k`` other sites."""
    n = indptr.shape[0] - 1
    N = site_node.shape[0]
    dist = np.empty(n, np.float64)
    seen = np.full(n, -1, np.int64)  # the run (site) that last wrote dist[v]
    done = np.full(n, -1, np.int64)  # the run that settled v
    cap = indices.shape[0] + 1  # each arc is relaxed at most once per run: at most nnz + 1 pushes
    hk = np.empty(cap, np.float64)
    hv = np.empty(cap, np.int64)
    cand_d = np.empty(max(N, 1), np.float64)
    cand_i = np.empty(max(N, 1), np.int64)
    for s in range(N):
        src = site_node[s]
        dist[src] = 0.0
        seen[src] = s
        size = _heap_push(hk, hv, 0, 0.0, src)
        count = 0
        thr = np.inf
        while size > 0:
            d, v, size = _heap_pop(hk, hv, size)
            if done[v] == s:
                continue  # a stale entry
            if count >= k and d > thr:
                break
            done[v] = s
            for p in range(node_ptr[v], node_ptr[v + 1]):
                t = node_sites[p]
                if t != s:
                    cand_d[count] = d
                    cand_i[count] = t
                    count += 1
                    if count == k:
                        thr = d
            for e in range(indptr[v], indptr[v + 1]):
                x = indices[e]
                if done[x] == s:
                    continue
                nd = d + data[e]
                if nd > thr:
                    continue  # beyond the k-th distance: never needed
                if seen[x] != s or nd < dist[x]:
                    dist[x] = nd
                    seen[x] = s
                    size = _heap_push(hk, hv, size, nd, x)
        if count < k:
            return s
        # settled in nondecreasing distance: order each run of equal distances by site index
        a = 0
        while a < k:
            b = a + 1
            while b < count and cand_d[b] == cand_d[a]:
                b += 1
            if b - a > 1:
                cand_i[a:b] = np.sort(cand_i[a:b])
            a = b
        for j in range(k):
            out_idx[s, j] = cand_i[j]
            out_d[s, j] = cand_d[j]
    return -1


def _rows_kernel_py(indptr, indices, data, loc_ptr, loc_ids, src, tptr, tnodes, rows, complete):  # pragma: no cover
    """For every source node ``src[s]``: a Dijkstra that stops once every target node
    ``tnodes[tptr[s]:tptr[s + 1]]`` is settled (runs to the end when there is none), writing the distance of
    each location on each settled node into ``rows[s]`` (the other entries are left as they are);
    ``complete[s]`` tells whether the run exhausted the graph (every location it left unwritten is
    unreachable)."""
    n = indptr.shape[0] - 1
    dist = np.empty(n, np.float64)
    seen = np.full(n, -1, np.int64)
    done = np.full(n, -1, np.int64)
    want = np.full(n, -1, np.int64)
    cap = indices.shape[0] + 1
    hk = np.empty(cap, np.float64)
    hv = np.empty(cap, np.int64)
    for s in range(src.shape[0]):
        remaining = 0
        for p in range(tptr[s], tptr[s + 1]):
            t = tnodes[p]
            if want[t] != s:
                want[t] = s
                remaining += 1
        bounded = remaining > 0
        root = src[s]
        dist[root] = 0.0
        seen[root] = s
        size = _heap_push(hk, hv, 0, 0.0, root)
        stopped = False
        while size > 0:
            d, v, size = _heap_pop(hk, hv, size)
            if done[v] == s:
                continue
            done[v] = s
            for p in range(loc_ptr[v], loc_ptr[v + 1]):
                rows[s, loc_ids[p]] = d
            if bounded and want[v] == s:
                remaining -= 1
                if remaining == 0:
                    stopped = True
                    break
            for e in range(indptr[v], indptr[v + 1]):
                x = indices[e]
                if done[x] == s:
                    continue
                nd = d + data[e]
                if seen[x] != s or nd < dist[x]:
                    dist[x] = nd
                    seen[x] = s
                    size = _heap_push(hk, hv, size, nd, x)
        complete[s] = not stopped


_KERNELS: dict[str, Any] = {}


def _kernel(name: str) -> Any:
    """A compiled kernel (``"knn"`` or ``"rows"``): ``numba.njit(cache=True)``, or plain ``njit`` where numba
    finds no place to keep a cache (a read-only install), as :func:`solvers.routing.kernel.njit_cached` does."""
    if name not in _KERNELS:
        global _heap_pop, _heap_push
        if not _KERNELS:  # the heap helpers first: the kernels resolve them when they compile
            _heap_pop = _jit(heap_pop)
            _heap_push = _jit(heap_push)
        _KERNELS[name] = _jit({"knn": _knn_kernel_py, "rows": _rows_kernel_py}[name])
    return _KERNELS[name]


def _jit(fn: Any) -> Any:
    from numba import njit

    try:
        return njit(cache=True)(fn)
    except RuntimeError:  # "cannot cache function ...: no locator available"
        return njit(fn)
