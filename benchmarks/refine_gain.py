"""What ``refine`` adds to the greedy heuristics, and the metrics of ``insertion`` itself.

For each scale ``<M, N>`` and seeds ``0..S-1`` of :func:`mssbcr.generators.uniform`, every base method
(``insertion``, and ``greedy`` where installed) is solved alone and with ``refine=True``; the table gives the
mean R, RPCB and VLP (all from the checker), the mean per-instance time, and the mean relative reward gain
of the refined solution over the base one. ``refine`` runs to a local optimum (no time limit).

Reduced scale (what produced the committed table on a shared 2-core machine)::

    OMP_NUM_THREADS=1 python -m benchmarks.refine_gain --scale 5x50:200 --scale 10x100:200 \
        --scale 5x200:20 --scale 20x1000:3

Full scale::

    OMP_NUM_THREADS=1 python -m benchmarks.refine_gain --scale 5x50:200 --scale 10x100:200 \
        --scale 5x200:200 --scale 20x1000:50
"""

from __future__ import annotations

import argparse
import os
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mssbcr
from benchmarks import _common as C

RESULTS = Path(__file__).parent / "results" / "refine_gain.md"


def _scale(text: str) -> tuple[int, int, int]:
    """``"5x50:200"`` -> ``(5, 50, 200)``: a size (:func:`benchmarks._common.parse_size`) and its number of seeds."""
    size, sep, seeds = text.partition(":")
    (m, n), count = C.parse_size(size), int(seeds) if seeds.strip().isdigit() else 0
    if not sep or count < 1:
        raise mssbcr.InvalidParameterError(f"--scale must be MxN:SEEDS with SEEDS >= 1, e.g. 5x50:200, got {text!r}")
    return m, n, count


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scale", action="append", help="MxN:SEEDS (repeatable), e.g. 5x50:200")
    ap.add_argument("--methods", nargs="+", default=["insertion,greedy"], help="comma-separated base methods")
    ap.add_argument("--out", type=Path, default=RESULTS)
    args = ap.parse_args(argv)
    scales = (
        [_scale(s) for s in args.scale] if args.scale else [(5, 50, 200), (10, 100, 200), (5, 200, 20), (20, 1000, 3)]
    )
    methods = [r.method for r in C.parse_methods(args.methods) if r.spec.available]  # the installed ones

    warm = mssbcr.generators.uniform(2, 10, seed=0)
    for m in methods:
        mssbcr.solve(warm, m, refine=True)  # numba compilation / cache load outside the timings

    rows = []
    for M, N, S in scales:
        insts = [mssbcr.generators.uniform(M, N, seed=s) for s in range(S)]
        for inst in insts:
            inst.dist  # noqa: B018  (the distance matrix is built outside the timings)
        for m in methods:
            keys = ("R", "RPCB", "VLP", "t", "Rr", "RPCBr", "VLPr", "tr")
            stats: dict[str, list[float]] = {k: [] for k in keys}
            gains = []
            for inst in insts:
                a = mssbcr.solve(inst, m)
                b = mssbcr.solve(inst, m, refine=True)
                for suffix, res in (("", a), ("r", b)):
                    stats["R" + suffix].append(res.evaluation.reward)
                    stats["RPCB" + suffix].append(res.evaluation.rpcb)
                    stats["VLP" + suffix].append(res.evaluation.vlp)
                    stats["t" + suffix].append(res.runtime)
                gains.append((b.reward - a.reward) / a.reward if a.reward > 0 else 0.0)
            mean = {k: float(np.mean(v)) for k, v in stats.items()}
            gain = float(np.mean(gains))
            better = sum(r2 > r1 + 1e-9 for r1, r2 in zip(stats["R"], stats["Rr"], strict=True))
            rows.append((M, N, S, m, mean, gain, better))
            print(
                f"<{M},{N}> x{S} {m}: R {mean['R']:.3f} -> {mean['Rr']:.3f} (+{100 * gain:.2f}%, better on "
                f"{better}/{S}); RPCB {mean['RPCB']:.3f} -> {mean['RPCBr']:.3f}; VLP {mean['VLP']:.3f} -> "
                f"{mean['VLPr']:.3f}; time {mean['t'] * 1e3:.1f} ms -> {mean['tr'] * 1e3:.1f} ms",
                flush=True,
            )

    cmd = " ".join(f"--scale {M}x{N}:{S}" for M, N, S in scales)
    lines = [
        "# Refine gain",
        "",
        "Uniform instances (`mssbcr.generators.uniform`, seeds 0..S-1). Each base method alone, then with",
        "`refine=True` (local search to a local optimum: 2-opt/or-opt, insertion, exchange,",
        "eject-and-refill, relocate, swap).",
        "All metrics are the checker's; time is per instance (mean, wall clock, single thread, after",
        "warm-up; the refined time includes the base method). Gain = mean over instances of",
        "(R_refined - R_base) / R_base.",
        "",
        f"Command: `OMP_NUM_THREADS=1 python -m benchmarks.refine_gain {cmd}`",
        f"Machine: {os.cpu_count()} logical CPUs (shared; load average {os.getloadavg()[0]:.1f} at the end "
        "of the run, so timings are pessimistic).",
        "",
        "| scale | seeds | method | R | RPCB | VLP | time ms | R +refine | RPCB +refine | VLP +refine "
        "| time ms +refine | gain | improved |",
        "|:---|---:|:---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for M, N, S, m, mean, gain, better in rows:
        lines.append(
            f"| ⟨{M},{N}⟩ | {S} | {m} | {mean['R']:.3f} | {mean['RPCB']:.3f} | {mean['VLP']:.3f} | "
            f"{mean['t'] * 1e3:.1f} | {mean['Rr']:.3f} | {mean['RPCBr']:.3f} | {mean['VLPr']:.3f} | "
            f"{mean['tr'] * 1e3:.1f} | {100 * gain:+.2f}% | {better}/{S} |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
