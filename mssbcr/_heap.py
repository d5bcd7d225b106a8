"""A binary min-heap over two parallel arrays (``hk`` the keys, ``hv`` the values, ``size`` entries in use; room
is the caller's), in plain Python that numba compiles as it stands: :mod:`mssbcr._network_kernels` (the
Dijkstra of the street network) and the pricing labelling of ``bnp`` (its labels, shortest first) compile these
same two functions. Ties pop in no particular order."""

from __future__ import annotations


def heap_push(hk, hv, size, key, value):  # pragma: no cover (run compiled)
    """Push ``(key, value)`` onto the heap of ``size`` entries; returns ``size + 1``."""
    i = size
    while i > 0 and hk[(i - 1) // 2] > key:  # sift up: the parent moves down
        par = (i - 1) // 2
        hk[i], hv[i] = hk[par], hv[par]
        i = par
    hk[i], hv[i] = key, value
    return size + 1


def heap_pop(hk, hv, size):  # pragma: no cover (run compiled)
    """Pop the smallest key of the heap of ``size >= 1`` entries: ``(key, value, size - 1)``."""
    d = hk[0]
    v = hv[0]
    size -= 1
    if size > 0:  # move the last entry to the root and sift it down
        lk = hk[size]
        lv = hv[size]
        i = 0
        while 2 * i + 1 < size:  # sift down: the smaller child moves up
            c = 2 * i + 1
            if c + 1 < size and hk[c + 1] < hk[c]:
                c += 1
            if not hk[c] < lk:
                break
            hk[i], hv[i] = hk[c], hv[c]
            i = c
        hk[i], hv[i] = lk, lv
    return d, v, size
