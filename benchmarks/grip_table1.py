"""Table 1 of the GRIP paper for GRIP (this toolkit's implementation), beside ``insertion`` and ``pyvrp``.

For each scale ⟨M, N⟩ of Table 1 (NT: ⟨5,50⟩ ⟨5,100⟩ ⟨7,70⟩ ⟨10,100⟩; GT: ⟨5,200⟩ ⟨5,300⟩ ⟨10,500⟩
⟨20,1000⟩) and seeds ``0..count-1`` of :func:`mssbcr.generators.uniform`, every method is solved through
:func:`mssbcr.solve` (every number comes from the checker). Methods:

- ``grip``: GRIP-Full, the default configuration (GRIP v2: the ``feedback`` model decoded in rounds,
  re-optimised tours), greedy decoding (deterministic);
- ``grip_faithful``: GRIP-Full in the paper's configuration (``faithful=True``), greedy decoding;
- ``grip_best``: GRIP with its best inference options under a 1 s budget per instance: up to 1024 sampled
  assignments, the 8 symmetries, the best 8 re-scored with re-optimised tours (``rescore``), then the
  ``refine`` local search on the chosen solution (``solve(..., refine=True)``), 1 s for the whole call;
- ``insertion``: the cost-benefit insertion greedy with 2-opt (runs to completion);
- ``insertion+refine``: the same followed by the ``refine`` local search (1 s);
- ``pyvrp``: PyVRP's ILS at the same 1 s time limit.

Instances are written once as ``mssbcr.instance.v1`` JSON into ``<out-dir>/table1_instances/`` (shared with
``baselines_table1.py`` and ``grip_ablation.py``); each method solves them through
:func:`mssbcr.batch.run_batch` (resumable: a rerun runs only the rows the CSV lacks and retries failed ones;
``--redo grip,grip_best`` reruns those methods, e.g. after new weights). Written (``<out>`` = ``grip_table1``
by default, in ``--out-dir``, default ``benchmarks/results``):

- ``<out>_records.csv``: one ``mssbcr`` results row per (instance, method)
  (:data:`mssbcr.result.RECORD_FIELDS`, readable with :func:`mssbcr.read_results`; the ``method`` column holds
  the labels above), with the settings that change a row's value (time limits, GRIP's parameters and
  weights) beside it in ``.settings.json``;
- ``<out>.md``: means in Table 1's layout, beside the paper's GRIP row, and the relative gap of ``grip`` and
  ``grip_best`` to ``insertion`` and ``pyvrp``, computed from the CSV rows of this run's instances.

``--extra-checkpoint LABEL=PATH`` (``shipped:NAME`` accepted) adds ``grip[LABEL]``, greedy decoding with other
weights, at every scale.

What produced the committed ``grip_table1_full_records.csv.gz`` (compressed: made with the faithful weights,
then shipped as ``grip.pt``, so no rerun appends to it) / ``grip_table1_full.md`` (instances written to a scratch
folder, regenerated from their seeds)::

    OMP_NUM_THREADS=1 python -m benchmarks.grip_table1 --count-nt 1000 --count-gt 50 \
        --methods grip,grip_best,insertion,pyvrp \
        --extra-checkpoint previous=shipped:grip_s3reward edge=shipped:grip_edge \
        --out grip_table1_full --out-dir /tmp/t1 --jobs 2

Full scale (1000 instances at every size; hours)::

    OMP_NUM_THREADS=1 python -m benchmarks.grip_table1 --count-nt 1000 --count-gt 1000
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mssbcr
from benchmarks import _common as C
from benchmarks import paper
from mssbcr.batch import record_method

NT = [(5, 50), (5, 100), (7, 70), (10, 100)]
GT = [(5, 200), (5, 300), (10, 500), (20, 1000)]
FIRST_SCALES = ((5, 50), (5, 200))
METHODS = ("grip", "grip_faithful", "grip_best", "insertion", "insertion+refine", "pyvrp")

#: Paper Table 1, GRIP: (R, RPCB, VLP).
PAPER_GRIP = paper.table1()["GRIP"]

BEST_SAMPLES = 1024


def method_calls(budget: float, checkpoint: str | None) -> dict[str, tuple[str, dict]]:
    """Label -> (registry method, parameters); ``time_limit`` and ``refine`` are ``solve()``'s own."""
    ck = {} if checkpoint is None else {"checkpoint": checkpoint}
    return {
        "grip": ("grip", dict(ck)),
        "grip_faithful": ("grip", {"faithful": True}),
        "grip_best": (
            "grip",
            dict(ck, samples=BEST_SAMPLES, augment=True, rescore=8, refine=True, time_limit=budget),
        ),
        "insertion": ("insertion", {}),
        "insertion+refine": ("insertion", {"refine": True, "time_limit": budget}),
        "pyvrp": ("pyvrp", {"time_limit": budget}),
    }


def method_runs(
    names: Sequence[str], budget: float, checkpoint: str | None, extra: dict[str, str] | None = None
) -> tuple[list[C.MethodRun], dict[str, float | None]]:
    """The runs of ``--methods`` (labels of :func:`method_calls`) and the time limit of each; each
    ``extra`` policy ``LABEL -> PATH`` adds ``grip[LABEL]`` (greedy decoding)."""
    calls = method_calls(budget, checkpoint)
    names = list(names)
    for label, path in (extra or {}).items():
        calls[f"grip[{label}]"] = method_calls(budget, path)["grip"]
        names.append(f"grip[{label}]")
    unknown = [n for n in names if n not in calls]
    if unknown:
        raise mssbcr.InvalidParameterError(
            f"--methods: unknown {', '.join(map(repr, unknown))}; choose from {', '.join(calls)}"
        )
    runs, limits = [], {}
    for name in dict.fromkeys(names):
        method, params = calls[name]
        params = dict(params)
        limits[name] = params.pop("time_limit", None)
        run = C.variant(name, method, params)
        if run.label == record_method(run.method, run.refine) and not run.params:
            run = C.MethodRun(run.method, run.refine)  # a plain method: no label needed
        runs.append(run)
    return runs, limits


def paths(out_dir: Path, out: str = "grip_table1") -> dict[str, Path]:
    """The files this script writes."""
    return {"csv": out_dir / f"{out}_records.csv", "md": out_dir / f"{out}.md"}


def _parser() -> argparse.ArgumentParser:
    """The command-line options."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--count-nt", type=int, default=50)
    ap.add_argument("--count-gt", type=int, default=10)
    ap.add_argument("--time-limit", type=float, default=1.0, help="seconds per instance for the timed methods")
    ap.add_argument("--checkpoint", default=None, help="GRIP checkpoint (default: the shipped weights)")
    ap.add_argument(
        "--methods",
        nargs="+",
        default=[",".join(METHODS)],
        help=f"comma-separated labels (default: {','.join(METHODS)})",
    )
    ap.add_argument(
        "--only-first-scales",
        nargs="*",
        default=["grip_best,insertion+refine,pyvrp"],
        help="comma-separated methods run only at <5,50> and <5,200> (the 1 s comparison)",
    )
    ap.add_argument("--scales", nargs="*", help="subset, comma-separated, e.g. 5x50,20x1000")
    ap.add_argument(
        "--extra-checkpoint",
        nargs="*",
        default=[],
        metavar="LABEL=PATH",
        help="more GRIP policies, each run as grip[LABEL] (greedy decoding) at every scale",
    )
    C.add_stem_options(ap, "grip_table1")
    return ap


def _scales(args: argparse.Namespace) -> list[tuple[str, tuple[int, int], int]]:
    """``(group, (M, N), count)`` of each scale to run: Table 1's, or the ``--scales`` subset of them."""
    scales = [("NT", s, args.count_nt) for s in NT] + [("GT", s, args.count_gt) for s in GT]
    if args.scales:
        wanted = C.parse_sizes(args.scales)
        scales = [x for x in scales if x[1] in wanted]
    return scales


def _run(
    args: argparse.Namespace,
    root: Path,
    runs: Sequence[C.MethodRun],
    limits: dict[str, float | None],
    instances: Sequence[C.InstanceFile],
    csv: Path,
) -> None:
    """Solve: ``--redo`` and the settings check first, then every method at every scale except those of
    ``--only-first-scales``, which run at :data:`FIRST_SCALES` only."""
    first = [r for r in runs if r.name in args.only_first_scales]
    every = [r for r in runs if r.name not in args.only_first_scales]
    first_instances = [f for f in instances if (f.num_agents, f.num_nodes) in FIRST_SCALES]
    C.run_labelled(csv, runs, limits, args, root, [(instances, every), (first_instances, first)])


def _markdown(
    rows: Sequence[dict],
    scales: Sequence[tuple[str, tuple[int, int], int]],
    methods: Sequence[str],
    command: str,
    time_limit: float,
) -> str:
    """The summary: the counts, command and settings, the tables of :func:`table`, then the errors."""
    counts = {g: c for g, _s, c in scales}
    head = (
        f"# GRIP on Table 1 scales ({counts.get('NT', 0)} NT / {counts.get('GT', 0)} GT instances per scale, "
        "seeds 0..n-1)\n\n"
        f"Command: `{command}`; shared 2-core CPU, 1 torch thread; "
        f"total solve time {sum(r['time_s'] for r in rows if r['time_s'] == r['time_s']):.0f} s.\n"
        f"grip_best = samples={BEST_SAMPLES}, augment, rescore=8, then solve(refine=True), "
        f"time_limit={time_limit} s.\n\n"
    )
    return (
        head
        + table(rows, [s for _g, s, _c in scales], methods)
        + "".join(line + "\n" for line in C.errors_section(rows))
    )


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    args.methods, args.only_first_scales = C.split_names(args.methods), C.split_names(args.only_first_scales)
    root = args.out_dir.resolve()
    C.quiet_instance_warnings()
    import torch

    torch.set_num_threads(1)
    extra = C.parse_extra(args.extra_checkpoint)
    runs, limits = method_runs(args.methods, args.time_limit, args.checkpoint, extra)
    scales = _scales(args)
    instances: list[C.InstanceFile] = []
    for _group, size, count in scales:
        instances += C.ensure_instances(root, "table1_instances", "uniform", [size], count)
    files = paths(root, args.out)
    _run(args, root, runs, limits, instances, files["csv"])
    rows = C.load_rows(files["csv"], instances)
    command = C.command_line("grip_table1", argv)
    text = _markdown(rows, scales, [r.name for r in runs], command, args.time_limit)
    files["md"].write_text(text)
    print(text)
    print(f"wrote {files['csv']} and {files['md']}")
    return 0


def greedy_grip(label: str) -> bool:
    """Whether ``label`` is GRIP with greedy decoding (``grip`` or ``grip[LABEL]``), the paper's GRIP row."""
    return label == "grip" or label.startswith("grip[")


def table(rows: Sequence[dict], scales: Sequence[tuple[int, int]], methods: Sequence[str]) -> str:
    """The means per scale and method (rows without an error) and the relative reward differences."""
    by: dict[tuple[tuple[int, int], str], list[dict]] = {}
    for r in rows:
        if not r["error"]:
            by.setdefault(((r["M"], r["N"]), r["method"]), []).append(r)
    lines = [
        "| ⟨M,N⟩ | n | method | R | RPCB | VLP | wall s/instance | paper GRIP R |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for M, N in scales:
        for m in methods:
            rs = by.get(((M, N), m))
            if not rs:
                continue
            R, rp, vl, t = (C.mean(r[k] for r in rs) for k in ("reward", "rpcb", "vlp", "time_s"))
            paper = PAPER_GRIP[(M, N)][0] if greedy_grip(m) else ""
            lines.append(f"| ⟨{M},{N}⟩ | {len(rs)} | {m} | {R:.3f} | {rp:.3f} | {vl:.3f} | {t:.3f} | {paper} |")
    lines += ["", "Relative reward difference (means over the same instances):", ""]
    lines += ["| ⟨M,N⟩ | method | vs insertion | vs pyvrp | vs paper GRIP R |", "|---|---|---|---|---|"]
    for size in scales:

        def mean(m: str, size: tuple[int, int] = size) -> float | None:
            rs = by.get((size, m))
            return C.mean(r["reward"] for r in rs) if rs else None

        def rel(x: float | None, y: float | None) -> str:
            return "" if x is None or y is None or y == 0 else f"{100 * (x / y - 1):+.2f}%"

        for m in methods:
            if not m.startswith("grip") or mean(m) is None:
                continue
            paper = PAPER_GRIP[size][0] if greedy_grip(m) else None
            lines.append(
                f"| {size[0]}x{size[1]} | {m} | {rel(mean(m), mean('insertion'))} | "
                f"{rel(mean(m), mean('pyvrp'))} | {rel(mean(m), paper)} |"
            )
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
