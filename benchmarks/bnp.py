"""Benchmark of the branch-and-price backend ``bnp`` (issue #13), side by side with ``milp`` and ``cpsat``.

Groups: ``uniform`` <M, N> instances (:func:`mssbcr.generators.uniform`, seeds ``0..count-1``) and the classic
TOP sets of Chao et al. (1996) (``instances/top/chao1996``). Every run goes through :func:`mssbcr.solve`, so
each value and bound is checked; the rows also keep bnp's statistics (root bound and gap, columns, nodes,
seconds in pricing and in the master LP).

Writes ``<out>/bnp_<tag>.csv`` one row per (group, instance, method), flushed as it goes; a rerun skips the
rows already there (resumable), and ``<out>/bnp_<tag>.md``, the summary.

Examples (one process at a time on a shared machine)::

    OMP_NUM_THREADS=1 python -m benchmarks.bnp --tag uniform --sizes 5x50 --count 10 --time-limit 60 \\
        --methods bnp,milp,cpsat --top-sets ""
    OMP_NUM_THREADS=1 python -m benchmarks.bnp --tag top --sizes "" --top-sets 1,2,3 --top-every 8 \\
        --time-limit 60 --methods bnp
    OMP_NUM_THREADS=1 python -m benchmarks.bnp --tag ng --sizes 5x50 --count 10 --top-sets "" --time-limit 60 \\
        --methods "bnp[ng_size=0],bnp"      # elementary pricing against the ng-route pricing, per instance

``--cutoff best-known`` runs ``bnp`` as the branch-cut-and-price anchor of TOP set 4 is run (VRPSolverDemos
``TOP/chao.batch``, ``-u``): on every TOP file whose best-known value is a proven optimum, with that optimum minus
one as its ``cutoff``, so that only solutions worth the optimum are searched for (the ``cutoff`` column)::

    OMP_NUM_THREADS=1 python -m benchmarks.bnp --tag top4_cutoff --sizes "" --top-sets 4 --time-limit 60 \
        --methods bnp --cutoff best-known

``--methods`` is the scripts' one method syntax (:func:`benchmarks._common.parse_methods`): registry names,
``+refine``, parameters in brackets (``bnp[ng_size=0;smoothing=0.3]``; the entry as written is the row's method).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import statistics
import sys
import time
from pathlib import Path

import mssbcr
from benchmarks import _common as C
from mssbcr import Status

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "benchmarks" / "results"
FIELDS = (
    "group",
    "instance",
    "method",
    "status",
    "reward",
    "bound",
    "gap",
    "time_s",
    "proven",
    "root_bound",
    "root_gap",
    "root_time",
    "columns",
    "nodes",
    "open_nodes",
    "time_pricing",
    "time_master",
    "time_mip",
    "exact_pricing_calls",
    "incomplete_pricing",
    "warm_start",
    "ng_reprice",
    "ng_cyclic_routes",
    "sr_cuts",
    "sr_rounds",
    "sr_relaxed",
    "node_enumerations",
    "node_enumerations_open",
    "node_enumeration_s",
    "cutoff",
    "error",
)


def instances(
    sizes: str, count: int, top_sets: str, top_every: int, seeds: str = ""
) -> list[tuple[str, mssbcr.Instance]]:
    out = []
    for m, n in C.parse_sizes(sizes, allow_none=True):
        for s in [int(x) for x in seeds.split(",")] if seeds.strip() else range(count):
            out.append((f"uniform_M{m}_N{n}", mssbcr.generators.uniform(m, n, seed=s)))
    sets = [int(x) for x in top_sets.split(",") if x.strip()]
    for f in C.top_files(sets, top_every):
        out.append((f"top_set{f.name.split('.')[0][1:]}", mssbcr.read_instance(f)))
    return out


def run_one(
    group: str,
    inst: mssbcr.Instance,
    label: str,
    limit: float,
    workers: int,
    method: str | None = None,
    params: dict | None = None,
    refine: bool = False,
) -> dict:
    """One solve of ``inst`` by ``method`` (default: ``label``) with ``params`` (and ``refine`` afterwards); its
    row, named ``label``."""
    method = label if method is None else method
    t0 = time.perf_counter()
    row: dict = {"group": group, "instance": inst.name, "method": label}
    extra = {"workers": workers} if mssbcr.registry.get(method).exact else {}  # heuristics take no workers
    try:
        res = mssbcr.solve(inst, method=method, time_limit=limit, refine=refine, **extra, **(params or {}))
    except mssbcr.MssbcrError as exc:  # recorded, not hidden
        row.update(error=str(exc), time_s=round(time.perf_counter() - t0, 3), proven=False)
        return row
    st = res.stats
    row.update(
        status=str(res.status),
        reward=res.reward,
        bound=res.bound,
        gap=res.gap,
        time_s=round(res.runtime, 3),
        proven=res.status is Status.OPTIMAL,
    )
    for k in FIELDS[9:-2]:
        v = st.get(k, "")
        row[k] = round(v, 4) if isinstance(v, float) else v
    if method != "bnp":
        row["root_bound"] = st.get("lp_bound", "")
    row["cutoff"] = (params or {}).get("cutoff", "")
    return row


def anchor_cutoffs() -> dict[str, float]:
    """``--cutoff best-known``: per TOP file whose best-known value is a proven optimum, that optimum minus one,
    the upper bound the branch-cut-and-price anchor is run with (VRPSolverDemos ``TOP/chao.batch``: ``-u`` =
    minus the optimal profit plus one), so only solutions worth the optimum are searched for."""
    from mssbcr.top import read_top_best_known

    return {name: bk.value - 1.0 for name, bk in read_top_best_known().items() if bk.proven}


def summarise(rows: list[dict], limit: float) -> str:
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["group"], r["method"]), []).append(r)

    def num(r, k):
        v = r.get(k, "")
        return None if v in ("", None) else float(v)

    lines = [
        f"time limit {limit:g} s per run; every value and bound checked by mssbcr.solve",
        "",
        "| group | method | n | proven | median time (s) | mean gap | max gap | mean root gap | "
        "median columns | median nodes | pricing s | master s |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for (g, m), rs in sorted(groups.items()):
        ok = [r for r in rs if not r.get("error")]
        gaps = [num(r, "gap") for r in ok if num(r, "gap") is not None]
        rgaps = [num(r, "root_gap") for r in ok if num(r, "root_gap") is not None]
        cols = [num(r, "columns") for r in ok if num(r, "columns") is not None]
        nodes = [num(r, "nodes") for r in ok if num(r, "nodes") is not None]
        tp = [num(r, "time_pricing") for r in ok if num(r, "time_pricing") is not None]
        tm = [num(r, "time_master") for r in ok if num(r, "time_master") is not None]

        def f(xs, fn, pct=False):
            if not xs:
                return "-"
            v = fn(xs)
            return f"{100 * v:.2f}%" if pct else f"{v:.1f}"

        proven = sum(str(r.get("proven")) == "True" for r in rs)
        lines.append(
            f"| {g} | {m} | {len(rs)} | {proven} | {f([float(r['time_s']) for r in rs], statistics.median)} "
            f"| {f(gaps, statistics.mean, True)} | {f(gaps, max, True)} | {f(rgaps, statistics.mean, True)} "
            f"| {f(cols, statistics.median)} | {f(nodes, statistics.median)} | {f(tp, sum)} | "
            f"{f(tm, sum)} |"
        )
    errs = [r for r in rows if r.get("error")]
    if errs:
        lines += ["", "errors:"] + [f"- {r['instance']} {r['method']}: {r['error']}" for r in errs]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tag", default="run")
    ap.add_argument("--sizes", default="5x50", help="uniform sizes MxN, comma separated ('' for none)")
    ap.add_argument("--count", type=int, default=5)
    ap.add_argument("--seeds", default="", help="only these uniform seeds, e.g. 6,9 (instead of 0..count-1)")
    ap.add_argument("--top-sets", default="", help="TOP sets, e.g. 1,2,3 ('' for none)")
    ap.add_argument("--top-every", type=int, default=1, help="every k-th TOP file in sorted order")
    ap.add_argument("--top-files", default="", help="only these TOP files, e.g. p3.2.r,p1.2.q (with --top-sets)")
    ap.add_argument("--methods", default="bnp", help="comma separated; parameters in brackets: bnp[ng_size=0]")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--out", type=Path, default=OUT)
    ap.add_argument(
        "--cutoff",
        default="",
        choices=("", "best-known"),
        help="best-known: bnp on a TOP file with a proven optimum gets cutoff = that optimum - 1 (the anchor's -u)",
    )
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / f"bnp_{args.tag}.csv"
    done: set[tuple[str, str]] = set()
    rows: list[dict] = []
    if path.exists():
        with open(path, newline="") as fh:
            reader = csv.DictReader(fh)
            for r in reader:
                rows.append(r)
                done.add((r["instance"], r["method"]))
            header = tuple(reader.fieldnames or ())
        if header != FIELDS:  # a run of an older release: its rows again under today's columns (new ones empty)
            with open(path, "w", newline="") as fh:
                w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore", restval="")
                w.writeheader()
                w.writerows(rows)
    methods = C.parse_methods(args.methods)
    cutoffs = anchor_cutoffs() if args.cutoff else {}
    todo = instances(args.sizes, args.count, args.top_sets, args.top_every, args.seeds)
    if args.top_files:
        keep = {f.strip() for f in args.top_files.split(",")}
        todo = [(g, i) for g, i in todo if not g.startswith("top_") or i.name in keep]
    new = not path.exists()
    with open(path, "a", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        if new:
            w.writeheader()
        for group, inst in todo:
            for run in methods:
                if (inst.name, run.name) in done:
                    continue
                params = dict(run.params or {})
                if group.startswith("top_") and inst.name in cutoffs and run.method.startswith("bnp"):
                    params["cutoff"] = cutoffs[inst.name]
                row = run_one(group, inst, run.name, args.time_limit, args.workers, run.method, params, run.refine)
                w.writerow(row)
                fh.flush()
                rows.append({k: ("" if row.get(k) is None else str(row.get(k, ""))) for k in FIELDS})
                print(
                    json.dumps(
                        {
                            k: row.get(k)
                            for k in ("instance", "method", "status", "reward", "bound", "time_s", "root_gap", "nodes")
                        },
                        default=str,
                    ),
                    flush=True,
                )
    md = args.out / f"bnp_{args.tag}.md"
    md.write_text(
        f"# bnp benchmark `{args.tag}`\n\ncommand: `OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', '')} "
        f"python -m benchmarks.bnp {' '.join(sys.argv[1:] if argv is None else argv)}`\n\n"
        + summarise(rows, args.time_limit)
    )
    print(md.read_text())
    return 0


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
