"""Regenerate every results table of the documentation site (and the README's headline table) from the
committed results in ``benchmarks/results/``.

    python -m benchmarks.site_tables            # rewrite the tables in place
    python -m benchmarks.site_tables --check    # exit 1, naming the pages, if one is not what this writes

A table sits in a page between two marker comments, ``<!-- table: NAME -->`` and ``<!-- /table -->``, where
NAME is a key of :data:`TABLES`; everything between them is replaced by what ``TABLES[NAME]()`` returns, and
nothing outside them is touched. The pages are ``README.md`` and ``docs/*.md``.

Where a committed summary (``*.md``) already holds a table, it is taken from there (a section's first table,
verbatim, or the cells it needs); only what the summaries do not hold is computed from the committed CSVs:
the city-scale table (``benchmarks.city_scale.readme_table``) and the one-pass ratio to the Chao best-known
values (which are ``instances/top/best_known.csv``'s, read when the table is written).
"""

from __future__ import annotations

import argparse
import csv
import gzip
import re
import sys
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
PAGES = ("README.md", "docs/*.md")

#: Table 1's sizes, in the paper's order (NT, then GT).
SIZES = ((5, 50), (5, 100), (7, 70), (10, 100), (5, 200), (5, 300), (10, 500), (20, 1000))
CITIES = ("Denver", "Los Angeles", "Seattle", "Toronto")
CITY_SIZES = ((5, 50), (10, 100), (5, 300), (10, 500))

_MARKER = re.compile(r"(<!-- table: ([a-z0-9_]+) -->\n)(.*?)(<!-- /table -->)", re.S)


def _size(m: int, n: int) -> str:
    return f"⟨{m},{n}⟩"


def _row(cells) -> str:
    return "| " + " | ".join(str(c) for c in cells) + " |"


def _header(first: str, sizes=SIZES) -> list[str]:
    return [_row([first, *(_size(m, n) for m, n in sizes)]), "|---" * (1 + len(sizes)) + "|"]


def _ratio_cell(x: float, target: float) -> str:
    """Three decimals, bold at or above the target; four where three would round across it."""
    text = f"{x:.3f}"
    if (x >= target) != (float(text) >= target):
        text = f"{x:.4f}"
    return f"**{text}**" if x >= target else text


# ------------------------------------------------------------------------------ reading committed files
def _read_csv(name: str) -> list[dict[str, str]]:
    """A committed CSV, read whether it is stored as ``name`` or compressed beside it (``name.gz``)."""
    path = RESULTS / name
    if not path.exists() and (RESULTS / f"{name}.gz").exists():
        path = RESULTS / f"{name}.gz"
    elif not path.exists() and name.endswith(".gz") and (RESULTS / name[:-3]).exists():
        path = RESULTS / name[:-3]
    opener = gzip.open if path.suffix == ".gz" else open
    with opener(path, "rt", newline="", encoding="utf-8") as f:
        return list(csv.DictReader(f))


def _tables_of(text: str) -> list[list[str]]:
    """The markdown tables of ``text``, each as its lines."""
    tables, cur = [], []
    for line in text.splitlines():
        if line.startswith("|"):
            cur.append(line)
        elif cur:
            tables.append(cur)
            cur = []
    if cur:
        tables.append(cur)
    return tables


def md_table(name: str, heading: str | None = None) -> str:
    """The first table of a committed summary, or of its section ``heading`` (a ``#`` line, exact text)."""
    text = (RESULTS / name).read_text(encoding="utf-8")
    if heading is not None:
        lines = text.splitlines()
        at = next((i for i, x in enumerate(lines) if x.lstrip("#").strip() == heading and x.startswith("#")), None)
        if at is None:
            raise LookupError(f"{name} has no section {heading!r}")
        text = "\n".join(lines[at + 1 :])
    tables = _tables_of(text)
    if not tables:
        raise LookupError(f"{name} has no table" + (f" under {heading!r}" if heading else ""))
    return "\n".join(tables[0]) + "\n"


def _cells(line: str) -> list[str]:
    return [c.strip() for c in line.strip().strip("|").split("|")]


def _md_rows(name: str, heading: str | None = None) -> list[dict[str, str]]:
    """A summary table as dicts keyed by its header cells."""
    lines = md_table(name, heading).splitlines()
    head = _cells(lines[0])
    return [dict(zip(head, _cells(x), strict=True)) for x in lines[2:]]


def _means(rows, method: str, size_of: Callable[[dict], tuple[int, int]]) -> dict[tuple[int, int], float]:
    acc: dict[tuple[int, int], list[float]] = defaultdict(list)
    for r in rows:
        if r["method"] == method:
            acc[size_of(r)].append(float(r["reward"]))
    return {k: sum(v) / len(v) for k, v in acc.items()}


# ------------------------------------------------------------------------------------------ the tables
TABLE1_ROWS = (
    # (label, committed summary, method in it)
    ("`greedy` (faithful GCB)", "baselines_fast_full.md", "greedy"),
    ("`insertion`", "baselines_fast_full.md", "insertion"),
    ("`insertion` + `refine`", "baselines_fast_full.md", "insertion+refine"),
    (
        "`grip` (GRIP v2, the default; greedy decoding; 200 NT / 50 GT instances, `grip_table1_v2.md`)",
        "grip_table1_v2.md",
        "grip",
    ),
    ("`grip`, `faithful=True` (the paper's model and pipeline)", "grip_table1_full.md", "grip"),
    ('`grip`, `checkpoint="shipped:grip_edge"` (extension)', "grip_table1_full.md", "grip[edge]"),
    ("`grip`, previous weights (REINFORCE, `shipped:grip_s3reward`)", "grip_table1_full.md", "grip[previous]"),
)


def mean_rewards(name: str, method: str) -> dict[tuple[int, int], float]:
    """``{(M, N): mean R}`` of one method in a committed Table 1 summary: the baselines' layout (sections NT and
    GT, a row per method, a ``⟨M,N⟩ R`` column per size) or the GRIP scripts' (a row per size and method)."""
    if name.startswith("baselines_"):
        rows = {**{r["method"]: r for r in _md_rows(name, "NT")}}
        gt = {r["method"]: r for r in _md_rows(name, "GT")}
        row = {**rows[method], **gt[method]}
        return {(m, n): float(row[f"{_size(m, n)} R"]) for m, n in SIZES}
    return {_parse_size(r["⟨M,N⟩"]): float(r["R"]) for r in _md_rows(name) if r["method"] == method}


def _parse_size(text: str) -> tuple[int, int]:
    m, n = text.strip("⟨⟩").split(",")
    return int(m), int(n)


def table1() -> str:
    """Table 1, mean R: the paper's rows, then ours from the committed summaries; bold: a GRIP row above the
    paper's GRIP."""
    from benchmarks import paper

    published = paper.table1()
    out = _header("method")
    for name in ("EL", "Greedy", "GRIP"):
        out.append(_row([f"paper {name}", *(f"{published[name][s][0]:.2f}" for s in SIZES)]))
    grip = {s: published["GRIP"][s][0] for s in SIZES}
    for label, name, method in TABLE1_ROWS:
        means = mean_rewards(name, method)
        bold = label.startswith("`grip`")  # GRIP's rows against the paper's GRIP
        cells = [f"**{means[s]:.2f}**" if bold and means[s] > grip[s] else f"{means[s]:.2f}" for s in SIZES]
        out.append(_row([label, *cells]))
    return "\n".join(out) + "\n"


def table1_time_limited() -> str:
    """The time-limited methods of Table 1 on 20 NT / 5 GT instances (``baselines_table1.md``'s R columns)."""
    out = _header("method")
    for method, label in (
        ("greedy", "`greedy` (same instances)"),
        ("el", "`el`"),
        ("ortools", "`ortools`"),
        ("pyvrp", "`pyvrp`"),
    ):
        means = mean_rewards("baselines_table1.md", method)
        out.append(_row([label, *(f"{means[s]:.2f}" for s in SIZES)]))
    return "\n".join(out) + "\n"


ONE_PASS_ROWS = (
    ("grip[v2]", "`grip` (v2, default)"),
    ("grip[v2-no-empty]", "`grip`, the policy's candidate alone (`empty_start=False`)"),
    ("grip[v2-no-exchange]", "`grip`, neither Stage V nor the empty start (`exchange=False, empty_start=False`)"),
    (
        "grip[v2-no-policy]",
        '`grip`, v2 pipeline without a policy (`stages="s3s4", base_assignment="none"`: Stages IV–V from empty tours)',
    ),
    ("grip[faithful-policy]", '`grip`, the paper\'s policy in the v2 pipeline (`checkpoint="shipped:grip_faithful"`)'),
    (
        "grip[v2-policy]",
        '`grip`, v2 policy in the paper\'s pipeline (`reoptimize=False, pruning="intended", '
        "polish=0, exchange=False, empty_start=False`)",
    ),
    (
        "grip[v2-previous]",
        '`grip`, the release before (`pruning="intended", polish=0, rounds=12, '
        "unassigned_bias=0, exchange=False, empty_start=False`)",
    ),
    ("grip[faithful]", "`grip`, `faithful=True`"),
    ("insertion", "`insertion` (its Chao ratio)"),
)


def chao_ratios() -> dict[str, float]:
    """Mean reward / best-known value over the Chao files with a best-known value > 0, per one-pass label."""
    from mssbcr.top import read_top_best_known

    best = read_top_best_known()
    acc: dict[str, list[float]] = defaultdict(list)
    for r in _read_csv("grip_one_pass.csv.gz"):
        if r["part"] == "chao" and r["instance"] in best and best[r["instance"]].value > 0:
            acc[r["method"]].append(float(r["reward"]) / best[r["instance"]].value)
    return {k: sum(v) / len(v) for k, v in acc.items()}


def _one_pass_ratio(cell: str) -> float:
    """``**1.0772** (1.0810)`` -> 1.0772 (the ratio of the means)."""
    return float(cell.split("(")[0].strip().strip("*"))


def grip_one_pass() -> str:
    """GRIP's one pass against ``insertion`` (``grip_one_pass.md``), and against the Chao best-known values."""
    sizes = {f"<{m},{n}>": (m, n) for m, n in SIZES}
    table1 = {sizes[r["group"]]: r for r in _md_rows("grip_one_pass.md", "table1")}
    open_ = {r["group"]: r for r in _md_rows("grip_one_pass.md", "open")}["<4,40>"]
    chao = chao_ratios()
    out = [
        _row(["", *(_size(m, n) for m, n in SIZES), "open ⟨4,40⟩", "Chao, to best-known"]),
        "|---" * (len(SIZES) + 3) + "|",
    ]
    for label, text in ONE_PASS_ROWS:
        if label == "insertion":
            cells = ["1"] * (len(SIZES) + 1)
        else:
            key = f"{label} / insertion"
            cells = [_ratio_cell(_one_pass_ratio(table1[s][key]), 1.05) for s in SIZES]
            cells.append(_ratio_cell(_one_pass_ratio(open_[key]), 1.05))
        out.append(_row([text, *cells, _ratio_cell(chao[label], 0.95)]))
    return "\n".join(out) + "\n"


def _number(text: str) -> float:
    return float(text.replace(",", ""))


def table2_ratios() -> str:
    """Table 2 at 100 instances per city and size (``table2_cities_100.md``): mean R / ``insertion``'s."""
    means = {
        city: {(r["size"], r["method"]): _number(r["R"]) for r in _md_rows("table2_cities_100.md", city)}
        for city in CITIES
    }
    out = [_row(["", *(_size(m, n) for m, n in CITY_SIZES)]), "|---" * (1 + len(CITY_SIZES)) + "|"]
    labels = (
        ("grip", "`grip` (one pass), Denver / LA / Seattle / Toronto"),
        ("pyvrp", "`pyvrp` (0.5–5 s)"),
        ("greedy", "`greedy`"),
        ("el", "`el`"),
    )
    for method, label in labels:
        cells = []
        for m, n in CITY_SIZES:
            size = _size(m, n)
            ratios = [means[c][size, method] / means[c][size, "insertion"] for c in CITIES]
            cells.append(" / ".join(_ratio_cell(x, 1.05) for x in ratios))
        out.append(_row([label, *cells]))
    return "\n".join(out) + "\n"


def city_scale() -> str:
    """The city-scale table, as ``python -m benchmarks.city_scale --readme`` prints it."""
    from benchmarks.city_scale import readme_table

    return readme_table(_read_csv("city_scale.csv"))


def city_scale_grip() -> str:
    """GRIP at city scale beside ``insertion`` and ``city`` (:func:`benchmarks.city_scale.grip_table`)."""
    from benchmarks.city_scale import grip_table

    return grip_table(_read_csv("city_scale.csv"))


def headline() -> str:
    """The README's headline: mean R at four Table 1 sizes, the paper's GRIP beside ours."""
    from benchmarks import paper

    sizes = ((5, 50), (10, 100), (5, 300), (20, 1000))
    published = paper.table1()
    out = _header("method (mean R, uniform instances)", sizes)
    out.append(_row(["paper GRIP", *(f"{published['GRIP'][s][0]:.2f}" for s in sizes)]))
    for label, name, method in (
        ("`insertion`", "baselines_fast_full.md", "insertion"),
        ("`greedy`", "baselines_fast_full.md", "greedy"),
        ("`grip` (GRIP v2, one pass)", "grip_table1_v2.md", "grip"),
        ("`pyvrp` (1 s per 100 nodes; 20 / 5 instances)", "baselines_table1.md", "pyvrp"),
    ):
        means = mean_rewards(name, method)
        out.append(_row([label, *(f"{means[s]:.2f}" for s in sizes)]))
    return "\n".join(out) + "\n"


TABLES: dict[str, Callable[[], str]] = {
    "headline": headline,
    "table1": table1,
    "table1_time_limited": table1_time_limited,
    "grip_one_pass": grip_one_pass,
    "table2_ratios": table2_ratios,
    "city_scale": city_scale,
    "city_scale_grip": city_scale_grip,
    "gap_small": lambda: md_table("gap_summary.md", "Gap per method (all sizes)"),
    "gap_small_sizes": lambda: md_table("gap_summary.md", "Mean gap % per size"),
    "gap_large": lambda: md_table("gap_summary_large.md", "Mean gap % per size"),
    "gap_large_bound": lambda: md_table(
        "gap_summary_large.md", "Gap to the best certified bound, where no exact method proved the optimum"
    ),
    "exact_milp_uniform20": lambda: md_table("exact_uniform20_summary.md"),
    "bnp_side_by_side": lambda: md_table("bnp_side_by_side.md"),
    "bnp_v3_top4": lambda: md_table("bnp_v3_top4.md"),
    "bnp_v3_regression": lambda: md_table("bnp_v3_regression.md"),
    "bnp_v4_top4": lambda: md_table("bnp_v4_top4.md"),
    "bnp_v4_regression": lambda: md_table("bnp_v4_regression.md"),
    "bnp_v5_patience_top4": lambda: md_table("bnp_v5_patience_top4.md"),
    "bnp_v5_patience_top5": lambda: md_table("bnp_v5_patience_top5.md"),
    "bnp_v5_patience_top7": lambda: md_table("bnp_v5_patience_top7.md"),
    "bnp_v5_patience_regression": lambda: md_table("bnp_v5_patience_regression.md"),
    "bnp_v6_memory_top4": lambda: md_table("bnp_v6_memory_top4.md"),
    "bnp_v6_cutoff_top4": lambda: md_table("bnp_v6_cutoff_top4.md"),
    "bnp_v6_memory_top5": lambda: md_table("bnp_v6_memory_top5.md"),
    "bnp_v6_memory_top7": lambda: md_table("bnp_v6_memory_top7.md"),
    "bnp_v6_memory_regression": lambda: md_table("bnp_v6_memory_regression.md"),
    "bnp_v7_top4": lambda: md_table("bnp_v7_top4.md"),
    "bnp_v7_moves_top4": lambda: md_table("bnp_v7_moves_top4.md"),
    "bnp_v7_top5": lambda: md_table("bnp_v7_top5.md"),
    "bnp_v7_top7": lambda: md_table("bnp_v7_top7.md"),
    "bnp_v7_regression": lambda: md_table("bnp_v7_regression.md"),
    "bnp_v7_top7_pair": lambda: md_table("bnp_v7_top7_pair.md"),
    "bnp_v8_top4": lambda: md_table("bnp_v8_top4.md"),
    "bnp_v8_top5": lambda: md_table("bnp_v8_top5.md"),
    "bnp_v8_top7": lambda: md_table("bnp_v8_top7.md"),
    "bnp_v8_regression": lambda: md_table("bnp_v8_regression.md"),
    "bnp_v8_uniform10x100_600s": lambda: md_table("bnp_v8_uniform10x100_600s.md"),
    "bnp_v9_top4": lambda: md_table("bnp_v9_top4.md"),
    "bnp_v9_top7": lambda: md_table("bnp_v9_top7.md"),
    "bnp_v9_open4": lambda: md_table("bnp_v9_open4.md"),
    "bnp_v9_regression": lambda: md_table("bnp_v9_regression.md"),
    "bnp_v10_top4": lambda: md_table("bnp_v10_top4.md"),
    "bnp_v10_relaxed": lambda: md_table("bnp_v10_relaxed.md"),
    "bnp_v10_regression": lambda: md_table("bnp_v10_regression.md"),
    "bnp_v10_top7": lambda: md_table("bnp_v10_top7.md"),
    "bnp_v11_top4": lambda: md_table("bnp_v11_top4.md"),
    "bnp_v11_top4_first": lambda: md_table("bnp_v11_top4_first.md"),
    "bnp_v11_regression": lambda: md_table("bnp_v11_regression.md"),
    "bnp_v11_cutoff_top4": lambda: md_table("bnp_v11_cutoff_top4.md"),
    "grip_search": lambda: md_table("grip_search.md"),
    "grip_ablation": lambda: md_table("grip_ablation.md"),
}


# ------------------------------------------------------------------------------------------ the pages
def pages() -> list[Path]:
    found = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    return [p for p in found if p.exists()]


def render(text: str, cache: dict[str, str] | None = None) -> str:
    """``text`` with every marked table regenerated (an unknown table name raises ``KeyError``)."""
    cache = {} if cache is None else cache

    def fill(m: re.Match) -> str:
        name = m.group(2)
        if name not in TABLES:
            raise KeyError(f"unknown table {name!r} (known: {', '.join(TABLES)})")
        if name not in cache:
            cache[name] = TABLES[name]()
        return m.group(1) + cache[name] + m.group(4)

    return _MARKER.sub(fill, text)


def stale_pages() -> list[Path]:
    """The pages whose marked tables are not what :func:`render` writes."""
    cache: dict[str, str] = {}
    return [p for p in pages() if render(t := p.read_text(encoding="utf-8"), cache) != t]


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="write nothing; exit 1 if a page is out of date")
    args = ap.parse_args(argv)
    stale = stale_pages()
    if args.check:
        for p in stale:
            print(f"{p.relative_to(ROOT)}: results tables out of date; run python -m benchmarks.site_tables")
        return 1 if stale else 0
    cache: dict[str, str] = {}
    for p in stale:
        p.write_text(render(p.read_text(encoding="utf-8"), cache), encoding="utf-8")
        print(f"wrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
