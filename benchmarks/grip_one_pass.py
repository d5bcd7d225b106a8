"""GRIP in one pass (greedy decoding, stages I-IV, no search) against ``insertion``: the targets of GRIP v2.

Every method solves the same instances through :func:`mssbcr.solve` in one run (every number comes from the
checker); one CSV row per (part, instance, method), resumable (a rerun solves only the rows the CSV lacks;
``--redo LABEL,...`` drops those methods' rows first: ``insertion``, ``optimum`` or a ``--grip`` label). Parts:

- ``table1``: :func:`mssbcr.generators.uniform` at Table 1's sizes, seeds ``0..count-1`` (``--count-nt``
  for N <= 100, ``--count-gt`` above), or from ``--seed-offset`` on (instances no benchmark reports, for
  choosing settings: ``grip_settings_sweep.md`` is ``--parts table1 --seed-offset 7000 --count-nt 100
  --count-gt 25`` with one ``--grip`` label per setting);
- ``open``: start != end, ⟨4,40⟩: a ``uniform`` instance whose agents each end at a second uniform point of
  their own (drawn after the instance from ``default_rng([seed, 1])``);
- ``cities``: the Table 2 city instances in ``--cities-dir`` (default: Table 2's 5 per city and size, seeds
  0..4, generated once into ``benchmarks/results/table2_instances/``), no retraining;
- ``chao``: the 387 Chao TOP files (``instances/top/chao1996``), ratio to the best-known values
  (``instances/top/best_known.csv``; instances whose best-known value is 0 are skipped in the ratio);
- ``small``: ``uniform`` at ⟨2,10⟩ ⟨3,15⟩ ⟨4,20⟩ ⟨5,25⟩ (``--count-small`` each, seeds from 500), gap to the
  optimum proven by ``--exact-method`` (default ``bnp``; row ``optimum``; an instance without a proof within
  ``--exact-limit`` is left out of the gap and counted).

Methods: ``insertion`` and, per ``--grip LABEL:K=V,K=V`` (``method="grip"`` parameters, values parsed as
``mssbcr solve --param`` does; ``LABEL`` alone = the defaults), ``grip[LABEL]``: greedy decoding,
``time_limit=None`` (deterministic), torch on one thread. The default compares ``faithful:faithful=true``
(the paper's model and pipeline) with ``v2`` (the default, GRIP v2), and separates the two changes:
``v2-policy:reoptimize=false,pruning=intended,polish=0,exchange=false,empty_start=false`` (the new policy in
the paper's pipeline) and ``faithful-policy:checkpoint=shipped:grip_faithful`` (the paper's policy in the new
pipeline). What is not learned is measured on its own: ``v2-no-empty:empty_start=false`` is the policy's
candidate alone (no second rollout from empty tours), ``v2-no-exchange:exchange=false,empty_start=false`` that
without Stage V (the exchanges), and ``v2-no-policy:stages=s3s4,base_assignment=none`` the v2 pipeline with no
policy at all (Stage IV from empty tours, then Stage V). ``v2-previous:pruning=intended,polish=0,rounds=12,
unassigned_bias=0,exchange=false,empty_start=false`` is the release before those (before ratio pruning, polished
tours, size-dependent rounds, the unassigned bias, Stage V and the empty start).

Summary (``<out>.md``): per part and size the ratio of mean rewards to ``insertion`` (what the targets
say), the mean of the per-instance ratios, and the mean seconds per instance of each method.

    OMP_NUM_THREADS=1 python -m benchmarks.grip_one_pass --count-nt 1000 --count-gt 50

The committed ``benchmarks/results/grip_one_pass.csv.gz`` is that run's CSV with two more labels,
``v2-imitation:checkpoint=shipped:grip_v2_imitation`` and the same with ``reoptimize=false`` (the supervised
GRIP v2 before its REINFORCE fine-tune; the command is in the ``.md``), compressed (``--summary-only`` reads it
as it is); ``grip_one_pass_cities100.*`` is ``--parts cities --cities-dir DIR --grip faithful:faithful=true v2
v2-imitation:checkpoint=shipped:grip_v2_imitation`` on 100 instances per city and size (``DIR`` written by
``python -m benchmarks.table2_cities --count 100``'s instance step, seeds 0..99). The settings sweeps'
``grip_settings_sweep*.csv.gz`` and ``grip_one_pass_cities100.csv.gz`` are compressed the same way.
"""

from __future__ import annotations

import argparse
import csv
import gzip
import os
import sys
import time
from collections import defaultdict
from collections.abc import Iterator, Sequence
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import mssbcr
from benchmarks import _common as C
from benchmarks import table2_cities as T
from mssbcr._atomic import atomic_writer
from mssbcr.cli import parse_params
from mssbcr.generators import uniform
from mssbcr.top import read_top_best_known
from solvers.grip.imitation import with_own_ends

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
NT = [(5, 50), (5, 100), (7, 70), (10, 100)]
GT = [(5, 200), (5, 300), (10, 500), (20, 1000)]
SMALL = [(2, 10), (3, 15), (4, 20), (5, 25)]
PARTS = ("table1", "open", "cities", "chao", "small")
FIELDS = ["part", "group", "instance", "M", "N", "method", "reward", "time_s", "status", "feasible"]


def open_instance(M: int, N: int, seed: int) -> mssbcr.Instance:
    """``uniform(M, N, seed)`` with agent ``j`` ending at its own extra uniform point (start != end)."""
    ends = np.random.default_rng([seed, 1]).random((M, 2))
    return with_own_ends(uniform(M, N, seed), ends, f"open_M{M}_N{N}_s{seed}")


def city_files(folder: str | None) -> list[Path]:
    """The ``cities`` part's instance files: ``folder``'s ``*/*.json``, or, for ``None``, the Table 2 set (5 per
    city and size, seeds 0..4), generated once into ``benchmarks/results/table2_instances/`` as
    ``python -m benchmarks.table2_cities`` writes it."""
    if folder is None:
        for city in T.CITIES:
            C.ensure_instances(RESULTS, f"table2_instances/{city}", city, T.SIZES, 5)
        folder = str(RESULTS / "table2_instances")
    return sorted(Path(folder).glob("*/*.json"))


def instances(part: str, a: argparse.Namespace) -> Iterator[tuple[str, mssbcr.Instance]]:
    """``(group, instance)`` of one part, lazily."""
    if part == "table1":
        for M, N in NT + GT:
            for s in range(a.count_nt if N <= 100 else a.count_gt):
                yield f"<{M},{N}>", uniform(M, N, a.seed_offset + s)
    elif part == "open":
        for s in range(a.count_open):
            yield "<4,40>", open_instance(4, 40, s)
    elif part == "cities":
        for path in city_files(a.cities_dir):
            inst = mssbcr.read_instance(path)
            yield f"{path.parent.name} <{inst.num_agents},{inst.num_nodes}>", inst
    elif part == "chao":
        for path in sorted((ROOT / "instances" / "top" / "chao1996").glob("*.txt")):
            yield f"set {path.name[1]}", mssbcr.read_instance(path)
    elif part == "small":
        for M, N in SMALL:
            for s in range(500, 500 + a.count_small):
                yield f"<{M},{N}>", uniform(M, N, s)


def _done(path: Path, redo: set[str]) -> set[tuple[str, str, str]]:
    if not path.is_file():
        return set()
    with path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    redo = redo | {f"grip[{x}]" for x in redo}  # a --grip LABEL names the method grip[LABEL]
    keep = [r for r in rows if r["method"] not in redo]
    if len(keep) != len(rows):  # --redo: the file rewritten atomically (a kill leaves it as it was)
        with atomic_writer(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=FIELDS)
            w.writeheader()
            w.writerows(keep)
    return {(r["part"], r["instance"], r["method"]) for r in keep}


def measure(a: argparse.Namespace, path: Path, grips: dict[str, dict]) -> None:
    done = _done(path, set(a.redo))
    new = not path.is_file()
    with path.open("a", newline="") as f:
        w = csv.DictWriter(f, fieldnames=FIELDS)
        if new:
            w.writeheader()
        for part in a.parts:
            for group, inst in instances(part, a):
                todo = [("insertion", "insertion", {})]
                todo += [(f"grip[{lab}]", "grip", {**kw, "threads": 1}) for lab, kw in grips.items()]
                if part == "small":
                    todo.append(("optimum", a.exact_method, {}))
                for label, method, params in todo:
                    if (part, inst.name, label) in done:
                        continue
                    limit = a.exact_limit if label == "optimum" else None
                    t = time.perf_counter()
                    r = mssbcr.solve(inst, method, time_limit=limit, seed=0, **params)
                    w.writerow(
                        {
                            "part": part,
                            "group": group,
                            "instance": inst.name,
                            "M": inst.num_agents,
                            "N": inst.num_nodes,
                            "method": label,
                            "reward": r.reward,
                            "time_s": round(time.perf_counter() - t, 6),
                            "status": r.status.value,
                            "feasible": r.feasible,
                        }
                    )
                    f.flush()


def _table(rows: list[dict], labels: list[str], ref: str, title: str) -> list[str]:
    """Per group: mean R of each method, ratio of means and mean ratio to ``ref``, mean time."""
    by: dict[str, dict[str, dict[str, dict]]] = defaultdict(lambda: defaultdict(dict))
    for r in rows:
        by[r["group"]][r["instance"]][r["method"]] = r
    out = [
        f"### {title}",
        "",
        "| group | n | "
        + " | ".join(labels)
        + " | "
        + " | ".join(f"{lab} / {ref}" for lab in labels if lab != ref)
        + " | time per instance (s) |",
        "|---" * (3 + len(labels) + len(labels) - 1) + "|",
    ]
    for group in by:
        full = [g for g in by[group].values() if all(lab in g for lab in labels)]
        if not full:
            continue
        mean = {lab: float(np.mean([float(g[lab]["reward"]) for g in full])) for lab in labels}
        cells = [f"{mean[lab]:.3f}" for lab in labels]
        for lab in labels:
            if lab == ref:
                continue
            per = [float(g[lab]["reward"]) / float(g[ref]["reward"]) for g in full if float(g[ref]["reward"]) > 0]
            ratio = mean[lab] / mean[ref] if mean[ref] > 0 else float("nan")
            cells.append(f"**{ratio:.4f}** ({np.mean(per):.4f})")
        times = ", ".join(f"{lab} {np.mean([float(g[lab]['time_s']) for g in full]):.3f}" for lab in labels)
        out.append(f"| {group} | {len(full)} | " + " | ".join(cells) + f" | {times} |")
    return [*out, ""]


def summarise(path: Path, md: Path, command: str) -> str:
    gz = path.with_name(path.name + ".gz")
    if not path.is_file() and gz.is_file():  # the committed results are compressed
        with gzip.open(gz, "rt", newline="") as f:
            rows = list(csv.DictReader(f))
    else:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f))
    labels = sorted({r["method"] for r in rows if r["method"] != "optimum"}, key=lambda s: (s != "insertion", s))
    grips = [lab for lab in labels if lab != "insertion"]
    lines = [
        "# GRIP one pass against `insertion`",
        "",
        f"Command: `{command}`",
        "",
        "Ratio of mean rewards to `insertion` in bold (the targets' measure: >= 1.05), the mean of the "
        "per-instance ratios in parentheses. One pass = greedy decoding + stages III-V (with the default "
        "empty start), no time limit.",
        "",
    ]
    for part in PARTS:
        part_rows = [r for r in rows if r["part"] == part and r["method"] != "optimum"]
        if not part_rows:
            continue
        lines += _table(part_rows, labels, "insertion", part)
        if part == "chao":
            best = read_top_best_known()
            lines += ["Mean ratio to the best-known value (Chao instances with best-known > 0; target >= 0.95):", ""]
            for lab in labels:
                rat = [
                    float(r["reward"]) / best[r["instance"]].value
                    for r in part_rows
                    if r["method"] == lab and r["instance"] in best and best[r["instance"]].value > 0
                ]
                lines.append(f"- {lab}: {np.mean(rat):.4f} over {len(rat)} instances")
            lines.append("")
        if part == "small":
            opt = {r["instance"]: r for r in rows if r["part"] == "small" and r["method"] == "optimum"}
            lines += [
                "Mean gap to the proven optimum (target <= 2 %):",
                "",
                "| group | proven | " + " | ".join(labels) + " |",
                "|---" * (2 + len(labels)) + "|",
            ]
            for group in dict.fromkeys(r["group"] for r in part_rows):
                proven = {k: o for k, o in opt.items() if o["group"] == group and o["status"] == "optimal"}
                cells = []
                for lab in labels:
                    gaps = [
                        (float(proven[r["instance"]]["reward"]) - float(r["reward"]))
                        / float(proven[r["instance"]]["reward"])
                        for r in part_rows
                        if r["method"] == lab and r["instance"] in proven and float(proven[r["instance"]]["reward"]) > 0
                    ]
                    cells.append(f"{100 * np.mean(gaps):.2f} %" if gaps else "-")
                n_all = sum(1 for o in opt.values() if o["group"] == group)
                lines.append(f"| {group} | {len(proven)}/{n_all} | " + " | ".join(cells) + " |")
            lines.append("")
    bad = [r for r in rows if r["feasible"] != "True"]
    lines.append(f"Infeasible rows: {len(bad)} (methods compared: {', '.join(grips)} against insertion).")
    text = "\n".join(lines) + "\n"
    md.write_text(text)
    return text


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--parts", nargs="+", choices=PARTS, default=list(PARTS))
    ap.add_argument("--count-nt", type=int, default=1000)
    ap.add_argument("--count-gt", type=int, default=50)
    ap.add_argument("--count-open", type=int, default=200)
    ap.add_argument("--count-small", type=int, default=25)
    ap.add_argument("--seed-offset", type=int, default=0, help="table1 seeds start here")
    ap.add_argument("--exact-limit", type=float, default=60.0)
    ap.add_argument("--exact-method", default="bnp")
    ap.add_argument(
        "--cities-dir", default=None, help="folder of <city>/*.json instances (default: Table 2's, 5 per city and size)"
    )
    ap.add_argument(
        "--grip",
        nargs="+",
        default=[
            "faithful:faithful=true",
            "v2",
            "v2-policy:reoptimize=false,pruning=intended,polish=0,exchange=false,empty_start=false",
            "faithful-policy:checkpoint=shipped:grip_faithful",
            "v2-no-empty:empty_start=false",
            "v2-no-exchange:exchange=false,empty_start=false",
            "v2-no-policy:stages=s3s4,base_assignment=none",
            "v2-previous:pruning=intended,polish=0,rounds=12,unassigned_bias=0,exchange=false,empty_start=false",
        ],
        metavar="LABEL:K=V,K=V",
    )
    ap.add_argument("--redo", type=lambda s: [x for x in s.split(",") if x], default=[])
    ap.add_argument("--out", default=str(RESULTS / "grip_one_pass"), help="output stem (.csv, .md)")
    ap.add_argument("--summary-only", action="store_true")
    a = ap.parse_args(argv)
    grips = {}
    for g in a.grip:
        label, _, spec = g.partition(":")
        grips[label] = parse_params([kv for kv in spec.split(",") if kv])
    import torch

    torch.set_num_threads(1)
    path, md = Path(a.out).with_suffix(".csv"), Path(a.out).with_suffix(".md")
    path.parent.mkdir(parents=True, exist_ok=True)
    if not a.summary_only:
        measure(a, path, grips)
    cmd = "python -m benchmarks.grip_one_pass " + " ".join(sys.argv[1:] if argv is None else argv)
    print(summarise(path, md, cmd))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
