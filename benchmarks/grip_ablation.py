"""Ablation of GRIP (the paper's Table 3) plus every departure and extension, against the faithful version.

At ⟨5,50⟩ and ⟨5,100⟩ (Table 3's scales), seeds ``0..count-1`` of :func:`mssbcr.generators.uniform`, every
variant solved through :func:`mssbcr.solve` (checked). Variants (``method="grip"`` parameters):

- Table 3: ``GRIP-S3`` (``stages="s3"``: random assignment + pruning), ``GRIP-S3S4`` (``"s3s4"``),
  ``GRIP-S1S2S3`` (``"s1s2s3"``), ``GRIP-Full`` (``"full"``), all in the faithful configuration
  (``faithful=True``), as is every variant below unless it says otherwise;
- GRIP v2, the default (``feedback`` policy, re-optimised tours), and its policy in the faithful pipeline;
- pruning as printed in Algorithm 1 (``pruning="printed"``) and the ``"ratio"`` extension, with and without
  Stage IV;
- unlearned assignments for reference: nearest start depot, and none at all (Stage IV alone);
- extensions one at a time: ``reoptimize``, ``samples`` 16 / 64, ``augment``, ``rescore``, ``refine`` (1 s), the
  "leave unassigned" policy (a separately trained checkpoint, ``--unassigned-checkpoint``), and all together;
- ``insertion`` (the cost-benefit greedy with 2-opt) as the yardstick.

Each variant is a labelled method (the ``method`` column holds the label) with its parameters. Instances are
written once as ``mssbcr.instance.v1`` JSON into ``<out-dir>/table1_instances/`` (shared with
``baselines_table1.py`` and ``grip_table1.py``), and every variant solves them through
:func:`mssbcr.batch.run_batch` (resumable: a rerun runs only the rows the CSV lacks and retries failed ones;
``--redo LABEL`` reruns a variant). Written (``<out>`` = ``grip_ablation`` by default, in ``--out-dir``,
default ``benchmarks/results``):

- ``<out>_records.csv``: one ``mssbcr`` results row per (instance, variant)
  (:data:`mssbcr.result.RECORD_FIELDS`, readable with :func:`mssbcr.read_results`), with each variant's
  parameters, time limit and weights beside it in ``.settings.json``;
- ``<out>.md``: mean R, RPCB, VLP, wall time and difference to GRIP-Full, beside the paper's Table 3, computed
  from the CSV rows of this run's instances.

Reduced scale (what produced the committed ``grip_ablation_records.csv`` / ``grip_ablation.md``; the extra
policies are the shipped ones, see ``solvers/grip/weights/README.md``)::

    OMP_NUM_THREADS=1 python -m benchmarks.grip_ablation --count 50 --unassigned-checkpoint shipped:grip_unassigned \
        --extra-checkpoint previous=shipped:grip_s3reward edge=shipped:grip_edge \
        faithful-reward=shipped:grip_faithful_reward untrained=shipped:grip_untrained --jobs 2

Full scale (the paper's 1000 instances per size)::

    OMP_NUM_THREADS=1 python -m benchmarks.grip_ablation --count 1000
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mssbcr
from benchmarks import _common as C
from benchmarks import paper
from mssbcr.batch import record_method

SCALES = [(5, 50), (5, 100)]

#: Paper Table 3: R per variant.
PAPER = paper.table3()


def variants(
    unassigned_ck: str | None, ck: str | None, extra: dict[str, str] | None = None
) -> dict[str, tuple[str, dict]]:
    c = {"faithful": True} if ck is None else {"faithful": True, "checkpoint": ck}
    out = {
        "GRIP v2 (the default)": ("grip", {}),
        "GRIP v2 policy, faithful pipeline": (
            "grip",
            {"checkpoint": "shipped:grip", "reoptimize": False, "pruning": "intended", "polish": 0, "exchange": False},
        ),
        "GRIP v2 pipeline, no policy (S4 + V from empty tours)": (
            "grip",
            {"stages": "s3s4", "base_assignment": "none"},
        ),
        "GRIP v2, intended pruning": ("grip", {"pruning": "intended"}),
        "GRIP v2, no polish": ("grip", {"polish": 0}),
        "GRIP v2, no exchanges (Stage V)": ("grip", {"exchange": False}),
        "GRIP v2, 12 rounds": ("grip", {"rounds": 12}),
        "GRIP v2, no unassigned bias": ("grip", {"unassigned_bias": 0.0}),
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
        "Full + exchanges (Stage V)": ("grip", dict(c, exchange=True)),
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
        out[f"GRIP-Full, {label} policy"] = ("grip", {"faithful": True, "checkpoint": path})
        out[f"GRIP-S1S2S3, {label} policy"] = ("grip", {"faithful": True, "checkpoint": path, "stages": "s1s2s3"})
        out[f"Full + all (1 s), {label} policy"] = (
            "grip",
            {
                "faithful": True,
                "checkpoint": path,
                "samples": 64,
                "augment": True,
                "rescore": 8,
                "refine": True,
                "time_limit": 1.0,
            },
        )
    if unassigned_ck is not None:
        out["Full, unassigned-column policy"] = ("grip", {"faithful": True, "checkpoint": unassigned_ck})
        out["Full, unassigned-column policy + samples 64"] = (
            "grip",
            {"faithful": True, "checkpoint": unassigned_ck, "samples": 64},
        )
    return out


def variant_runs(var: dict[str, tuple[str, dict]]) -> tuple[list[C.MethodRun], dict[str, float | None]]:
    """The labelled runs of :func:`variants` and the time limit of each (``time_limit`` is ``solve()``'s)."""
    runs, limits = [], {}
    for label, (method, params) in var.items():
        params = dict(params)
        limits[label] = params.pop("time_limit", None)
        run = C.variant(label, method, params)
        if run.label == record_method(run.method, run.refine) and not run.params:
            run = C.MethodRun(run.method, run.refine)  # a plain method (insertion): no label needed
        runs.append(run)
    return runs, limits


def main(argv: list[str] | None = None) -> int:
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
    ap.add_argument("--only", nargs="*", help="run only these variants (comma-separated)")
    C.add_stem_options(ap, "grip_ablation")
    args = ap.parse_args(argv)
    args.only = C.split_names(args.only or [])
    root = args.out_dir.resolve()
    C.quiet_instance_warnings()
    import torch

    torch.set_num_threads(1)
    var = variants(args.unassigned_checkpoint, args.checkpoint, C.parse_extra(args.extra_checkpoint))
    if args.only:
        unknown = [v for v in args.only if v not in var]
        if unknown:
            raise mssbcr.InvalidParameterError(
                f"--only: unknown variant(s) {', '.join(map(repr, unknown))}; choose from {', '.join(map(repr, var))}"
            )
        var = {k: v for k, v in var.items() if k in args.only}
    runs, limits = variant_runs(var)
    instances = C.ensure_instances(root, "table1_instances", "uniform", SCALES, args.count)
    csv_path = root / f"{args.out}_records.csv"
    C.run_labelled(csv_path, runs, limits, args, root, [(instances, runs)])
    rows = C.load_rows(csv_path, instances)
    text = markdown(rows, [r.name for r in runs], args.count, C.command_line("grip_ablation", argv))
    (root / f"{args.out}.md").write_text(text)
    print(text)
    print(f"wrote {csv_path} and {root / f'{args.out}.md'}")
    return 0


def markdown(rows: list[dict], names: list[str], count: int, command: str) -> str:
    """Table 3's layout from the CSV rows (failed runs left out of the means and listed at the end)."""
    ok = [r for r in rows if not r["error"]]
    total = sum(r["time_s"] for r in rows if r["time_s"] == r["time_s"])
    lines = [
        f"# GRIP ablation ({count} uniform instances per scale, seeds 0..{count - 1})",
        "",
        f"Command: `{command}`; shared 2-core CPU, one torch thread; total solve time {total:.0f} s. "
        "Time: wall seconds per instance (inflated by other jobs on the machine).",
        "",
        "| ⟨M,N⟩ | variant | R | vs GRIP-Full | RPCB | VLP | wall s | paper R |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for M, N in SCALES:
        mine = [r for r in ok if (r["M"], r["N"]) == (M, N)]
        full = C.mean(r["reward"] for r in mine if r["method"] == "GRIP-Full")
        for name in names:
            rs = [r for r in mine if r["method"] == name]
            if not rs:
                continue
            R = C.mean(r["reward"] for r in rs)
            vs = f"{100 * (R / full - 1):+.2f}%" if full == full and full else ""
            lines.append(
                f"| ⟨{M},{N}⟩ | {name} | {R:.3f} | {vs} | "
                f"{C.mean(r['rpcb'] for r in rs):.3f} | {C.mean(r['vlp'] for r in rs):.3f} | "
                f"{C.mean(r['time_s'] for r in rs):.4f} | {PAPER.get(name, {}).get((M, N), '')} |"
            )
    errors = C.errors_section(rows)
    if errors:
        lines += ["", *errors]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
