"""Fig. 2 of the GRIP paper: planned routes on the city incident data, four panels (2 x 2).

Full run (the paper's figure: GRIP's routes on four city instances)::

    OMP_NUM_THREADS=1 python -m benchmarks.fig2_routes --method grip

The committed files come from that command, with ``--redo grip`` once the final weights were shipped (the
markdown names the method used; ``--method pyvrp`` etc. draws another method's routes).

Instances: :func:`mssbcr.generators.incidents` for each city of ``--cities`` (default Denver, Los Angeles,
Seattle, Toronto) at ``--size`` (default ⟨5,100⟩; the paper does not state its figure's size), generator seed
``--seed``, written once into ``<out>/fig2_instances/``. The method solves them through
:func:`mssbcr.batch.run_batch` (resumable; solutions saved as JSON in ``<out>/fig2_solutions/``), and each
solution is drawn with :func:`mssbcr.plotting.plot_solution` (depots as squares, nodes sized by reward, one
colour per agent). Written (``<tag>`` empty by default):

- ``<out>/fig2_routes<tag>.csv``: one results row per instance;
- ``<out>/fig2_routes<tag>.png``: the 2 x 2 figure (panels in ``--cities`` order, a blank panel for a
  failed run);
- ``<out>/fig2_routes<tag>.md``: the panels' R, RPCB, VLP and time.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import mssbcr
from benchmarks import _common as C
from mssbcr.plotting import plot_solution

CITIES = ("denver", "los_angeles", "seattle", "toronto")
CITY_LABEL = {"denver": "Denver", "los_angeles": "Los Angeles", "seattle": "Seattle", "toronto": "Toronto"}


def paths(out: Path, tag: str = "") -> dict[str, Path]:
    """The files this script writes under ``out``."""
    return {
        "csv": out / f"fig2_routes{tag}.csv",
        "md": out / f"fig2_routes{tag}.md",
        "png": out / f"fig2_routes{tag}.png",
        "solutions": out / f"fig2_solutions{tag}",
    }


def solution_file(folder: Path, f: C.InstanceFile, method: str) -> Path | None:
    """The solution :func:`mssbcr.batch.run_task` saved for instance ``f`` and ``method`` (seed 0), if any.

    ``make_tasks`` names it ``<instance path, flattened>.<method>.s0.<hash>.json``; the instance file's own
    name ends the flattened path, so it is found without depending on the flattening rule.
    """
    found = sorted(folder.glob(f"*{Path(f.path).stem}.{method}.s0.*.json"))
    return found[0] if len(found) == 1 else None


def _parser() -> argparse.ArgumentParser:
    """The command-line options."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--method", default="grip", help="one registry name, '+refine' allowed (default: grip)")
    ap.add_argument("--cities", default=",".join(CITIES), help="comma-separated, four for a full 2 x 2 figure")
    ap.add_argument("--size", default="5x100", help="MxN of every panel (default 5x100)")
    ap.add_argument("--seed", type=int, default=0, help="generator seed of every panel's instance (default 0)")
    ap.add_argument(
        "--time-limit",
        default="auto",
        help="'auto' (anytime methods get 0.01 s per node, at least 0.1 s), 'none', or seconds",
    )
    ap.add_argument("--out", type=Path, default=C.RESULTS, help=f"output folder (default: {C.RESULTS})")
    ap.add_argument("--tag", default="", help="suffix of the output file names, for another configuration")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    C.add_redo_option(ap)
    return ap


def _panel(ax: Any, f: C.InstanceFile, row: dict | None, solutions: Path, method: str) -> list[str]:
    """Draw instance ``f``'s solution by ``method`` on ``ax`` (a failed panel without one); its table row."""
    inst = mssbcr.read_instance(f.file)
    label = CITY_LABEL.get(f.kind, f.kind)
    sol_file = solution_file(solutions, f, method)
    if row is None or row["error"] or sol_file is None:
        why = "not run" if row is None else (row["error"] or "no solution file")
        plot_solution(inst, None, ax=ax, title=f"{label}: {method} failed\n{why[:70]}", legend=False)
        return [label, f.path, "", "", "", "", why[:120].replace("|", "/")]
    sol = mssbcr.read_solution(sol_file)
    ev = mssbcr.evaluate(inst, sol)
    plot_solution(
        inst,
        sol,
        ax=ax,
        title=f"{label} ⟨{f.num_agents},{f.num_nodes}⟩, {method}\nR={ev.reward:,.0f}  VLP={ev.vlp:.3f}",
        legend=True,
    )
    return [label, f.path, f"{ev.reward:,.0f}", f"{ev.rpcb:,.1f}", f"{ev.vlp:.3f}", f"{row['time_s']:.2f}", ""]


def _figure(
    instances: Sequence[C.InstanceFile], rows: dict[str, dict], files: dict[str, Path], method: str
) -> list[list[str]]:
    """The 2 x 2 figure, saved to ``files["png"]`` (panels in ``instances`` order, the rest blank); the
    table rows of the panels."""
    fig, axes = C.new_figure(2, 2, 12.0, 12.0)
    table = []
    for k, ax in enumerate(axes.ravel()):
        if k >= len(instances):
            ax.set_axis_off()
            continue
        f = instances[k]
        table.append(_panel(ax, f, rows.get(f.path), files["solutions"], method))
    files["png"].parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(files["png"], dpi=110)
    return table


def main(argv: list[str] | None = None) -> int:
    args = C.parse_args(_parser(), argv)
    runs = C.parse_methods(args.method)
    if len(runs) != 1:
        raise mssbcr.InvalidParameterError(f"--method must name one method, got {args.method!r}")
    run = runs[0]
    (size,) = C.parse_sizes(args.size)
    cities = [c.strip() for c in args.cities.split(",") if c.strip()]
    files = paths(args.out, args.tag)
    instances = []
    for city in cities:
        instances += C.ensure_instances(args.out, "fig2_instances", city, [size], 1, args.seed)
    redone = C.redo([files["csv"]], args.redo)
    C.check_settings(
        files["csv"], {f"time_limit[{run.name}]": args.time_limit, **C.weights_settings([run])}, forget=redone
    )
    C.run_methods(
        instances,
        [run],
        files["csv"],
        root=args.out,
        progress=not args.no_progress,
        solutions_dir=files["solutions"],
        limit=lambda r, n: C.time_limit_for(r, n, args.time_limit),
    )
    rows = {r["instance"]: r for r in C.load_rows(files["csv"], instances) if r["method"] == run.name}
    table = _figure(instances, rows, files, run.name)

    lines = [
        f"# Fig. 2: planned routes on the city data ({run.name})",
        "",
        f"Figure: `{files['png'].name}`. One instance per city (`mssbcr.generators.incidents`, "
        f"⟨{size[0]},{size[1]}⟩, seed {args.seed}), solved by `{run.name}`; R, RPCB and VLP re-measured by the "
        "checker from the saved solution.",
        "",
        f"Command: `{C.command_line('fig2_routes', argv)}`",
        "",
        *C.md_table(["city", "instance", "R", "RPCB", "VLP", "time (s)", "error"], table, "llrrrrl"),
        "",
    ]
    return C.report("\n".join(lines), files["md"], files["csv"], files["png"], files["md"])


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
