"""Probe (issue #25): the root's rounds of subset-row cuts in ``bnp``, and when ``sr_patience`` relaxes them.

Solves TOP files with ``bnp`` (or a variant, ``--method "bnp[sr_patience=Infinity]"``) and prints, for each file,
the outcome and then one line per converged root LP that could separate cuts: the solve's seconds, the LP's
value and the number of cuts before and after the separation. The gaps between a line and the next are the
rounds' re-convergence times that ``sr_patience`` weighs; ``relaxed`` is the second at which it dropped them.

    OMP_NUM_THREADS=1 python -m benchmarks.probes.cut_rounds --files p7.4.o,p7.4.q,p4.3.j,p4.4.p
    OMP_NUM_THREADS=1 python -m benchmarks.probes.cut_rounds --files p4.4.p --method "bnp[sr_patience=Infinity]"
"""

from __future__ import annotations

import argparse
import warnings

import mssbcr
from benchmarks import _common as C


def rounds(name: str, method: str, time_limit: float) -> tuple[mssbcr.Solution, list[tuple[float, float, int, int]]]:
    """``bnp`` on TOP file ``name``; the solution and ``(seconds, LP value, cuts before, cuts after)`` of every
    separation the root tried."""
    from solvers.exact.bnp import colgen

    log: list[tuple[float, float, int, int]] = []
    original = colgen.ColumnGeneration._cuts_in

    def logged(self, x):
        if not self.separating:
            return original(self, x)
        seconds, before = self.deadline.elapsed(), len(self.cuts)
        out = original(self, x)
        log.append((seconds, self.lp_value, before, len(self.cuts)))
        return out

    (run,) = C.parse_methods([method])
    path = next(f for f in C.top_files([int(name[1])], 1) if f.stem == name)
    colgen.ColumnGeneration._cuts_in = logged
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", mssbcr.InstanceWarning)
            sol = mssbcr.solve(mssbcr.read_instance(path), method=run.method, time_limit=time_limit, **run.params)
    finally:
        colgen.ColumnGeneration._cuts_in = original
    return sol, log


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--files", required=True, help="TOP files, e.g. p7.4.o,p4.3.j")
    ap.add_argument("--method", default="bnp", help="bnp, or with parameters: bnp[sr_patience=Infinity]")
    ap.add_argument("--time-limit", type=float, default=60.0)
    args = ap.parse_args(argv)
    rounds("p4.2.a", args.method, 10.0)  # the kernels compiled (or loaded) before any file is timed
    for name in (f.strip() for f in args.files.split(",")):
        sol, log = rounds(name, args.method, args.time_limit)
        st = sol.stats
        print(
            f"{name} {args.method}: {sol.status} {sol.reward:g} / {sol.bound:g} in {sol.runtime:.1f} s; root "
            f"{st.get('root_time', float('nan')):.1f} s, cuts {st.get('sr_cuts', 0)} in {st.get('sr_rounds', 0)} "
            f"rounds, relaxed {st.get('sr_relaxed', '-')}"
        )
        for seconds, lp, before, after in log:
            print(f"  {seconds:7.2f} s  LP {lp:.3f}  cuts {before} -> {after}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
