"""Benchmark of the exact backends: proven-optimal counts and solve times (not a unit test).

Groups: ``uniform`` <M, N> instances (generator seeds ``0..count-1``, written once into
``<out>/exact_instances/``) and the classic TOP sets 1–3 of Chao et al. (1996) (start != end; ``--top-dir``,
default the repository's copy). Every run goes through :func:`mssbcr.batch.run_batch` (so through
:func:`mssbcr.solve`: each reported value is the checker's), with the backend parameters ``--params`` plus
``workers``; reruns skip the rows already there (``--redo`` reruns a backend's).

Writes ``<out>/exact[_<tag>]_uniform.csv`` and ``<out>/exact[_<tag>]_top.csv`` (results CSVs, one row per run:
:data:`mssbcr.csvio.FIELDS`; the ``instance`` column is the file's path relative to ``<out>`` or to
``--top-dir``) and ``<out>/exact[_<tag>]_summary.md`` (per group and backend: the runs of this command's time
limit and parameters; a run is *proven* when its status is ``optimal``).

Full scale (as the issue asks; hours on 2 cores)::

    OMP_NUM_THREADS=1 python -m benchmarks.exact --backends cpsat,milp --count 20 --time-limit 60 \\
        --sizes 2x10,3x15,3x20,5x25 --top-sets 1,2,3

Reduced scale (a shared machine)::

    OMP_NUM_THREADS=1 python -m benchmarks.exact --count 5 --time-limit 30 --top-every 5
"""

from __future__ import annotations

import argparse
import json
import math
import os
import statistics
import sys
from pathlib import Path

import mssbcr
from benchmarks import _common as C
from mssbcr.csvio import params_text, time_limit_text

ROOT = Path(__file__).resolve().parent.parent
#: the issue's targets: (group prefix, seconds)
TARGETS = {"uniform_M3_N20": 10.0, "uniform_M5_N25": 60.0, "top": 60.0}


def top_instances(files: list[Path], folder: Path) -> list[C.InstanceFile]:
    """The TOP ``files`` as batch instances keyed by their path relative to ``folder`` (kind ``top_set<k>``)."""
    out = []
    for f in files:
        inst = mssbcr.read_instance(f)
        kind = f"top_set{f.name.split('.')[0][1:]}"
        out.append(C.InstanceFile(f.relative_to(folder).as_posix(), f, kind, inst.num_agents, inst.num_nodes, 0))
    return out


def group(f: C.InstanceFile) -> str:
    """``uniform_M<m>_N<n>`` or ``top_set<k>``: the rows the summary puts together."""
    return f"uniform_M{f.num_agents}_N{f.num_nodes}" if f.kind == "uniform" else f.kind


def rows_of(
    csv_path: Path, instances: list[C.InstanceFile], backends: list[str], time_limit: float, params: dict
) -> list[dict]:
    """This command's rows of ``csv_path`` (its instances, backends, time limit and parameters), each with its
    ``group`` and ``proven`` (status ``optimal``, no error)."""
    by_key = {f.path: f for f in instances}
    tl, pt = time_limit_text(time_limit), params_text(params)
    out = []
    for r in C.load_rows(csv_path, instances):
        if r["method"] in backends and r["time_limit"] == tl and r["params"] == pt:
            r["group"] = group(by_key[r["instance"]])
            r["proven"] = r["status"] == "optimal" and not r["error"]
            out.append(r)
    return out


def summarise(rows: list[dict], time_limit: float) -> str:
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["group"], r["method"]), []).append(r)
    lines = [
        "| group | backend | n | proven | proven within target | median time (s) | max time (s) | mean gap (%) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (grp, method), rs in sorted(groups.items()):
        times = [float(r["time_s"]) for r in rs]
        proven = [r for r in rs if r.get("proven")]
        target = next((v for k, v in TARGETS.items() if grp.startswith(k)), None)
        within = "" if target is None else f"{sum(float(r['time_s']) <= target for r in proven)} (<= {target:g} s)"
        gaps = [float(r["gap"]) for r in rs if isinstance(r.get("gap"), float) and math.isfinite(r["gap"])]
        lines.append(
            f"| {grp} | {method} | {len(rs)} | {len(proven)} | {within} | {statistics.median(times):.2f} | "
            f"{max(times):.2f} | {100 * statistics.mean(gaps) if gaps else float('nan'):.2f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", default="cpsat,milp")
    ap.add_argument("--sizes", default="2x10,3x15,3x20,5x25", help="uniform <M,N> sizes, e.g. 3x20,5x25")
    ap.add_argument("--count", type=int, default=20, help="uniform instances per size (seeds 0..count-1)")
    ap.add_argument("--top-sets", default="1,2,3", help="Chao TOP sets ('' for none)")
    ap.add_argument("--top-every", type=int, default=1, help="take every k-th TOP file (1 = all 147)")
    ap.add_argument(
        "--top-dir",
        type=Path,
        default=C.TOP_DIR,
        help="folder of the Chao TOP files p<set>.*.txt (default: the repository's copy)",
    )
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--note", default="", help="free text for the summary (e.g. 'CPU shared with 6 jobs')")
    ap.add_argument("--params", default="{}", help="JSON backend parameters, e.g. '{\"root_cuts\": false}'")
    ap.add_argument("--tag", default="", help="file name tag: exact_<tag>_uniform.csv, ... (default none)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    C.add_redo_option(ap)
    args = C.parse_args(ap, argv)
    runs = C.parse_methods(args.backends)
    backends = [r.name for r in runs]
    params = {**json.loads(args.params), "workers": args.workers}
    runs = [C.MethodRun(r.method, r.refine, params=params) for r in runs]
    stem = f"exact_{args.tag}_" if args.tag else "exact_"
    csvs = {"uniform": args.out / f"{stem}uniform.csv", "top": args.out / f"{stem}top.csv"}
    note = args.note or f"{os.cpu_count()} CPUs seen, load average {os.getloadavg()[0]:.1f} at start"

    sets = [int(s) for s in args.top_sets.split(",") if s.strip()]
    top_dir = args.top_dir.resolve()
    top = top_instances(C.top_files(sets, args.top_every, top_dir), top_dir) if sets else []
    if sets and not top:
        print(f"no TOP files found in {args.top_dir}", file=sys.stderr)
    sizes = C.parse_sizes(args.sizes) if args.sizes.strip() and args.count > 0 else []
    uniform = C.ensure_instances(args.out, "exact_instances", "uniform", sizes, args.count) if sizes else []
    rows = []
    for part, instances, root in (("uniform", uniform, args.out), ("top", top, top_dir)):
        if not instances:
            continue
        C.redo([csvs[part]], args.redo)
        C.run_methods(
            instances, runs, csvs[part], root=root, progress=not args.no_progress, limit=lambda r, n: args.time_limit
        )
        rows += rows_of(csvs[part], instances, backends, args.time_limit, params)
    md = [
        "# Exact backends: proven optima and times",
        "",
        f"Command: `{C.command_line('exact', argv)}`  ",
        f"Time limit {args.time_limit:g} s per run, {args.workers} workers, parameters {params}; {note}.",
        "",
        summarise(rows, args.time_limit),
        "",
    ]
    path = args.out / f"{stem}summary.md"
    return C.report(C.markdown(md, rows), path, *(p for p in csvs.values() if p.exists()), path)


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
