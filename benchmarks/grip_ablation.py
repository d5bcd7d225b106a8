"""Ablation of GRIP (the paper's Table 3) plus every departure and extension, against the faithful version.

At ⟨5,50⟩ and ⟨5,100⟩ (Table 3's scales), seeds ``0..count-1`` of :func:`mssbcr.generators.uniform`, every
variant solved through :func:`mssbcr.solve` (checked). Variants (``method="grip"`` parameters):

- Table 3: ``GRIP-S3`` (``stages="s3"``: random assignment + pruning), ``GRIP-S3S4`` (``"s3s4"``),
  ``GRIP-S1S2S3`` (``"s1s2s3"``), ``GRIP-Full`` (``"full"``, the faithful configuration);
- pruning as printed in Algorithm 1 (``pruning="printed"``) and the ``"ratio"`` extension, with and without
  Stage IV;
- unlearned assignments for reference: nearest start depot, and none at all (Stage IV alone);
- extensions one at a time: ``reoptimize``, ``samples`` 16 / 64, ``augment``, ``rescore``, ``refine`` (1 s), the
  "leave unassigned" policy (a separately trained checkpoint, ``--unassigned-checkpoint``), and all together;
- ``insertion`` (the cost-benefit greedy with 2-opt) as the yardstick.

Written: ``benchmarks/results/grip_ablation.csv`` and ``.md`` (mean R, RPCB, VLP, time, difference to
GRIP-Full).

Reduced scale (committed table)::

    OMP_NUM_THREADS=1 python benchmarks/grip_ablation.py --count 50

Full scale (the paper's 1000 instances per size)::

    OMP_NUM_THREADS=1 python benchmarks/grip_ablation.py --count 1000
"""

from __future__ import annotations

import argparse
import csv
import os
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import mssbcr
from mssbcr.result import RECORD_FIELDS

RESULTS = Path(__file__).parent / "results"
SCALES = [(5, 50), (5, 100)]

#: Paper Table 3: R per variant.
PAPER = {
    "GRIP-S3": {(5, 50): 6.319, (5, 100): 9.157},
    "GRIP-S3S4": {(5, 50): 14.067, (5, 100): 22.842},
    "GRIP-S1S2S3": {(5, 50): 16.352, (5, 100): 26.084},
    "GRIP-Full": {(5, 50): 17.329, (5, 100): 28.696},
}


def variants(
    unassigned_ck: str | None, ck: str | None, extra: dict[str, str] | None = None
) -> dict[str, tuple[str, dict]]:
    c = {} if ck is None else {"checkpoint": ck}
    out = {
        "GRIP-S3": ("grip", dict(c, stages="s3")),
        "GRIP-S3S4": ("grip", dict(c, stages="s3s4")),
        "GRIP-S1S2S3": ("grip", dict(c, stages="s1s2s3")),
        "GRIP-Full": ("grip", dict(c)),
        "S1S2S3 printed pruning": ("grip", dict(c, stages="s1s2s3", pruning="printed")),
        "Full printed pruning": ("grip", dict(c, pruning="printed")),
        "S1S2S3 ratio pruning": ("grip", dict(c, stages="s1s2s3", pruning="ratio")),
        "Full ratio pruning": ("grip", dict(c, pruning="ratio")),
        "S3S4 nearest-depot assignment": ("grip", dict(c, stages="s3s4", base_assignment="nearest")),
        "S4 only (nothing assigned)": ("grip", dict(c, stages="s3s4", base_assignment="none")),
        "Full + reoptimize": ("grip", dict(c, reoptimize=True)),
        "Full + samples 16": ("grip", dict(c, samples=16)),
        "Full + samples 64": ("grip", dict(c, samples=64)),
        "Full + augment": ("grip", dict(c, augment=True)),
        "Full + samples 64 + rescore 8": ("grip", dict(c, samples=64, rescore=8)),
        "Full + refine (1 s)": ("grip", dict(c, refine=True, time_limit=1.0)),
        "Full + all (1 s)": (
            "grip",
            dict(c, samples=64, augment=True, rescore=8, refine=True, time_limit=1.0),
        ),
        "insertion": ("insertion", {}),
    }
    for label, path in (extra or {}).items():
        out[f"GRIP-Full, {label} policy"] = ("grip", {"checkpoint": path})
        out[f"GRIP-S1S2S3, {label} policy"] = ("grip", {"checkpoint": path, "stages": "s1s2s3"})
        out[f"Full + all (1 s), {label} policy"] = (
            "grip",
            {
                "checkpoint": path,
                "samples": 64,
                "augment": True,
                "rescore": 8,
                "refine": True,
                "time_limit": 1.0,
            },
        )
    if unassigned_ck is not None:
        out["Full, unassigned-column policy"] = ("grip", {"checkpoint": unassigned_ck})
        out["Full, unassigned-column policy + samples 64"] = (
            "grip",
            {"checkpoint": unassigned_ck, "samples": 64},
        )
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=50)
    ap.add_argument("--checkpoint", default=None, help="GRIP checkpoint (default: shipped weights)")
    ap.add_argument("--unassigned-checkpoint", default=None, help="checkpoint of a policy with unassigned=True")
    ap.add_argument(
        "--extra-checkpoint",
        nargs="*",
        default=[],
        metavar="LABEL=PATH",
        help="more policies to compare (GRIP-Full, GRIP-S1S2S3 and Full + all for each)",
    )
    ap.add_argument("--only", nargs="*", help="run only these variants")
    ap.add_argument("--out", default="grip_ablation")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(1)
    t_all = time.perf_counter()
    extra = dict(item.split("=", 1) for item in args.extra_checkpoint)
    var = variants(args.unassigned_checkpoint, args.checkpoint, extra)
    if args.only:
        var = {k: v for k, v in var.items() if k in args.only}
    rows = []
    for M, N in SCALES:
        insts = [mssbcr.generators.uniform(M, N, seed=s) for s in range(args.count)]
        for name, (method, params) in var.items():
            params = dict(params)
            tl = params.pop("time_limit", None)
            t0 = time.perf_counter()
            for inst in insts:
                c0 = time.process_time()
                rec = mssbcr.solve(inst, method, time_limit=tl, seed=0, **params).to_record()
                rec.update(scale=f"{M}x{N}", variant=name, cpu_s=time.process_time() - c0)
                rows.append(rec)
            print(f"<{M},{N}> {name}: {time.perf_counter() - t0:.1f}s", flush=True)
    RESULTS.mkdir(exist_ok=True)
    with (RESULTS / f"{args.out}.csv").open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=["scale", "variant", "cpu_s", *RECORD_FIELDS], extrasaction="ignore")
        w.writeheader()
        w.writerows(rows)
    lines = [
        f"# GRIP ablation ({args.count} uniform instances per scale, seeds 0..{args.count - 1})",
        "",
        f"Command: `OMP_NUM_THREADS=1 python benchmarks/grip_ablation.py --count {args.count}"
        + (f" --unassigned-checkpoint {args.unassigned_checkpoint}" if args.unassigned_checkpoint else "")
        + (" --extra-checkpoint " + " ".join(args.extra_checkpoint) if args.extra_checkpoint else "")
        + f"`; shared 2-core CPU, one torch thread; total {time.perf_counter() - t_all:.0f} s. "
        "Time: wall seconds per instance (inflated by other jobs on the machine) and process CPU seconds.",
        "",
        "| ⟨M,N⟩ | variant | R | vs GRIP-Full | RPCB | VLP | wall s | CPU s | paper R |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for M, N in SCALES:
        sc = f"{M}x{N}"
        full = np.mean([r["reward"] for r in rows if r["scale"] == sc and r["variant"] == "GRIP-Full"] or [np.nan])
        for name in var:
            rs = [r for r in rows if r["scale"] == sc and r["variant"] == name]
            R = np.mean([r["reward"] for r in rs])
            lines.append(
                f"| ⟨{M},{N}⟩ | {name} | {R:.3f} | {100 * (R / full - 1):+.2f}% | "
                f"{np.mean([r['rpcb'] for r in rs]):.3f} | {np.mean([r['vlp'] for r in rs]):.3f} | "
                f"{np.mean([r['time_s'] for r in rs]):.4f} | {np.mean([r['cpu_s'] for r in rs]):.4f} | "
                f"{PAPER.get(name, {}).get((M, N), '')} |"
            )
    text = "\n".join(lines) + "\n"
    (RESULTS / f"{args.out}.md").write_text(text)
    print(text)


if __name__ == "__main__":
    main()
