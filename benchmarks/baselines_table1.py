"""Table 1 of the GRIP paper for the baselines and reference heuristics of this toolkit.

For each scale ⟨M, N⟩ of the paper's Table 1 (normal testing ⟨5,50⟩ ⟨5,100⟩ ⟨7,70⟩ ⟨10,100⟩, generalisation
testing ⟨5,200⟩ ⟨5,300⟩ ⟨10,500⟩ ⟨20,1000⟩) and seeds ``0..count-1`` of :func:`mssbcr.generators.uniform`,
every method is solved through :func:`mssbcr.solve` (so every number comes from the checker and an
infeasible solution would stop the run). Instances are written once as ``mssbcr.instance.v1`` JSON into
``<out>/table1_instances/`` (shared with ``grip_table1.py`` and ``grip_ablation.py``), and each method solves
them through
:func:`mssbcr.batch.run_batch` (resumable: a rerun runs only the rows the CSV lacks and retries failed ones;
``--redo METHOD`` reruns a method). Written (``<tag>`` = ``table1`` by default):

- ``<out>/baselines_<tag>_records.csv``: one ``mssbcr`` results row per (instance, method)
  (:data:`mssbcr.result.RECORD_FIELDS`, readable with :func:`mssbcr.read_results`), with the settings that
  change a row's value (time limits) beside it in ``.settings.json``;
- ``<out>/baselines_<tag>.md``: mean R, RPCB, VLP and time per instance in Table 1's layout, beside the
  paper's EL / Greedy / GRIP rows, computed from the CSV rows of this run's instances.

Time limits: ``--time-limit auto`` (default) gives the anytime methods (``el``, ``ortools``, ``pyvrp``) 1 s
per 100 nodes (at least 0.1 s); a number gives them that many seconds. ``insertion``, ``greedy`` and
``refine`` run to completion (``el`` also stops at its own iteration budget, 100 mutations per candidate node
and agent). Methods that are not installed are skipped.

The committed ``baselines_table1_records.csv`` / ``baselines_table1.md`` are the reduced run below;
``baselines_fast_full.csv.gz`` / ``.md`` (``--tag fast_full``, see ``results/MANIFEST.md``) was written by the
earlier, non-resumable version of this script (its own CSV layout).

Reduced scale (what produced the committed table, on a shared 2-core machine)::

    OMP_NUM_THREADS=1 python -m benchmarks.baselines_table1 --count-nt 20 --count-gt 5

Full scale (the paper's 1000 instances per size; hours)::

    OMP_NUM_THREADS=1 python -m benchmarks.baselines_table1 --count-nt 1000 --count-gt 1000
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

NT = [(5, 50), (5, 100), (7, 70), (10, 100)]
GT = [(5, 200), (5, 300), (10, 500), (20, 1000)]
METHODS = ("insertion", "insertion+refine", "greedy", "el", "ortools", "pyvrp")

#: Table 1 of the GRIP paper: (R, RPCB, VLP) per method and scale (means over 1000 uniform instances).
PAPER = paper.table1()


def paths(out: Path, tag: str = "table1") -> dict[str, Path]:
    """The files this script writes under ``out``."""
    return {"csv": out / f"baselines_{tag}_records.csv", "md": out / f"baselines_{tag}.md"}


def select_scales(text: str | None) -> list[tuple[tuple[int, int], str]]:
    """Table 1's scales with their group (``NT``/``GT``), in Table 1's order; ``text`` (``"5x50,20x1000"``)
    keeps a subset. A size that is not one of Table 1's is an :class:`mssbcr.InvalidParameterError`."""
    scales = [(s, "NT") for s in NT] + [(s, "GT") for s in GT]
    if not text:
        return scales
    wanted = C.parse_sizes(text)
    unknown = [f"{m}x{n}" for m, n in wanted if (m, n) not in NT + GT]
    if unknown:
        raise mssbcr.InvalidParameterError(
            f"--scales: {', '.join(unknown)} not among Table 1's ({', '.join(f'{m}x{n}' for m, n in NT + GT)})"
        )
    return [(s, g) for s, g in scales if s in wanted]


def available(runs: Sequence[C.MethodRun], log=print) -> list[C.MethodRun]:
    """The runs whose methods (and ``refine``) are installed; the others are skipped with a message."""
    specs = mssbcr.registry.all_specs()
    out = []
    for r in runs:
        needed = [r.method] + (["refine"] if r.refine else [])
        if all(n in specs and specs[n].available for n in needed):
            out.append(r)
        else:
            log(f"skipping {r.name}: not installed")
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--count-nt", type=int, default=20, help="instances per normal-testing scale")
    ap.add_argument("--count-gt", type=int, default=5, help="instances per generalisation-testing scale")
    ap.add_argument("--count", type=int, default=None, help="the same count for every scale")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated, e.g. greedy,el")
    ap.add_argument(
        "--time-limit",
        default="auto",
        help="'auto' (anytime methods get 1 s per 100 nodes, at least 0.1 s), 'none', or seconds",
    )
    ap.add_argument("--scales", default=None, help="subset of scales, e.g. '5x50,20x1000'")
    ap.add_argument("--tag", default="table1", help="output files baselines_<tag>_records.csv / baselines_<tag>.md")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--out", type=Path, default=C.RESULTS, help=f"output folder (default: {C.RESULTS})")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    C.add_redo_option(ap)
    args = C.parse_args(ap, argv)
    runs = available(C.parse_methods(args.methods))
    scales = select_scales(args.scales)
    for r in runs:
        C.time_limit_for(r, 100, args.time_limit)  # a bad --time-limit fails before any work
    instances: list[C.InstanceFile] = []
    for group in ("NT", "GT"):
        count = args.count if args.count is not None else (args.count_nt if group == "NT" else args.count_gt)
        sizes = [s for s, g in scales if g == group]
        if sizes:
            instances += C.ensure_instances(args.out, "table1_instances", "uniform", sizes, count)
    files = paths(args.out, args.tag)
    redone = C.redo([files["csv"]], args.redo)
    C.check_settings(
        files["csv"],
        {
            **{f"time_limit[{r.name}]": args.time_limit for r in runs if r.anytime},
            **C.weights_settings(runs),
        },
        forget=redone,
    )
    rows = C.run_timed(instances, runs, files["csv"], args)
    md = markdown(rows, scales, [r.name for r in runs], C.command_line("baselines_table1", argv))
    return C.report(md, files["md"], files["csv"], files["md"])


def markdown(
    rows: Sequence[dict], scales: Sequence[tuple[tuple[int, int], str]], methods: Sequence[str], command: str
) -> str:
    """Table 1's layout (one table per group, one row per method, R / RPCB / VLP / time per scale) from the
    CSV rows (failed runs are left out of the means and listed at the end)."""
    ok = [r for r in rows if not r["error"]]
    lines = [
        "# Baselines on the GRIP paper's Table 1 scales",
        "",
        "Uniform instances (`mssbcr.generators.uniform`, seeds 0..count-1); every number re-measured by "
        "the checker, every solution feasible. `time` is the mean wall time per instance in seconds (one "
        "core of a shared machine). Paper rows (EL, Greedy, GRIP) are the means over 1000 instances "
        "reported in Table 1; ours are means over far fewer instances (see the counts), so differences of "
        "a few percent are noise.",
        "",
        f"Command: `{command}`",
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
                mine = [r for r in ok if (r["M"], r["N"]) == (m, n) and r["method"] == method]
                if not mine:
                    cells += ["", "", "", ""]
                    continue
                cells += [f"{C.mean(r[k] for r in mine):.3f}" for k in ("reward", "rpcb", "vlp", "time_s")]
            lines.append(f"| {method} | " + " | ".join(cells) + " |")
        counts = sorted({len({r["instance"] for r in rows if (r["M"], r["N"]) == s}) for s in sc})
        lines += ["", f"Instances per scale: {', '.join(str(c) for c in counts)}.", ""]
    return C.markdown(lines, rows)


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
