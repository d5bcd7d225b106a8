"""Probe (issue #25): which cuts would move ``bnp``'s root bound on the TOP files it leaves open?

For each Chao file: the root's column generation exactly as ``bnp`` runs it (its warm start, its initial
columns), then the converged root pool's LP re-solved in a fresh HiGHS model with cuts added round by round:

- **3-row subset-row cuts** (``sum_c floor(|S & c| / 2) x_c <= 1`` for a node triple ``S``), separated by
  enumerating every triple of fractionally covered nodes;
- **clique cuts of the column conflict graph** (two routes conflict when they share a node; at most one route
  of a clique is in an integer solution), separated with :func:`networkx.find_cliques` on the LP's support and
  each clique extended greedily over the pool.

The LP over a fixed pool is no bound (pricing would add columns that raise it again); a cut family that
leaves it where it is cannot close the gap, one that moves it far is worth the pricing work. Prints one line
per file and family.

    OMP_NUM_THREADS=1 python -m benchmarks.probes.bnp_root_cuts --files p4.2.h,p4.3.k --time-limit 120
"""

from __future__ import annotations

import argparse
import itertools
import time
from pathlib import Path

import numpy as np

import mssbcr
from mssbcr import Deadline

TOP = Path(__file__).resolve().parents[2] / "instances" / "top" / "chao1996"


def root_pool(inst: mssbcr.Instance, time_limit: float):
    """``bnp``'s root: ``(bound, converged, seconds, A (K, N) 0/1, rewards (K,), types (K,), copies (T,))``."""
    from solvers.exact._skeleton import Incumbent
    from solvers.exact.bnp.core import _BranchAndPrice
    from solvers.exact.bnp.params import BnpParams

    prm, deadline = BnpParams(), Deadline.after(time_limit)
    state, start = Incumbent.warm(inst, prm, deadline)
    bp = _BranchAndPrice(inst, prm, deadline, 0)
    for t, ty in enumerate(bp.types):
        routes = [(int(i),) for i in np.flatnonzero(ty.reach)]
        if start is not None:
            routes += [tuple(start.tours[j]) for j in ty.agents if start.tours[j]]
        bp.add_columns(t, routes)
    allowed, forb, forced, _ = bp.apply(())
    t0 = time.perf_counter()
    bound, _, converged = bp.column_generation(float(bp.r.sum()), state, allowed, forb, forced, deadline)
    A = np.zeros((len(bp.col_type), bp.N), dtype=np.int8)
    for c, route in enumerate(bp.col_route):
        A[c, list(route)] = 1
    copies = np.array([len(ty.agents) for ty in bp.types], dtype=float)
    return bound, converged, time.perf_counter() - t0, A, np.asarray(bp.col_reward), np.asarray(bp.col_type), copies


def pool_lp(A: np.ndarray, rew: np.ndarray, typ: np.ndarray, copies: np.ndarray):
    """The pool's set-packing LP in HiGHS (node rows <= 1, type rows <= copies), solved."""
    import highspy

    K, N = A.shape
    T = len(copies)
    h = highspy.Highs()
    h.setOptionValue("output_flag", False)
    h.changeObjectiveSense(highspy.ObjSense.kMaximize)
    hi = np.concatenate([np.ones(N), copies])
    h.addRows(N + T, np.zeros(N + T), hi, 0, np.zeros(0, np.int32), np.zeros(0, np.int32), np.zeros(0))
    starts, idx = [], []
    for c in range(K):
        starts.append(len(idx))
        idx += [*np.flatnonzero(A[c]).tolist(), N + int(typ[c])]
    ones = np.ones(len(idx))
    h.addCols(K, rew, np.zeros(K), np.full(K, highspy.kHighsInf), len(idx), np.asarray(starts, np.int32),
              np.asarray(idx, np.int32), ones)  # fmt: skip
    h.run()
    return h


def _add_row(h, cols: np.ndarray) -> None:
    import highspy

    cols = np.asarray(cols, dtype=np.int32)
    h.addRow(-highspy.kHighsInf, 1.0, len(cols), cols, np.ones(len(cols)))


def subset_row_cuts(h, A: np.ndarray, rounds: int = 30, per_round: int = 40) -> tuple[int, float]:
    """3-SR cuts by enumeration, ``per_round`` most violated a round: ``(cuts added, LP value)``."""
    cuts = 0
    for _ in range(rounds):
        x = np.asarray(h.getSolution().col_value)
        sup = np.flatnonzero(x > 1e-7)
        cover = x[sup] @ A[sup]
        frac = np.flatnonzero((cover > 1e-6) & (cover < 1 - 1e-6))
        if len(frac) < 3:
            break
        tri = np.array(list(itertools.combinations(frac, 3)))
        As = A[sup].astype(np.int16)
        viol = np.concatenate(
            [x[sup] @ ((As[:, t[:, 0]] + As[:, t[:, 1]] + As[:, t[:, 2]]) >= 2) for t in np.array_split(tri, 50)]
        )
        chosen = [tri[i] for i in np.argsort(-viol)[:per_round] if viol[i] > 1 + 1e-4]
        if not chosen:
            break
        for S in chosen:
            _add_row(h, np.flatnonzero(A[:, S].sum(axis=1) >= 2))
        cuts += len(chosen)
        h.run()
    return cuts, float(h.getInfo().objective_function_value)


def clique_cuts(h, A: np.ndarray, rounds: int = 40, per_round: int = 20) -> tuple[int, float]:
    """Clique cuts of the conflict graph on the LP's support, extended over the pool: ``(cuts, LP value)``."""
    import networkx as nx

    conflict = (A.astype(np.int32) @ A.T.astype(np.int32)) > 0
    cuts = 0
    for _ in range(rounds):
        x = np.asarray(h.getSolution().col_value)
        sup = np.flatnonzero(x > 1e-7)
        G = nx.Graph()
        G.add_nodes_from(sup.tolist())
        G.add_edges_from((int(a), int(b)) for a, b in itertools.combinations(sup, 2) if conflict[a, b])
        found = sorted(nx.find_cliques(G), key=lambda c: -x[c].sum())
        found = [c for c in found if x[c].sum() > 1 + 1e-4][:per_round]
        if not found:
            break
        for c in found:
            members = set(c)
            for k in np.argsort(-x):
                if int(k) not in members and conflict[k, list(members)].all():
                    members.add(int(k))
            _add_row(h, np.array(sorted(members)))
        cuts += len(found)
        h.run()
    return cuts, float(h.getInfo().objective_function_value)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", default="p4.2.h,p4.3.k")
    ap.add_argument("--time-limit", type=float, default=120.0, help="for the root's column generation")
    args = ap.parse_args(argv)
    for name in args.files.split(","):
        inst = mssbcr.read_instance(TOP / f"{name}.txt")
        bound, converged, seconds, A, rew, typ, copies = root_pool(inst, args.time_limit)
        h = pool_lp(A, rew, typ, copies)
        lp = float(h.getInfo().objective_function_value)
        sr = subset_row_cuts(h, A)
        cl = clique_cuts(pool_lp(A, rew, typ, copies), A)
        line = f"{name}: root {seconds:.1f} s, converged {converged}, bound {bound:.2f}, pool LP {lp:.2f} "
        line += f"({A.shape[0]} columns); with 3-SR cuts {sr[1]:.2f} ({sr[0]} cuts); "
        print(line + f"with clique cuts {cl[1]:.2f} ({cl[0]} cuts)", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
