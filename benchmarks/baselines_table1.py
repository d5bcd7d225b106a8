"""Table 1 of the GRIP paper for the baselines and reference heuristics of this toolkit.

For each scale ⟨M, N⟩ of the paper's Table 1 (normal testing ⟨5,50⟩ ⟨5,100⟩ ⟨7,70⟩ ⟨10,100⟩, generalisation
testing ⟨5,200⟩ ⟨5,300⟩ ⟨10,500⟩ ⟨20,1000⟩) and seeds ``0..count-1`` of :func:`mssbcr.generators.uniform`,
every method is solved through :func:`mssbcr.solve` (so every number comes from the checker and an
infeasible solution would stop the run). Written:

- ``benchmarks/results/baselines_table1.csv``: one row per (instance, method) - the ``Result`` record plus
  the scale and the time limit given;
- ``benchmarks/results/baselines_table1.md``: mean R, RPCB, VLP and time per instance in Table 1's layout,
  beside the paper's EL / Greedy / GRIP rows.

Time limits: ``--time-limit auto`` (default) gives the anytime methods (``el``, ``ortools``, ``pyvrp``) 1 s
per 100 nodes; a number gives them that many seconds. ``insertion``, ``greedy`` and ``refine`` run to
completion (``el`` also stops at its own iteration budget, 100 mutations per candidate node and agent).

Reduced scale (what produced the committed table, on a shared 2-core machine)::

    OMP_NUM_THREADS=1 python benchmarks/baselines_table1.py --count-nt 20 --count-gt 5

Full scale (the paper's 1000 instances per size; hours)::

    OMP_NUM_THREADS=1 python benchmarks/baselines_table1.py --count-nt 1000 --count-gt 1000
"""

from __future__ import annotations

import argparse
import csv
import os
import shlex
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import mssbcr
from mssbcr.result import RECORD_FIELDS

RESULTS = Path(__file__).parent / "results"
NT = [(5, 50), (5, 100), (7, 70), (10, 100)]
GT = [(5, 200), (5, 300), (10, 500), (20, 1000)]
METHODS = ("insertion", "insertion+refine", "greedy", "el", "ortools", "pyvrp")
ANYTIME = {"el", "ortools", "pyvrp"}

#: Table 1 of the GRIP paper: (R, RPCB, VLP) per method and scale (means over 1000 uniform instances).
PAPER = {
    "EL": {
        (5, 50): (15.229, 3.773, 0.545),
        (5, 100): (24.192, 5.201, 0.405),
        (7, 70): (25.000, 4.080, 0.637),
        (10, 100): (39.542, 4.380, 0.710),
        (5, 200): (31.667, 6.648, 0.252),
        (5, 300): (35.996, 7.370, 0.188),
        (10, 500): (74.587, 7.629, 0.235),
        (20, 1000): (159.283, 8.103, 0.251),
    },
    "Greedy": {
        (5, 50): (15.666, 3.534, 0.524),
        (5, 100): (25.609, 5.457, 0.414),
        (7, 70): (25.777, 3.951, 0.624),
        (10, 100): (41.545, 4.438, 0.717),
        (5, 200): (39.567, 8.217, 0.310),
        (5, 300): (50.968, 10.307, 0.263),
        (10, 500): (125.953, 12.829, 0.395),
        (20, 1000): (338.740, 17.223, 0.540),
    },
    "GRIP": {
        (5, 50): (17.329, 3.930, 0.661),
        (5, 100): (28.696, 6.048, 0.520),
        (7, 70): (28.680, 4.533, 0.791),
        (10, 100): (45.442, 5.255, 0.889),
        (5, 200): (43.272, 8.877, 0.369),
        (5, 300): (54.062, 10.805, 0.299),
        (10, 500): (138.061, 13.976, 0.478),
        (20, 1000): (367.544, 18.704, 0.669),
    },
}


def _solve(inst: mssbcr.Instance, method: str, limit: float | None) -> mssbcr.Result:
    if method.endswith("+refine"):
        return mssbcr.solve(inst, method.removesuffix("+refine"), refine=True)
    return mssbcr.solve(inst, method, time_limit=limit if method in ANYTIME else None)


def _limit(arg: str, n: int) -> float | None:
    if arg == "auto":
        return 0.01 * n
    if arg == "none":
        return None
    return float(arg)


def _available(methods: list[str]) -> list[str]:
    specs = mssbcr.registry.all_specs()
    out = []
    for m in methods:
        base = m.removesuffix("+refine")
        needed = [base] + (["refine"] if m.endswith("+refine") else [])
        if all(n in specs and specs[n].available for n in needed):
            out.append(m)
        else:
            print(f"skipping {m}: not installed")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count-nt", type=int, default=20, help="instances per normal-testing scale")
    ap.add_argument("--count-gt", type=int, default=5, help="instances per generalisation-testing scale")
    ap.add_argument("--count", type=int, default=None, help="the same count for every scale")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated, e.g. greedy,el")
    ap.add_argument("--time-limit", default="auto", help="'auto' (1 s per 100 nodes), 'none', or seconds")
    ap.add_argument("--scales", default=None, help="subset of scales, e.g. '5x50,20x1000'")
    ap.add_argument("--tag", default="table1", help="output files baselines_<tag>.csv / .md")
    args = ap.parse_args(argv)

    methods = _available([m.strip() for m in args.methods.split(",") if m.strip()])
    scales = [(s, "NT") for s in NT] + [(s, "GT") for s in GT]
    if args.scales:
        wanted = {tuple(int(v) for v in t.split("x")) for t in args.scales.split(",")}
        scales = [(s, g) for s, g in scales if s in wanted]
    RESULTS.mkdir(parents=True, exist_ok=True)
    csv_path = RESULTS / f"baselines_{args.tag}.csv"
    rows: list[dict] = []
    fields = ["group", "scale", "time_limit", *RECORD_FIELDS]
    with csv_path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=fields)
        writer.writeheader()
        for (M, N), group in scales:
            count = (
                args.count if args.count is not None else (args.count_nt if group == "NT" else args.count_gt)
            )
            limit = _limit(args.time_limit, N)
            for method in methods:
                t0 = time.perf_counter()
                for seed in range(count):
                    inst = mssbcr.generators.uniform(M, N, seed=seed)
                    res = _solve(inst, method, limit)
                    rec = res.to_record()
                    rec["method"] = method
                    row = {"group": group, "scale": f"{M}x{N}", "time_limit": limit, **rec}
                    writer.writerow(row)
                    rows.append(row)
                fh.flush()
                mine = [r for r in rows if r["scale"] == f"{M}x{N}" and r["method"] == method]
                print(
                    f"<{M},{N}> {method:17s} R {np.mean([r['reward'] for r in mine]):8.3f}  "
                    f"({time.perf_counter() - t0:.1f} s for {count})",
                    flush=True,
                )
    md = _markdown(rows, scales, methods, args)
    (RESULTS / f"baselines_{args.tag}.md").write_text(md)
    print(md)
    return 0


def _markdown(rows: list[dict], scales: list, methods: list[str], args: argparse.Namespace) -> str:
    lines = [
        "# Baselines on the GRIP paper's Table 1 scales",
        "",
        "Uniform instances (`mssbcr.generators.uniform`, seeds 0..count-1); every number re-measured by "
        "the checker, every solution feasible. `time` is the mean wall time per instance in seconds (one "
        "core of a shared machine). Paper rows (EL, Greedy, GRIP) are the means over 1000 instances "
        "reported in Table 1; ours are means over far fewer instances (see the counts), so differences of "
        "a few percent are noise.",
        "",
        f"Command: `OMP_NUM_THREADS=1 python {shlex.join(sys.argv)}`",
        "",
    ]
    for group in ("NT", "GT"):
        sc = [s for s, g in scales if g == group]
        if not sc:
            continue
        head = "| method | " + " | ".join(f"⟨{m},{n}⟩ R | RPCB | VLP | time" for m, n in sc) + " |"
        lines += [f"## {group}", "", head, "|---|" + "---|" * (4 * len(sc))]
        for name, table in PAPER.items():
            cells = []
            for s in sc:
                r, rp, v = table[s]
                cells += [f"{r:.3f}", f"{rp:.3f}", f"{v:.3f}", ""]
            lines.append(f"| paper {name} | " + " | ".join(cells) + " |")
        for method in methods:
            cells = []
            for m, n in sc:
                mine = [r for r in rows if r["scale"] == f"{m}x{n}" and r["method"] == method]
                if not mine:
                    cells += ["", "", "", ""]
                    continue
                cells += [
                    f"{np.mean([r['reward'] for r in mine]):.3f}",
                    f"{np.mean([r['rpcb'] for r in mine]):.3f}",
                    f"{np.mean([r['vlp'] for r in mine]):.3f}",
                    f"{np.mean([r['time_s'] for r in mine]):.3f}",
                ]
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        counts = sorted(
            {len([r for r in rows if r["scale"] == f"{m}x{n}"]) // max(1, len(methods)) for m, n in sc}
        )
        lines += ["", f"Instances per scale: {', '.join(str(c) for c in counts)}.", ""]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(main())
