"""The label store of the pricing kernels: dominance between labels (:func:`_dominated`, :func:`_covers`),
storing and growing labels, and reading routes back from the labels' parent links (:func:`_assemble`); the
K-best list of closed routes (:func:`_offer`); the ng bitsets (:func:`ng_bits`)."""

from __future__ import annotations

import numpy as np
from numba import njit


def ng_bits(mask: np.ndarray) -> np.ndarray:
    """``(n, W)`` uint64 bitsets of the rows of a boolean ``(n, n)`` matrix (bit ``j`` of row ``i`` is
    ``mask[i, j]``; ``W = max(1, ceil(n / 64))``), the ``ng`` argument of the kernels."""
    n = mask.shape[0]
    W = max(1, (n + 63) // 64)
    padded = np.zeros((n, 64 * W), dtype=bool)
    padded[:, : mask.shape[1]] = mask
    return np.ascontiguousarray(np.packbits(padded, axis=1, bitorder="little").view("<u8").astype(np.uint64))


def cut_bits(
    member: np.ndarray, duals: np.ndarray, memory: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The ``cuts`` argument of the kernels: ``(cS, sig, cM)`` with ``cS`` the ``(n, Wc)`` uint64 bitsets of a
    boolean ``(n, C)`` membership matrix (bit ``c`` of row ``v``: vertex ``v`` is in cut ``c``'s set; ``Wc = max(1,
    ceil(C / 64))``), ``sig`` the cuts' duals (``>= 0``) padded with zeros to ``64 Wc``, and ``cM`` the bitsets of
    the boolean ``(n, C)`` ``memory`` (vertex ``v`` is in cut ``c``'s memory; it must hold the cut's set; None:
    full memory, every vertex)."""
    n, C = member.shape
    Wc = max(1, (C + 63) // 64)
    sig = np.zeros(64 * Wc)
    sig[:C] = duals

    def bits(mask: np.ndarray, pad: bool) -> np.ndarray:
        padded = np.full((n, 64 * Wc), pad, dtype=bool)
        padded[:, :C] = mask
        out = np.packbits(padded, axis=1, bitorder="little").view("<u8").astype(np.uint64)
        return np.ascontiguousarray(out.reshape(n, Wc))

    if memory is not None and np.any(member & ~memory):
        raise ValueError("cut_bits: a cut's memory must hold its set")
    return bits(member, False), sig, bits(np.ones((n, C), dtype=bool) if memory is None else memory, True)


_DEBRUIJN = 0x03F79D71B4CB0A89
_CTZ = np.zeros(64, dtype=np.int64)  # trailing-zero count of an isolated bit: _CTZ[(bit * _DEBRUIJN) >> 58]
for _b in range(64):
    _CTZ[(((1 << _b) * _DEBRUIJN) & 0xFFFFFFFFFFFFFFFF) >> 58] = _b
assert len(set(_CTZ.tolist())) == 64
_DEBRUIJN = np.uint64(_DEBRUIJN)


@njit(cache=True, nogil=True)
def _covers(Ua, Ub, W, skip, short_enough, slack, pos, ppos):
    """Whether label A (set ``Ua``) dominates B (set ``Ub``), given ``L_A <= L_B`` and ``P_A - P_B = slack >= 0``.

    Always when ``Ua`` is a subset of ``Ub``. With ``skip`` (metric matrix) also when the positive prizes of
    ``Ua \\ Ub`` sum to at most ``slack`` and ``short_enough`` (``L_A`` plus the skip margin is <= ``L_B``): B's
    completions, with those nodes skipped, are completions of A that are no longer and collect no less.
    """
    subset = True
    for w in range(W):
        if Ua[w] & ~Ub[w]:
            subset = False
            break
    if subset:
        return True
    if not skip or not short_enough:
        return False
    pen = 0.0
    for w in range(W):
        m = Ua[w] & ~Ub[w] & pos[w]
        while m:
            low = m & (~m + np.uint64(1))
            b = _CTZ[((low * _DEBRUIJN) >> np.uint64(58))]
            pen += ppos[w * 64 + b]
            if pen > slack:
                return False
            m ^= low
    return True


@njit(cache=True, nogil=True)
def _prize_bits(prize, n, W):
    """Bitset of the positive-prize vertices among ``0..n-1`` and their prizes by bit (for :func:`_covers`)."""
    one = np.uint64(1)
    pos = np.zeros(W, dtype=np.uint64)
    ppos = np.zeros(W * 64)
    for v in range(n):
        if prize[v] > 0.0:
            pos[v >> 6] |= one << np.uint64(v & 63)
            ppos[v] = prize[v]
    return pos, ppos


@njit(cache=True, nogil=True)
def _unreachable(Unew, x, L1, sp, tail, budget, n):
    """Add to ``Unew`` (which holds ``x``) every vertex that a label at ``x`` of length ``L1`` can no longer
    reach and still end within ``budget``."""
    one = np.uint64(1)
    for i in range(n):
        if not (Unew[i >> 6] >> np.uint64(i & 63)) & one:
            if not L1 + sp[x, i] + tail[i] <= budget:
                Unew[i >> 6] |= one << np.uint64(i & 63)


@njit(cache=True, nogil=True)
def _reach_order(sp, tail, n):
    """For each vertex ``x``, the vertices by ``sp[x, i] + tail[i]`` (the shortest way on through ``i`` to the
    end) longest first, and those values: the order in which :func:`_unreachable_sorted` meets them."""
    uord = np.empty((n, n), dtype=np.int32)
    uval = np.empty((n, n))
    for x in range(n):
        far = sp[x] + tail
        o = np.argsort(-far)
        for k in range(n):
            uord[x, k] = o[k]
            uval[x, k] = far[o[k]]
    return uord, uval


@njit(cache=True, nogil=True)
def _unreachable_sorted(Unew, x, L1, sp, tail, budget, uord, uval):
    """:func:`_unreachable` in the order of :func:`_reach_order`: it stops at the first vertex that is reachable
    with a relative margin of 1e-9 (float sums of another order cannot make a later one unreachable), so it
    costs the number of unreachable vertices rather than ``n``; the same vertices are added."""
    one = np.uint64(1)
    stop_at = budget - L1 - 1e-9 * (abs(budget) + abs(L1) + 1.0)
    for k in range(uord.shape[1]):
        if uval[x, k] < stop_at:
            break
        i = uord[x, k]
        if not L1 + sp[x, i] + tail[i] <= budget:
            Unew[i >> 6] |= one << np.uint64(i & 63)


@njit(cache=True, nogil=True)
def _new_segments(n, first):
    """Empty per-vertex label lists in one pool: vertex ``x``'s live labels are ``sI[s0[x] : s0[x] + sn[x]]``,
    with their lengths ``sL`` and prizes ``sP`` beside them (a scan of a vertex's labels reads contiguous
    memory); ``sc[x]`` is the room of its segment, ``first`` at the start. Returns ``(s0, sn, sc, sL, sP, sI,
    end)``, ``end`` the first unused slot of the pool."""
    s0 = np.arange(n).astype(np.int64) * first
    pcap = max(1024, 2 * n * first)
    return (
        s0,
        np.zeros(n, dtype=np.int64),
        np.full(n, first, dtype=np.int64),
        np.empty(pcap),
        np.empty(pcap),
        np.empty(pcap, dtype=np.int32),
        n * first,
    )


@njit(cache=True, nogil=True)
def _seg_insert(x, L1, P1, c, s0, sn, sc, sL, sP, sI, end):
    """Append label ``c`` (length ``L1``, prize ``P1``) to vertex ``x``'s list; a full segment moves to the end
    of the pool at twice its room (the pool doubles when it must). Returns ``(sL, sP, sI, end)``."""
    if sn[x] == sc[x]:
        room = 2 * sc[x]
        if end + room > sL.shape[0]:
            grow = max(sL.shape[0], room)
            sL = np.concatenate((sL, np.empty(grow)))
            sP = np.concatenate((sP, np.empty(grow)))
            sI = np.concatenate((sI, np.empty(grow, dtype=np.int32)))
        a, b = s0[x], end
        for k in range(sn[x]):
            sL[b + k], sP[b + k], sI[b + k] = sL[a + k], sP[a + k], sI[a + k]
        s0[x], sc[x] = b, room
        end += room
    k = s0[x] + sn[x]
    sL[k], sP[k], sI[k] = L1, P1, c
    sn[x] += 1
    return sL, sP, sI, end


@njit(cache=True, nogil=True)
def _bitsum(a, b, sig, flip):
    """The cut duals ``sig`` summed over the bits of ``a & ~b`` (``flip``) or ``a & b`` (the cuts a label pays
    for and another does not; the cuts two halves of a route both hold once)."""
    pen = 0.0
    for w in range(a.shape[0]):
        m = a[w] & ~b[w] if flip else a[w] & b[w]
        while m:
            low = m & (~m + np.uint64(1))
            pen += sig[w * 64 + _CTZ[((low * _DEBRUIJN) >> np.uint64(58))]]
            m ^= low
    return pen


@njit(cache=True, nogil=True)
def _cut_step(C0, cS, cM, x, sig, Cnew):
    """The move to ``x`` of a label with cut parities ``C0``: the new parities into ``Cnew`` (a cut whose memory
    ``cM`` does not hold ``x`` forgets its parity first); the duals paid (the cuts whose parity the visit makes
    even: ``x`` is in their set, so in their memory)."""
    for w in range(C0.shape[0]):
        Cnew[w] = (C0[w] & cM[x, w]) ^ cS[x, w]
    return _bitsum(C0, cS[x], sig, False)


#: ``skip_delta`` at most this: the heuristic dominance of the kernels (a label of no greater length and no smaller
#: prize dominates whatever the sets; under elementary memory the routes found are elementary, but ``ub`` bounds
#: nothing).
RELAXED = -2.0


@njit(cache=True, nogil=True)
def _skip_rule(anycut, pos, ppos, prize, cM, sig, n, skip_delta):
    """``(skip, its margin over a route, pos)`` of a search with ``skip_delta`` (< 0: no skip dominance;
    :data:`RELAXED`: the heuristic dominance, the skip rule with no margin and nothing to pay for a skipped vertex),
    the skip costs of limited-memory cuts in ``pos, ppos`` first (:func:`_skip_costs`)."""
    _skip_costs(anycut, pos, ppos, prize, cM, sig, n)  # (limited memory: a skipped vertex may join two runs)
    if skip_delta <= RELAXED:
        return True, 0.0, np.zeros(pos.shape[0], dtype=np.uint64)
    return skip_delta >= 0.0, (n + 1) * max(skip_delta, 0.0), pos


@njit(cache=True, nogil=True)
def _skip_costs(anycut, pos, ppos, prize, cM, sig, n):
    """The skip dominance's price of leaving out each vertex under limited-memory cuts: its positive prize plus
    the duals of the cuts whose memory does not hold it (left out of a route, such a vertex no longer resets
    the cut's parity there, so the two parts around it may pay the dual once more); ``pos`` and ``ppos`` (of
    :func:`_prize_bits`) updated in place. With full memory (or ``anycut`` False: no cut dual) nothing changes."""
    if not anycut:
        return
    one = np.uint64(1)
    for v in range(n):
        extra = 0.0
        for w in range(cM.shape[1]):
            m = ~cM[v, w]
            while m:
                low = m & (~m + one)
                extra += sig[w * 64 + _CTZ[((low * _DEBRUIJN) >> np.uint64(58))]]
                m ^= low
        if extra > 0.0:
            ppos[v] = max(prize[v], 0.0) + extra
            pos[v >> 6] |= one << np.uint64(v & 63)


@njit(cache=True, nogil=True)
def _dominated(x, L1, P1, Unew, Cnew, s0, sn, sL, sP, sI, lU, lC, sig, lalive, W, skip, nskip, pos, ppos, anycut):
    """Dominance of a new label ``(x, L1, P1, Unew, cut states Cnew)`` against the labels at ``x`` (the per-vertex
    lists of :func:`_new_segments`): the labels it dominates leave the list (the last one, already scanned,
    takes the place) and are marked dead. A label with an odd count in a cut the other's count is even in may
    pay that cut's dual once more on any completion: its prize counts less by that dual (``anycut`` False: no cut
    has a dual, the parities are not read). Returns ``(dominated, work)``."""
    work = 0
    a = s0[x]
    k = sn[x]
    while k > 0:  # newest first (the labels that dominate a new one tend to be recent)
        k -= 1
        work += 1
        q = a + k
        Le, Pe = sL[q], sP[q]
        if Le <= L1 and Pe >= P1:
            e = sI[q]
            slack = Pe - P1 - (_bitsum(lC[e], Cnew, sig, True) if anycut else 0.0)
            if slack >= 0.0 and _covers(lU[e], Unew, W, skip, Le + nskip <= L1, slack, pos, ppos):
                return True, work
        if L1 <= Le and P1 >= Pe:
            e = sI[q]
            slack = P1 - Pe - (_bitsum(Cnew, lC[e], sig, True) if anycut else 0.0)
            if slack >= 0.0 and _covers(Unew, lU[e], W, skip, L1 + nskip <= Le, slack, pos, ppos):
                lalive[e] = False
                last = a + sn[x] - 1
                sL[q], sP[q], sI[q] = sL[last], sP[last], sI[last]  # (already scanned)
                sn[x] -= 1
    return False, work


@njit(cache=True, nogil=True)
def _new_store(cap, W, track_v):
    """An empty label store of ``cap`` labels over ``W`` words: ``(vertex, length, prize, bound, parent, alive, U,
    V)``; ``V`` (the visited nodes alone, ``U`` holds the unreachable too) has one
    row unless ``track_v``."""
    return (
        np.empty(cap, dtype=np.int32),
        np.empty(cap),
        np.empty(cap),
        np.empty(cap),
        np.empty(cap, dtype=np.int32),
        np.empty(cap, dtype=np.bool_),
        np.empty((cap, W), dtype=np.uint64),
        np.empty((cap if track_v else 1, W), dtype=np.uint64),
    )


@njit(cache=True, nogil=True)
def _masked(dst, src, ng, x, W):
    """``dst = (src & ng[x]) | {x}`` over ``W`` words: a remembered set after the move to ``x``."""
    for w in range(W):
        dst[w] = src[w] & ng[x, w]
    dst[x >> 6] |= np.uint64(1) << np.uint64(x & 63)


@njit(cache=True, nogil=True)
def _grow(lv, lL, lP, lB, lpar, lalive, hk, hi):
    """The label store's per-label arrays, and the heap ``(hk, hi)`` of the labels to extend, at twice their
    length."""
    cap = lv.shape[0]
    return (
        np.concatenate((lv, np.empty(cap, dtype=np.int32))),
        np.concatenate((lL, np.empty(cap))),
        np.concatenate((lP, np.empty(cap))),
        np.concatenate((lB, np.empty(cap))),
        np.concatenate((lpar, np.empty(cap, dtype=np.int32))),
        np.concatenate((lalive, np.empty(cap, dtype=np.bool_))),
        np.concatenate((hk, np.empty(hk.shape[0]))),
        np.concatenate((hi, np.empty(hi.shape[0], dtype=np.int32))),
    )


@njit(cache=True, nogil=True)
def _grow_sets(lU):
    """The label store's ``(cap, W)`` bitsets at twice the rows."""
    cap = lU.shape[0]
    lU2 = np.empty((2 * cap, lU.shape[1]), dtype=np.uint64)
    lU2[:cap] = lU
    return lU2


@njit(cache=True, nogil=True)
def _store(c, x, L1, P1, B1, parent, Unew, lv, lL, lP, lB, lpar, lalive, lU, Cnew, lC):
    """Write label ``c`` (its cut parities ``Cnew`` into ``lC``)."""
    lv[c] = x
    lL[c] = L1
    lP[c] = P1
    lB[c] = B1
    lpar[c] = parent
    lalive[c] = True
    for w in range(Unew.shape[0]):
        lU[c, w] = Unew[w]
    lC[c] = Cnew


@njit(cache=True, nogil=True)
def _depth(lpar, c):
    """The number of vertices on the path of label ``c`` (0 for ``c = -1``)."""
    depth = 0
    while c >= 0:
        depth += 1
        c = lpar[c]
    return depth


@njit(cache=True, nogil=True)
def _write_prefix(route, lv, lpar, c):
    """Write the path of label ``c`` (its vertices from the depot) at the start of ``route``; its length."""
    depth = _depth(lpar, c)
    pos = depth - 1
    while c >= 0:
        route[pos] = lv[c]
        pos -= 1
        c = lpar[c]
    return depth


@njit(cache=True, nogil=True)
def _best(kv, lo):
    """The largest of ``lo`` and the values ``kv``."""
    best = lo
    for q in range(kv.shape[0]):
        if kv[q] > best:
            best = kv[q]
    return best


@njit(cache=True, nogil=True)
def _assemble(kv, kf, kb, fv, fpar, bv, bpar, n):
    """The K best as ``(values, routes padded with -1, count)``: entry ``q`` joins forward label ``kf[q]``
    (its path from the start depot) and backward label ``kb[q]`` (its path back to the end depot); -1 = none."""
    K = kv.shape[0]
    width = n
    for q in range(K):
        if kv[q] != -np.inf:
            width = max(width, _depth(fpar, kf[q]) + _depth(bpar, kb[q]))
    routes = np.full((K, width), -1, dtype=np.int32)
    out_vals = np.full(K, -np.inf)
    m = 0
    for q in range(K):
        if kv[q] == -np.inf:
            continue
        pos = _write_prefix(routes[m], fv, fpar, kf[q])
        c = kb[q]
        while c >= 0:
            routes[m, pos] = bv[c]
            pos += 1
            c = bpar[c]
        out_vals[m] = kv[q]
        m += 1
    return out_vals, routes, m


@njit(cache=True, nogil=True)
def _offer(kv, kf, kb, kth, val, f, b):
    """Put ``(val, forward label f, backward label b)`` among the K best; returns the new threshold."""
    K = kv.shape[0]
    worst = 0
    for q in range(1, K):
        if kv[q] < kv[worst]:
            worst = q
    kv[worst] = val
    kf[worst] = f
    kb[worst] = b
    mn = kv[0]
    for q in range(1, K):
        if kv[q] < mn:
            mn = kv[q]
    return max(kth, mn)
