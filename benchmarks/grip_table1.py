"""Table 1 of the GRIP paper for GRIP (this toolkit's implementation), beside ``insertion`` and ``pyvrp``.

For each scale ⟨M, N⟩ of Table 1 (NT: ⟨5,50⟩ ⟨5,100⟩ ⟨7,70⟩ ⟨10,100⟩; GT: ⟨5,200⟩ ⟨5,300⟩ ⟨10,500⟩
⟨20,1000⟩) and seeds ``0..count-1`` of :func:`mssbcr.generators.uniform`, every method is solved through
:func:`mssbcr.solve` (every number comes from the checker). Methods:

- ``grip``: GRIP-Full, faithful configuration, greedy decoding (deterministic);
- ``grip_best``: GRIP with its best inference options under a 1 s budget per instance: up to 1024 sampled
  assignments, the 8 symmetries, the best 8 re-scored with re-optimised tours (``rescore``), then the
  ``refine`` local search on the chosen solution (``solve(..., refine=True)``), 1 s for the whole call;
- ``insertion``: the cost-benefit insertion greedy with 2-opt (runs to completion);
- ``insertion+refine``: the same followed by the ``refine`` local search (1 s);
- ``pyvrp``: PyVRP's ILS at the same 1 s time limit.

Written: ``benchmarks/results/grip_table1.csv`` (one ``Result`` record per instance and method) and
``benchmarks/results/grip_table1.md`` (means in Table 1's layout, beside the paper's GRIP row, and the
relative gap of ``grip_best`` to ``insertion`` and ``pyvrp``).

Reduced scale (what produced the committed table, shared 2-core machine, one thread)::

    OMP_NUM_THREADS=1 python benchmarks/grip_table1.py --count-nt 50 --count-gt 10

Full scale (1000 instances per size, as in the paper; hours)::

    OMP_NUM_THREADS=1 python benchmarks/grip_table1.py --count-nt 1000 --count-gt 1000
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

#: Paper Table 1, GRIP: (R, RPCB, VLP).
PAPER_GRIP = {
    (5, 50): (17.329, 3.930, 0.661),
    (5, 100): (28.696, 6.048, 0.520),
    (7, 70): (28.680, 4.533, 0.791),
    (10, 100): (45.442, 5.255, 0.889),
    (5, 200): (43.272, 8.877, 0.369),
    (5, 300): (54.062, 10.805, 0.299),
    (10, 500): (138.061, 13.976, 0.478),
    (20, 1000): (367.544, 18.704, 0.669),
}

BEST_SAMPLES = 1024


def method_calls(budget: float, checkpoint: str | None) -> dict[str, tuple[str, dict]]:
    ck = {} if checkpoint is None else {"checkpoint": checkpoint}
    return {
        "grip": ("grip", dict(ck)),
        "grip_best": (
            "grip",
            dict(ck, samples=BEST_SAMPLES, augment=True, rescore=8, refine=True, time_limit=budget),
        ),
        "insertion": ("insertion", {}),
        "insertion+refine": ("insertion", {"refine": True, "time_limit": budget}),
        "pyvrp": ("pyvrp", {"time_limit": budget}),
    }


def run(args: argparse.Namespace) -> list[dict]:
    import torch

    torch.set_num_threads(1)
    calls = method_calls(args.time_limit, args.checkpoint)
    scales = [("NT", s, args.count_nt) for s in NT] + [("GT", s, args.count_gt) for s in GT]
    if args.scales:
        wanted = {tuple(int(v) for v in s.split("x")) for s in args.scales}
        scales = [x for x in scales if x[1] in wanted]
    rows = []
    for group, (M, N), count in scales:
        for name in args.methods:
            method, params = calls[name]
            if name in args.only_first_scales and (M, N) not in ((5, 50), (5, 200)):
                continue
            params = dict(params)
            tl = params.pop("time_limit", None)
            t0 = time.perf_counter()
            for seed in range(count):
                inst = mssbcr.generators.uniform(M, N, seed=seed)
                c0 = time.process_time()
                res = mssbcr.solve(inst, method, time_limit=tl, seed=0, **params)
                rec = res.to_record()
                rec.update(group=group, scale=f"{M}x{N}", method=name, time_limit=tl, cpu_s=time.process_time() - c0)
                rows.append(rec)
            print(f"{group} <{M},{N}> {name}: {count} instances in {time.perf_counter() - t0:.1f}s", flush=True)
    return rows


def table(rows: list[dict]) -> str:
    by: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        by.setdefault((r["scale"], r["method"]), []).append(r)
    methods = list(dict.fromkeys(r["method"] for r in rows))
    scales = list(dict.fromkeys(r["scale"] for r in rows))
    lines = [
        "| ⟨M,N⟩ | n | method | R | RPCB | VLP | wall s/instance | CPU s/instance | paper GRIP R |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for sc in scales:
        M, N = (int(v) for v in sc.split("x"))
        for m in methods:
            rs = by.get((sc, m))
            if not rs:
                continue
            R = np.mean([r["reward"] for r in rs])
            rp = np.mean([r["rpcb"] for r in rs])
            vl = np.mean([r["vlp"] for r in rs])
            t = np.mean([r["time_s"] for r in rs])
            c = np.mean([r["cpu_s"] for r in rs])
            paper = PAPER_GRIP[(M, N)][0] if m == "grip" else ""
            lines.append(
                f"| ⟨{M},{N}⟩ | {len(rs)} | {m} | {R:.3f} | {rp:.3f} | {vl:.3f} | {t:.3f} | {c:.3f} | {paper} |"
            )
    lines += ["", "Relative reward difference (mean over the same instances):", ""]
    lines += [
        "| ⟨M,N⟩ | grip / insertion - 1 | grip_best / insertion - 1 | grip_best / pyvrp - 1 |",
        "|---|---|---|---|",
    ]
    for sc in scales:

        def mean(m: str, sc: str = sc) -> float | None:
            rs = by.get((sc, m))
            return float(np.mean([r["reward"] for r in rs])) if rs else None

        def rel(a: str, b: str) -> str:
            x, y = mean(a), mean(b)
            return "" if x is None or y is None or y == 0 else f"{100 * (x / y - 1):+.2f}%"

        lines.append(
            f"| {sc} | {rel('grip', 'insertion')} | {rel('grip_best', 'insertion')} | {rel('grip_best', 'pyvrp')} |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count-nt", type=int, default=50)
    ap.add_argument("--count-gt", type=int, default=10)
    ap.add_argument("--time-limit", type=float, default=1.0, help="seconds per instance for the timed methods")
    ap.add_argument("--checkpoint", default=None, help="GRIP checkpoint (default: the shipped weights)")
    ap.add_argument("--methods", nargs="+", default=["grip", "grip_best", "insertion", "insertion+refine", "pyvrp"])
    ap.add_argument(
        "--only-first-scales",
        nargs="*",
        default=["grip_best", "insertion+refine", "pyvrp"],
        help="methods run only at <5,50> and <5,200> (the 1 s comparison)",
    )
    ap.add_argument("--scales", nargs="*", help="subset, e.g. 5x50 20x1000")
    ap.add_argument("--out", default="grip_table1")
    args = ap.parse_args()
    t0 = time.perf_counter()
    rows = run(args)
    RESULTS.mkdir(exist_ok=True)
    fields = ["group", "scale", "time_limit", "cpu_s", *RECORD_FIELDS]
    with (RESULTS / f"{args.out}.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=fields, extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    cmd = f"OMP_NUM_THREADS=1 python {shlex.join(sys.argv)}"
    head = (
        f"# GRIP on Table 1 scales ({args.count_nt} NT / {args.count_gt} GT instances per scale, "
        "seeds 0..n-1)\n\n"
        f"Command: `{cmd}`; shared 2-core CPU, 1 torch thread; "
        f"total {time.perf_counter() - t0:.0f} s.\n"
        f"grip_best = samples={BEST_SAMPLES}, augment, rescore=8, then solve(refine=True), "
        f"time_limit={args.time_limit} s.\n\n"
    )
    (RESULTS / f"{args.out}.md").write_text(head + table(rows))
    print(head + table(rows))


if __name__ == "__main__":
    main()
