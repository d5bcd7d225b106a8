"""Fig. 1 of the GRIP paper: total reward against the number of nodes N at M = 5 and M = 10 (uniform data).

Full run (100 instances per point; hours on one core, use --jobs on a bigger machine)::

    OMP_NUM_THREADS=1 python -m benchmarks.fig1_scaling --count 100

Reduced run that produced the committed files (3 instances per point, shared 2-core machine, about 10
minutes; GRIP's rows were then redone with the shipped weights by adding ``--redo grip``)::

    OMP_NUM_THREADS=1 python -m benchmarks.fig1_scaling --count 3

Instances: :func:`mssbcr.generators.uniform` (the paper's synthetic distribution), generator seeds
``SEED..SEED+count-1`` for each size ⟨M, N⟩, written once into ``<out>/fig1_instances/``. The default grid is
N = 50, 100, 200, 300, 500, 1000 at M = 5 and N = 100, 200, 300, 500, 1000 at M = 10 (the paper does not list
its grid; these span its Table 1 scales). Each method solves each instance through
:func:`mssbcr.batch.run_batch` (resumable). Written (``<tag>`` empty by default):

- ``<out>/fig1_scaling<tag>.csv``: one results row per (instance, method);
- ``<out>/fig1_scaling<tag>.png``: two panels (M = 5, M = 10), mean total reward against N, one line per
  method, with the standard error of the mean as a band;
- ``<out>/fig1_scaling<tag>.md``: the plotted means (and times) as tables.
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Sequence
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from benchmarks import _common as C

SIZES = [(5, n) for n in (50, 100, 200, 300, 500, 1000)] + [(10, n) for n in (100, 200, 300, 500, 1000)]
METHODS = "insertion,insertion+refine,greedy,el,ortools,pyvrp,grip"


def paths(out: Path, tag: str = "") -> dict[str, Path]:
    """The files this script writes under ``out``."""
    return {
        "csv": out / f"fig1_scaling{tag}.csv",
        "md": out / f"fig1_scaling{tag}.md",
        "png": out / f"fig1_scaling{tag}.png",
    }


def curves(rows: Sequence[dict]) -> dict[tuple[int, str], list[tuple[int, float, float, float, int]]]:
    """``(M, method) -> [(N, mean R, standard error, mean time, n), ...]`` sorted by N (rows without error)."""
    groups: dict[tuple[int, str, int], list[dict]] = {}
    for r in rows:
        if not r["error"]:
            groups.setdefault((r["M"], r["method"], r["N"]), []).append(r)
    out: dict[tuple[int, str], list[tuple[int, float, float, float, int]]] = {}
    for (m, method, n), rs in sorted(groups.items()):
        rewards = np.array([r["reward"] for r in rs])
        se = float(rewards.std(ddof=1) / math.sqrt(len(rewards))) if len(rewards) > 1 else 0.0
        out.setdefault((m, method), []).append((n, float(rewards.mean()), se, C.mean(r["time_s"] for r in rs), len(rs)))
    return out


def plot(rows: Sequence[dict], methods: Sequence[str], path: Path) -> Path:
    """The two-panel figure (one panel per M present) written to ``path``."""
    from mssbcr.plotting import agent_colors

    cs = curves(rows)
    agents = sorted({m for m, _ in cs}) or [5]
    fig, axes = C.new_figure(1, len(agents), 5.2 * len(agents), 4.2)
    colors = dict(zip(methods, agent_colors(len(methods)), strict=True))
    markers = "osD^vP*Xh<>"
    for ax, m in zip(axes[0], agents, strict=True):
        for k, method in enumerate(methods):
            pts = cs.get((m, method))
            if not pts:
                continue
            n = np.array([p[0] for p in pts])
            mu = np.array([p[1] for p in pts])
            se = np.array([p[2] for p in pts])
            ax.plot(
                n, mu, marker=markers[k % len(markers)], color=colors[method], label=method, linewidth=1.5, markersize=4
            )
            ax.fill_between(n, mu - se, mu + se, color=colors[method], alpha=0.15, linewidth=0)
        ax.set_title(f"M = {m}")
        ax.set_xlabel("number of candidate nodes N")
        ax.set_ylabel("mean total reward R")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=130)
    return path


def summary_markdown(rows: Sequence[dict], methods: Sequence[str], command: str, png: str) -> str:
    cs = curves(rows)
    lines = [
        "# Fig. 1: total reward against N (uniform instances)",
        "",
        "Mean total reward R per instance of `mssbcr.generators.uniform` (± standard error of the mean, "
        "`n` instances per point), every number re-measured by the checker; `time` is the mean wall seconds "
        f"per instance on one core of a shared machine. Figure: `{png}`.",
        "",
        f"Command: `{command}`",
        "",
    ]
    for m in sorted({m for m, _ in cs}):
        ns = sorted({p[0] for (mm, _), pts in cs.items() if mm == m for p in pts})
        table = []
        for method in methods:
            pts = {p[0]: p for p in cs.get((m, method), [])}
            cells = [method]
            for n in ns:
                p = pts.get(n)
                cells.append("" if p is None else f"{p[1]:.2f} ± {p[2]:.2f} ({p[3]:.2f} s, n={p[4]})")
            table.append(cells)
        lines += [f"## M = {m}", ""]
        lines += C.md_table(["method", *(f"N = {n}" for n in ns)], table)
        lines.append("")
    return C.markdown(lines, rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    C.add_common_options(ap, methods=METHODS, count=100)
    ap.add_argument(
        "--sizes",
        default=",".join(f"{m}x{n}" for m, n in SIZES),
        help="comma-separated MxN (default: N = 50..1000 at M = 5 and N = 100..1000 at M = 10)",
    )
    args = C.parse_args(ap, argv)
    runs = C.parse_methods(args.methods)
    sizes = C.parse_sizes(args.sizes)
    files = paths(args.out, args.tag)
    instances = C.ensure_instances(args.out, "fig1_instances", "uniform", sizes, args.count, args.seed)
    redone = C.redo([files["csv"]], args.redo)
    C.check_settings(
        files["csv"],
        {**{f"time_limit[{r.name}]": args.time_limit for r in runs if r.anytime}, **C.weights_settings(runs)},
        forget=redone,
    )
    rows = C.run_timed(instances, runs, files["csv"], args)
    names = [r.name for r in runs]
    plot(rows, names, files["png"])
    md = summary_markdown(rows, names, C.command_line("fig1_scaling", argv), files["png"].name)
    return C.report(md, files["md"], files["csv"], files["png"], files["md"])


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
