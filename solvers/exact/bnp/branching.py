"""Branching of the branch-and-price tree: the decisions a node carries (:class:`Decision`), what they allow
(:func:`restrictions`) and the fractional quantity a node branches on (:func:`candidate`).

Each child pair covers its parent's solutions: node-type ``y_ti`` (``i`` not served by type ``t`` | ``i``
served by ``t``: removed from the other types, its row forced to 1), then arcs ``x_tuv`` (removed | the only arc
out of ``u`` and into ``v`` for ``t``; ``-1`` is the depot). An LP optimum with every ``y`` and ``x`` integral
is integral.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from enum import Enum

import numpy as np

#: A fractional ``y`` or ``x`` counts for branching when its distance to an integer exceeds this.
FRAC_EPS = 1e-6


class Kind(Enum):
    """What a decision does for agent type ``t``."""

    RM_NODE = "rm_node"  #: type ``t`` does not serve node ``a``
    ONLY = "only"  #: node ``a`` is served, by type ``t`` alone
    RM_ARC = "rm_arc"  #: type ``t`` does not use the arc ``(a, b)``
    FORCE_ARC = "force_arc"  #: ``(a, b)`` is type ``t``'s only arc out of ``a`` and into ``b``


#: A removal's complement: the other child of the same branching.
_WITH = {Kind.RM_NODE: Kind.ONLY, Kind.RM_ARC: Kind.FORCE_ARC}


@dataclass(frozen=True)
class Decision:
    """One branching decision; ``a``, ``b`` are nodes (``-1``: the depot), ``b`` unused for node decisions.

    A fractional quantity to branch on (:func:`candidate`) is its removal, ``RM_NODE`` of ``y_ta`` or ``RM_ARC``
    of ``x_tab``: :meth:`children` are that removal and its complement."""

    kind: Kind
    t: int
    a: int
    b: int = -1

    @property
    def name(self) -> str:
        """``"node"`` or ``"arc"`` (the key of the branching statistics, ``branch_<name>``)."""
        return "node" if self.kind in (Kind.RM_NODE, Kind.ONLY) else "arc"

    def children(self) -> tuple[Decision, Decision]:
        """The two decisions that split the parent on this removal's quantity: without, then with."""
        return self, Decision(_WITH[self.kind], self.t, self.a, self.b)


#: What :func:`candidate` returns: a removal decision, branched on with :meth:`Decision.children`.
Candidate = Decision


def _serve_only(allowed: np.ndarray, t: int, i: int) -> None:
    keep = allowed[t, i]
    allowed[:, i] = False
    allowed[t, i] = keep


def restrictions(
    reach: Sequence[np.ndarray], N: int, decisions: Sequence[Decision]
) -> tuple[np.ndarray, list[set], np.ndarray]:
    """``(allowed (T, N) bool, forbidden arcs per type as {(u, v)} with -1 = depot, forced (N,) bool)`` of a node
    with ``decisions``, starting from the nodes each type can reach (``reach``)."""
    T = len(reach)
    allowed = np.array(list(reach), dtype=bool).reshape(T, N)
    forb: list[set] = [set() for _ in range(T)]
    forced = np.zeros(N, dtype=bool)
    for d in decisions:
        t, a, b = d.t, d.a, d.b
        if d.kind is Kind.RM_NODE:
            allowed[t, a] = False
        elif d.kind is Kind.ONLY:
            _serve_only(allowed, t, a)
            forced[a] = True
        elif d.kind is Kind.RM_ARC:
            forb[t].add((a, b))
        else:  # FORCE_ARC
            for k in range(-1, N):
                if a >= 0 and k != b:
                    forb[t].add((a, k))
                if b >= 0 and k != a:
                    forb[t].add((k, b))
            for i in (a, b):
                if i >= 0:
                    _serve_only(allowed, t, i)
    return allowed, forb, forced


def _fraction(v: float) -> float:
    return min(v - math.floor(v), math.ceil(v) - v)


def candidate(
    x: np.ndarray, n_art: int, col_type: Sequence[int], col_route: Sequence[tuple[int, ...]], rewards: np.ndarray
) -> Candidate | None:
    """What the LP solution ``x`` (artificial columns first) branches on: the most fractional ``y_ti`` (ties to
    the larger reward), else the most fractional ``x_tuv``; None when both are integral."""
    ranked = candidates(x, n_art, col_type, col_route, rewards, 1)
    return ranked[0] if ranked else None


def candidates(
    x: np.ndarray,
    n_art: int,
    col_type: Sequence[int],
    col_route: Sequence[tuple[int, ...]],
    rewards: np.ndarray,
    k: int,
) -> list[Candidate]:
    """The ``k`` most fractional ``y_ti`` of the LP solution ``x`` (ties to the larger reward), most fractional
    first; where every ``y`` is integral, the ``k`` most fractional ``x_tuv``; empty when both are integral."""
    cols = np.flatnonzero(x[n_art:] > 1e-9)
    if len(cols) == 0:
        return []
    yt: dict[tuple[int, int], float] = {}
    xa: dict[tuple[int, int, int], float] = {}
    for c in cols:
        lam = float(x[n_art + c])
        t = col_type[c]
        prev = -1
        for i in col_route[c]:
            yt[t, i] = yt.get((t, i), 0.0) + lam
            xa[t, prev, i] = xa.get((t, prev, i), 0.0) + lam
            prev = i
        xa[t, prev, -1] = xa.get((t, prev, -1), 0.0) + lam
    fy = [(_fraction(v), t, i) for (t, i), v in yt.items()]
    ys = [(f + 1e-9 * rewards[i], Decision(Kind.RM_NODE, t, i)) for f, t, i in fy if f > FRAC_EPS]
    if not ys:
        ys = [(f, Decision(Kind.RM_ARC, t, u, v)) for (t, u, v), val in xa.items() if (f := _fraction(val)) > FRAC_EPS]
    ys.sort(key=lambda fd: -fd[0])  # stable: among equal scores, the first met (the order of the columns)
    return [d for _, d in ys[:k]]
