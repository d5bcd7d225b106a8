"""Two ``benchmarks.bnp`` runs of the same instances side by side in one CSV (issue 25): typically the ``bnp``
of an earlier commit, run from a worktree of it, and the current one.

Reads ``--base`` and ``--new`` (CSVs written by :mod:`benchmarks.bnp`), relabels their ``method`` column
(``--base-label``, ``--new-label``), and writes ``<out>.csv`` (both runs' rows, instances in the order of the base
run) and ``<out>.md``: the per-group summary of :func:`benchmarks.bnp.summarise`, the counts the issue's
targets name (proven, summed time, instances proven by one run and not the other) and, per instance, both
runs' status, time, reward and bound. Example::

    git worktree add /tmp/base 5ab5f25
    (cd /tmp/base && OMP_NUM_THREADS=1 python -m benchmarks.bnp --tag top4_base --sizes '' --top-sets 4 \\
        --methods bnp --time-limit 60 --out /tmp/runs)
    OMP_NUM_THREADS=1 python -m benchmarks.bnp --tag top4_v3 --sizes '' --top-sets 4 --methods bnp \\
        --time-limit 60 --out /tmp/runs
    python -m benchmarks.bnp_compare --base /tmp/runs/bnp_top4_base.csv --base-label bnp@5ab5f25 \\
        --new /tmp/runs/bnp_top4_v3.csv --new-label bnp --time-limit 60 --out benchmarks/results/bnp_v3_top4
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

from benchmarks import _common as C
from benchmarks.bnp import FIELDS, summarise
from mssbcr.top import read_top_best_known


def _read(path: Path, label: str) -> list[dict]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    for r in rows:
        r["method"] = label
    return rows


def _proven(r: dict | None) -> bool:
    return r is not None and str(r.get("proven")) == "True"


def _cell(r: dict | None) -> str:
    if r is None:
        return "- | - | -"
    mark = "**proven**" if _proven(r) else r.get("status", "")
    return f"{mark} | {float(r['time_s']):.1f} | {_num(r.get('reward'))} / {_num(r.get('bound'))}"


def _num(v) -> str:
    return "-" if v in ("", None) else f"{float(v):.8g}"


def compare(base: list[dict], new: list[dict], base_label: str, new_label: str, limit: float) -> str:
    """The markdown of the comparison (see the module docstring)."""
    b = {r["instance"]: r for r in base}
    n = {r["instance"]: r for r in new}
    names = [r["instance"] for r in base if r["instance"] in n]
    lines = [summarise(base + new, limit), "", f"on the {len(names)} instances both runs hold:", ""]
    for label, rows in ((base_label, b), (new_label, n)):
        proven = sum(_proven(rows[k]) for k in names)
        total = sum(float(rows[k]["time_s"]) for k in names)
        lines.append(f"- `{label}`: {proven} proven, summed time {total:.1f} s")
    gained = [k for k in names if _proven(n[k]) and not _proven(b[k])]
    lost = [k for k in names if _proven(b[k]) and not _proven(n[k])]
    lines.append(f"- proven by `{new_label}` only: {', '.join(gained) or 'none'}")
    lines.append(f"- proven by `{base_label}` only: {', '.join(lost) or 'none'}")
    known = read_top_best_known()
    reached = [k for k in names if k in known and _proven(n[k]) and float(n[k]["reward"]) == known[k].value]
    proofs = sum(_proven(n[k]) for k in names if k in known)
    if proofs:  # (TOP files only: the literature has no value for the generated instances)
        lines.append(
            f"- every `{new_label}` proof of a TOP file equals the literature's best-known value: "
            f"{'yes' if len(reached) == proofs else 'NO'}"
        )
    lines += [
        "",
        f"| instance | best known | `{base_label}` | s | reward / bound | `{new_label}` | s | reward / bound |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for k in names:
        bk = known.get(k)
        ref = "-" if bk is None else f"{bk.value:g}{'' if bk.proven else ' (unproven)'}"
        lines.append(f"| {k} | {ref} | {_cell(b.get(k))} | {_cell(n.get(k))} |")
    return "\n".join(lines) + "\n"


def report(new: list[dict], label: str, limit: float) -> str:
    """The markdown of one run alone (no ``--base``): its summary, proofs, summed time and the best-known
    values beside every instance."""
    known = read_top_best_known()
    proven = [r for r in new if _proven(r)]
    lines = [summarise(new, limit), "", f"on the {len(new)} instances of the run:", ""]
    lines.append(f"- `{label}`: {len(proven)} proven, summed time {sum(float(r['time_s']) for r in new):.1f} s")
    with_known = [r for r in proven if r["instance"] in known]
    if with_known:
        same = all(float(r["reward"]) == known[r["instance"]].value for r in with_known)
        lines.append(f"- every proof of a TOP file equals the literature's best-known value: {'yes' if same else 'NO'}")
    lines += ["", f"| instance | best known | `{label}` | s | reward / bound |", "| --- | --- | --- | --- | --- |"]
    for r in new:
        bk = known.get(r["instance"])
        ref = "-" if bk is None else f"{bk.value:g}{'' if bk.proven else ' (unproven)'}"
        lines.append(f"| {r['instance']} | {ref} | {_cell(r)} |")
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, help="the run to compare with (omitted: the --new run alone)")
    ap.add_argument("--base-label", default="bnp (before)")
    ap.add_argument("--new", type=Path, required=True)
    ap.add_argument("--new-label", default="bnp")
    ap.add_argument("--time-limit", type=float, default=60.0)
    ap.add_argument("--title", default="", help="a paragraph under the heading (what ran, when, beside what)")
    ap.add_argument("--out", type=Path, required=True, help="path without suffix: writes <out>.csv and <out>.md")
    args = ap.parse_args(argv)
    new = _read(args.new, args.new_label)
    base = [] if args.base is None else _read(args.base, args.base_label)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with open(args.out.with_suffix(".csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
        w.writeheader()
        w.writerows(base + new)
    if args.base is None:
        head = f"# `{args.new_label}`\n\n"
    else:
        head = f"# `{args.base_label}` and `{args.new_label}` side by side\n\n"
    given = list(sys.argv[1:] if argv is None else argv)
    if "--title" in given:  # the title is the paragraph below, not part of the command line shown
        at = given.index("--title")
        given[at : at + 2] = ["--title", "'...'"]
    head += f"command: `python -m benchmarks.bnp_compare {' '.join(given)}`\n\n"
    if args.title:
        head += args.title + "\n\n"
    if args.base is None:
        text = head + report(new, args.new_label, args.time_limit)
    else:
        text = head + compare(base, new, args.base_label, args.new_label, args.time_limit)
    args.out.with_suffix(".md").write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
