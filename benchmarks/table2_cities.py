"""Table 2 of the GRIP paper: every method on the city incident data (Denver, Los Angeles, Seattle, Toronto).

Full run (the paper's 100 instances per city and size; many hours on one core, use --jobs on a bigger
machine)::

    OMP_NUM_THREADS=1 python -m benchmarks.table2_cities --count 100

Reduced run that produced the committed files (5 instances per city and size, shared 2-core machine, about
10 minutes; GRIP's rows were then redone with the shipped weights by adding ``--redo grip``)::

    OMP_NUM_THREADS=1 python -m benchmarks.table2_cities --count 5

Instances: :func:`mssbcr.generators.incidents` (all of a city's points, K-Means into M + N clusters, cluster
sizes as rewards), generator seeds ``SEED..SEED+count-1`` for each city and size ⟨M, N⟩ of the paper's
Table 2 (⟨5,50⟩, ⟨10,100⟩, ⟨5,300⟩, ⟨10,500⟩), written once into ``<out>/table2_instances/<city>/``. Each
method solves each instance through :func:`mssbcr.batch.run_batch` (resumable: a rerun skips the rows the CSV
already holds and retries failed ones). Time limits: see ``--time-limit`` (``auto``: 0.01 s per node for the
anytime methods, as for Table 1).

Written (``<tag>`` empty by default):

- ``<out>/table2_cities<tag>.csv``: one results row per (instance, method) (``mssbcr`` results CSV);
- ``<out>/table2_cities<tag>.md``: mean R, RPCB, VLP and time per city, size and method, beside the paper's
  Table 2, and the method rankings of both.

Our city point sets differ from the paper's (Denver and Seattle are random subsamples of the sources, and all
cover other periods, see ``instances/cities/README.md``): rewards are cluster sizes, so absolute R and RPCB
are not comparable with the paper's; compare the rankings and VLP.
"""

from __future__ import annotations

import argparse
import os
from collections.abc import Sequence
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")

from benchmarks import _common as C
from benchmarks import paper

SIZES = [(5, 50), (10, 100), (5, 300), (10, 500)]
CITIES = ("denver", "los_angeles", "seattle", "toronto")
METHODS = "insertion,insertion+refine,greedy,el,ortools,pyvrp,grip"

#: The paper's method names for ours.
PAPER_NAME = {"el": "EL", "greedy": "Greedy", "grip": "GRIP"}

#: Table 2 of the GRIP paper: city -> method -> (M, N) -> (R, RPCB, VLP), means over 100 instances.
PAPER = paper.table2()

CITY_LABEL = {"denver": "Denver", "los_angeles": "Los Angeles", "seattle": "Seattle", "toronto": "Toronto"}


def paths(out: Path, tag: str = "") -> dict[str, Path]:
    """The files this script writes under ``out``."""
    return {
        "csv": out / f"table2_cities{tag}.csv",
        "md": out / f"table2_cities{tag}.md",
    }


#: ``(city, (M, N), method) -> means``, as :func:`aggregate` gives them.
Agg = dict[tuple[str, tuple[int, int], str], dict[str, float]]


def aggregate(rows: Sequence[dict]) -> Agg:
    """``(city, (M, N), method) -> {n, R, RPCB, VLP, time, failed}`` over the rows without an error."""
    groups: dict[tuple[str, tuple[int, int], str], list[dict]] = {}
    for r in rows:
        groups.setdefault((r["kind"], (r["M"], r["N"]), r["method"]), []).append(r)
    out = {}
    for key, rs in groups.items():
        ok = [r for r in rs if not r["error"]]
        out[key] = {
            "n": len(ok),
            "failed": len(rs) - len(ok),
            "R": C.mean(r["reward"] for r in ok),
            "RPCB": C.mean(r["rpcb"] for r in ok),
            "VLP": C.mean(r["vlp"] for r in ok),
            "time": C.mean(r["time_s"] for r in ok),
        }
    return out


def ranking(values: dict[str, float], rel_tol: float = 1e-9) -> str:
    """``"GRIP > Greedy > EL"`` by decreasing value; equal values (within ``rel_tol``) are joined by ``=``;
    methods without a value (``nan``) are left out."""
    items = sorted(((v, k) for k, v in values.items() if v == v), key=lambda t: (-t[0], t[1]))
    text = ""
    for i, (v, k) in enumerate(items):
        if i:
            prev = items[i - 1][0]
            text += " = " if abs(prev - v) <= rel_tol * max(1.0, abs(prev)) else " > "
        text += k
    return text


def _intro_lines(command: str) -> list[str]:
    """The summary's title, the notes on what is (not) comparable with the paper, and the command."""
    return [
        "# Table 2: methods on the city incident data",
        "",
        "City instances from `mssbcr.generators.incidents` (all points of each city, K-Means into M + N "
        "clusters, cluster sizes as rewards); every number re-measured by the checker. `n` = instances "
        "solved, `time` = mean wall seconds per instance (one core of a shared machine). The paper's rows "
        "are its Table 2 means over 100 instances.",
        "",
        "Our point sets are not the paper's (Denver and Seattle are random subsamples of the city sources, "
        "all cover other periods, and Toronto is not in the paper; see `instances/cities/README.md`). Rewards "
        "are cluster sizes, so R and RPCB scale with the number of points and are not comparable with the "
        "paper's; compare the **rankings** and **VLP** (a share of the N nodes, independent of the point "
        "count). The paper's city RPCB values (about 3 to 11 with R in the hundreds of thousands) cannot be "
        "R / length on coordinates normalised to [0, 1]^2, where a tour is a few units long; they must use "
        "another reward or length unit, so our RPCB column (R / length as defined in `mssbcr.metrics`) is in "
        "another unit altogether.",
        "",
        f"Command: `{command}`",
        "",
    ]


def _city_row(agg: Agg, city: str, size: tuple[int, int], name: str) -> list[str]:
    """One row of a city's table: our means for method ``name`` at ``size`` beside the paper's."""
    m, n = size
    a = agg.get((city, size, name))
    p = PAPER.get(city, {}).get(PAPER_NAME.get(name, ""), {}).get(size)
    cells = [f"⟨{m},{n}⟩", name]
    if a is None or a["n"] == 0:
        cells += ["0" if a is None else f"0 ({a['failed']} failed)", "", "", "", ""]
    else:
        n_text = str(a["n"]) + (f" ({a['failed']} failed)" if a["failed"] else "")
        rpcb = C.fmt(a["RPCB"], 0 if a["RPCB"] >= 100 else 3)
        cells += [n_text, C.fmt(a["R"], 1), rpcb, C.fmt(a["VLP"]), C.fmt(a["time"], 2)]
    cells += ["", "", ""] if p is None else [C.fmt(p[0], 0), C.fmt(p[1]), C.fmt(p[2])]
    return cells


def _city_section(agg: Agg, city: str, sizes: Sequence[tuple[int, int]], methods: Sequence[str]) -> list[str]:
    """The section of one city: a row per size and method (:func:`_city_row`)."""
    table = [_city_row(agg, city, size, name) for size in sizes for name in methods]
    return [
        f"## {CITY_LABEL.get(city, city)}",
        "",
        *C.md_table(
            ["size", "method", "n", "R", "RPCB", "VLP", "time", "paper R", "paper RPCB", "paper VLP"],
            table,
            "llrrrrrrrr",
        ),
        "",
    ]


def _rankings_section(
    agg: Agg, cities: Sequence[str], sizes: Sequence[tuple[int, int]], methods: Sequence[str]
) -> list[str]:
    """The method rankings by mean R per city and size: the paper's, ours of its methods, ours of all."""
    lines = [
        "## Rankings by mean R",
        "",
        "`paper`: the paper's order of EL, Greedy and GRIP; `ours (paper's methods)`: our order of the same "
        "methods (where they ran); `ours (all)`: every method of this run.",
        "",
    ]
    table = []
    for city in cities:
        for size in sizes:
            theirs = {k: v[size][0] for k, v in PAPER.get(city, {}).items() if size in v}
            ours_paper = {
                PAPER_NAME[m]: agg[(city, size, m)]["R"]
                for m in methods
                if m in PAPER_NAME and (city, size, m) in agg and agg[(city, size, m)]["n"]
            }
            ours = {
                m: agg[(city, size, m)]["R"] for m in methods if (city, size, m) in agg and agg[(city, size, m)]["n"]
            }
            table.append(
                [
                    CITY_LABEL.get(city, city),
                    f"⟨{size[0]},{size[1]}⟩",
                    ranking(theirs) or "(not in paper)",
                    ranking(ours_paper),
                    ranking(ours),
                ]
            )
    lines += C.md_table(["city", "size", "paper", "ours (paper's methods)", "ours (all)"], table, "lllll")
    lines.append("")
    return lines


def _vlp_section(agg: Agg, cities: Sequence[str], sizes: Sequence[tuple[int, int]]) -> list[str]:
    """Our VLP of the paper's methods beside the paper's (no section when no such method ran)."""
    vlp_rows = []
    for city in cities:
        for size in sizes:
            for name, pname in PAPER_NAME.items():
                a = agg.get((city, size, name))
                p = PAPER.get(city, {}).get(pname, {}).get(size)
                if a is None or not a["n"] or p is None:
                    continue
                vlp_rows.append(
                    [
                        CITY_LABEL[city],
                        f"⟨{size[0]},{size[1]}⟩",
                        pname,
                        C.fmt(a["VLP"]),
                        C.fmt(p[2]),
                        f"{a['VLP'] - p[2]:+.3f}",
                    ]
                )
    if not vlp_rows:
        return []
    return [
        "## VLP against the paper",
        "",
        *C.md_table(["city", "size", "method", "our VLP", "paper VLP", "difference"], vlp_rows, "lllrrr"),
        "",
    ]


def summary_markdown(
    rows: Sequence[dict], cities: Sequence[str], sizes: Sequence[tuple[int, int]], methods: Sequence[str], command: str
) -> str:
    """The summary: a table per city beside the paper's Table 2, the rankings by mean R, and VLP against the
    paper, then the errors of ``rows``."""
    agg = aggregate(rows)
    lines = _intro_lines(command)
    for city in cities:
        lines += _city_section(agg, city, sizes, methods)
    lines += _rankings_section(agg, cities, sizes, methods)
    lines += _vlp_section(agg, cities, sizes)
    return C.markdown(lines, rows)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    C.add_common_options(ap, methods=METHODS, count=100)
    ap.add_argument("--cities", default=",".join(CITIES), help="comma-separated (default: all four)")
    ap.add_argument(
        "--sizes",
        default=",".join(f"{m}x{n}" for m, n in SIZES),
        help="comma-separated MxN (default: the paper's Table 2 sizes)",
    )
    ap.add_argument(
        "--max-points",
        type=int,
        default=None,
        help="subsample each city to this many points first (default: all points, as the paper)",
    )
    args = C.parse_args(ap, argv)
    runs = C.parse_methods(args.methods)
    sizes = C.parse_sizes(args.sizes)
    cities = [c.strip() for c in args.cities.split(",") if c.strip()]
    files = paths(args.out, args.tag)
    instances = []
    for city in cities:
        instances += C.ensure_instances(
            args.out, f"table2_instances/{city}", city, sizes, args.count, args.seed, max_points=args.max_points
        )
    redone = C.redo([files["csv"]], args.redo)
    C.check_settings(
        files["csv"],
        {
            "max_points": args.max_points,
            **{f"time_limit[{r.name}]": args.time_limit for r in runs if r.anytime},
            **C.weights_settings(runs),
        },
        forget=redone,
    )
    rows = C.run_timed(instances, runs, files["csv"], args)
    md = summary_markdown(rows, cities, sizes, [r.name for r in runs], C.command_line("table2_cities", argv))
    return C.report(md, files["md"], files["csv"], files["md"])


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
