"""Benchmark of the exact backends: proven-optimal counts and solve times (not a unit test).

Groups: ``uniform`` <M, N> instances (seeds ``0..count-1``) and the classic TOP sets 1–3 of Chao et al. (1996)
(start != end). Every run goes through :func:`mssbcr.solve`, so each reported value is the checker's.

Writes ``<out>/exact[_<tag>]_uniform.csv`` and ``<out>/exact[_<tag>]_top.csv`` (one
:meth:`mssbcr.Result.to_record` row per run plus ``group``, ``proven`` and ``cpu_note``) and
``<out>/exact[_<tag>]_summary.md``.

Full scale (as the issue asks; hours on 2 cores)::

    OMP_NUM_THREADS=1 python benchmarks/exact.py --backends cpsat,milp --count 20 --time-limit 60 \\
        --sizes 2x10,3x15,3x20,5x25 --top-sets 1,2,3

Reduced scale (a shared machine)::

    OMP_NUM_THREADS=1 python benchmarks/exact.py --count 5 --time-limit 30 --top-every 5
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
from mssbcr import Status

ROOT = Path(__file__).resolve().parent.parent
#: the Chao et al. (1996) TOP files shipped with the repository (``--top-dir`` reads another copy)
TOP_DIR = ROOT / "instances" / "top" / "chao1996"
#: the issue's targets: (group prefix, seconds)
TARGETS = {"uniform_M3_N20": 10.0, "uniform_M5_N25": 60.0, "top": 60.0}


def _sizes(text: str) -> list[tuple[int, int]]:
    out = []
    for part in text.split(","):
        m, _, n = part.strip().partition("x")
        if not (m.isdigit() and n.isdigit()):
            raise SystemExit(f"--sizes: expected MxN items like 3x20, got {part!r}")
        out.append((int(m), int(n)))
    return out


def top_files(sets: list[int], every: int, folder: Path = TOP_DIR) -> list[Path]:
    """Chao TOP files of the given sets in ``folder`` (every ``every``-th in sorted order)."""
    return sorted(p for s in sets for p in folder.glob(f"p{s}.*.txt"))[::every]


def run_one(inst: mssbcr.Instance, backend: str, time_limit: float, workers: int, group: str,
            params: dict | None = None) -> dict:
    t0 = time.perf_counter()
    try:
        res = mssbcr.solve(inst, method=backend, time_limit=time_limit, workers=workers, **(params or {}))
    except mssbcr.MssbcrError as exc:  # recorded, not hidden: the row says what failed
        return {"instance": inst.name, "method": backend, "group": group, "error": str(exc),
                "time_s": round(time.perf_counter() - t0, 3), "proven": False}
    rec = res.to_record()
    rec["group"] = group
    rec["proven"] = res.status is Status.OPTIMAL
    rec["warm_start"] = res.stats.get("warm_start", "")
    rec["lp_bound"] = res.stats.get("lp_bound", "")
    return rec


def summarise(rows: list[dict], time_limit: float) -> str:
    groups: dict[tuple[str, str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["group"], r["method"]), []).append(r)
    lines = [
        "| group | backend | n | proven | proven within target | median time (s) | max time (s) | "
        "mean gap (%) |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (group, method), rs in sorted(groups.items()):
        times = [float(r["time_s"]) for r in rs]
        proven = [r for r in rs if r.get("proven")]
        target = next((v for k, v in TARGETS.items() if group.startswith(k)), None)
        within = "" if target is None else f"{sum(float(r['time_s']) <= target for r in proven)} (<= {target:g} s)"
        gaps = [float(r["gap"]) for r in rs if r.get("gap") not in ("", None)]
        lines.append(
            f"| {group} | {method} | {len(rs)} | {len(proven)} | {within} | {statistics.median(times):.2f} | "
            f"{max(times):.2f} | {100 * statistics.mean(gaps) if gaps else float('nan'):.2f} |"
        )
    return "\n".join(lines)


def write_csv(path: Path, rows: list[dict]) -> None:
    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--backends", default="cpsat,milp")
    ap.add_argument("--sizes", default="2x10,3x15,3x20,5x25", help="uniform <M,N> sizes, e.g. 3x20,5x25")
    ap.add_argument("--count", type=int, default=20, help="uniform instances per size (seeds 0..count-1)")
    ap.add_argument("--top-sets", default="1,2,3", help="Chao TOP sets ('' for none)")
    ap.add_argument("--top-every", type=int, default=1, help="take every k-th TOP file (1 = all 147)")
    ap.add_argument("--top-dir", type=Path, default=TOP_DIR,
                    help="folder of the Chao TOP files p<set>.*.txt (default: the repository's copy)")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--out", type=Path, default=ROOT / "benchmarks" / "results")
    ap.add_argument("--note", default="", help="free text stored with every row (e.g. 'CPU shared with 6 jobs')")
    ap.add_argument("--params", default="{}", help='JSON backend parameters, e.g. \'{"root_cuts": false}\'')
    ap.add_argument("--tag", default="", help="file name tag: exact_<tag>_uniform.csv, ... (default none)")
    args = ap.parse_args(argv)
    backends = [b for b in args.backends.split(",") if b]
    params = json.loads(args.params)
    stem = f"exact_{args.tag}_" if args.tag else "exact_"
    args.out.mkdir(parents=True, exist_ok=True)
    note = args.note or f"{os.cpu_count()} CPUs seen, load average {os.getloadavg()[0]:.1f} at start"

    uni_rows: list[dict] = []
    for m, n in _sizes(args.sizes) if args.sizes else []:
        for seed in range(args.count):
            inst = mssbcr.generators.uniform(m, n, seed=seed)
            for b in backends:
                rec = run_one(inst, b, args.time_limit, args.workers, f"uniform_M{m}_N{n}", params)
                rec["cpu_note"] = note
                uni_rows.append(rec)
                write_csv(args.out / f"{stem}uniform.csv", uni_rows)  # after every run: partial results survive
                print(f"{rec['group']} {inst.name} {b}: {rec.get('status', 'error')} {rec['time_s']} s", flush=True)
    top_rows: list[dict] = []
    sets = [int(s) for s in args.top_sets.split(",") if s.strip()]
    files = top_files(sets, args.top_every, args.top_dir) if sets else []
    if sets and not files:
        print(f"no TOP files found in {args.top_dir}", file=sys.stderr)
    for f in files:
        inst = mssbcr.read_instance(f)
        for b in backends:
            rec = run_one(inst, b, args.time_limit, args.workers, f"top_set{f.name.split('.')[0][1:]}", params)
            rec["cpu_note"] = note
            top_rows.append(rec)
            write_csv(args.out / f"{stem}top.csv", top_rows)
            print(f"{rec['group']} {inst.name} {b}: {rec.get('status', 'error')} {rec['time_s']} s", flush=True)
    cmd = "python benchmarks/exact.py " + " ".join(argv if argv is not None else sys.argv[1:])
    md = [
        "# Exact backends: proven optima and times",
        "",
        f"Command: `{cmd.strip()}`  ",
        f"Time limit {args.time_limit:g} s per run, {args.workers} workers, parameters {params}; {note}.",
        "",
        summarise(uni_rows + top_rows, args.time_limit),
        "",
    ]
    (args.out / f"{stem}summary.md").write_text("\n".join(md), encoding="utf-8")
    print("\n".join(md))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
