"""GRIP's search mode against PyVRP at equal wall-clock, and the same search started from ``insertion``.

Three methods, every one through :func:`mssbcr.solve` (the checker measures every number), side by side: for
each instance the three run one after the other in this process, under the same load:

- ``pyvrp``: PyVRP's iterated local search (``method="pyvrp"``);
- ``grip_search``: ``method="grip", search=True`` (GRIP's decodings, ``refine``, PyVRP warm-started);
- ``insertion_search``: the same search with ``start="insertion"`` (only the starting solution differs).

Parts (each optional):

- ``table``: uniform ``--sizes`` (seeds ``0..count-1`` of :func:`mssbcr.generators.uniform`) at ``--limit``;
- ``curve``: reward against the time limit (``--curve-limits``) on ``--curve-count`` instances of
  ``--curve-size``, drawn to ``<out>.png``;
- ``large``: ``--large-sizes`` at ``--large-limit``;
- ``top``: Chao TOP files (``--top``, from ``instances/top/chao1996/``) at ``--limit``, with the best-known
  values of ``instances/top/best_known.csv``.

Rows are appended to ``<out>.csv`` as they are measured (a rerun skips the rows already there, keyed by part,
instance, method and limit); ``<out>.md`` is rewritten from the CSV at the end. Warm-ups (imports, numba,
weights) run before any clock starts. Run it alone: ``OMP_NUM_THREADS=1 python -m benchmarks.grip_search``.
"""

from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

import mssbcr
from benchmarks import _common as C
from mssbcr.generators import uniform

ROOT = Path(__file__).resolve().parents[1]
RESULTS = ROOT / "benchmarks" / "results"
BEST_KNOWN = ROOT / "instances" / "top" / "best_known.csv"

METHODS = {
    "pyvrp": ("pyvrp", {}),
    "grip_search": ("grip", {"search": True}),
    "insertion_search": ("grip", {"search": True, "start": "insertion"}),
}
FIELDS = [
    "part",
    "instance",
    "M",
    "N",
    "method",
    "limit",
    "seed",
    "reward",
    "time_s",
    "best_known",
    "start_reward",
    "refine_reward",
    "evaluated",
    "augmented",
    "pyvrp_iterations",
    "load1",
]
DEFAULT_TOP = [f"p{s}.{m}.{x}" for s in (4, 5, 6, 7) for m in (2, 3, 4) for x in ("h", "n")]


def _load1() -> float:
    try:
        return round(os.getloadavg()[0], 2)
    except OSError:
        return float("nan")


def _done(path: Path) -> set[tuple[str, str, str, str]]:
    if not path.exists():
        return set()
    with path.open(newline="") as f:
        return {(r["part"], r["instance"], r["method"], r["limit"]) for r in csv.DictReader(f)}


def _run_one(writer, f, done, part: str, inst: mssbcr.Instance, limit: float, seed: int, best: float | None):
    for name, (method, params) in METHODS.items():
        key = (part, inst.name, name, repr(float(limit)))
        if key in done:
            continue
        t = time.perf_counter()
        res = mssbcr.solve(inst, method, time_limit=limit, seed=seed, **params)
        wall = time.perf_counter() - t
        s = res.stats
        writer.writerow(
            {
                "part": part,
                "instance": inst.name,
                "M": inst.num_agents,
                "N": inst.num_nodes,
                "method": name,
                "limit": repr(float(limit)),
                "seed": seed,
                "reward": repr(float(res.reward)),
                "time_s": round(wall, 4),
                "best_known": "" if best is None else best,
                "start_reward": s.get("start_reward", ""),
                "refine_reward": s.get("refine_reward", ""),
                "evaluated": s.get("evaluated", ""),
                "augmented": s.get("augmented", ""),
                "pyvrp_iterations": s.get("pyvrp_iterations", s.get("iterations", "")),
                "load1": _load1(),
            }
        )
        f.flush()
        done.add(key)


def _best_known() -> dict[str, float]:
    with BEST_KNOWN.open(newline="") as f:
        return {r["instance"]: float(r["best_known"]) for r in csv.DictReader(f)}


def measure(args: argparse.Namespace, csv_path: Path) -> None:
    done = _done(csv_path)
    new = not csv_path.exists()
    with csv_path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=FIELDS)
        if new:
            writer.writeheader()
        # warm-ups (imports, numba, weights) before any clock; solve() runs each once per process
        tiny = uniform(2, 6, seed=0)
        for method, params in METHODS.values():
            mssbcr.solve(tiny, method, time_limit=0.2, **params)
        for M, N in args.sizes:
            for s in range(args.count):
                _run_one(writer, f, done, "table", uniform(M, N, seed=s), args.limit, args.seed, None)
                print(f"table <{M},{N}> seed {s} done", flush=True)
        if args.curve_count:
            M, N = args.curve_size
            for limit in args.curve_limits:
                for s in range(args.curve_count):
                    _run_one(writer, f, done, "curve", uniform(M, N, seed=s), limit, args.seed, None)
                print(f"curve {limit} s done", flush=True)
        for M, N in args.large_sizes:
            for s in range(args.large_count):
                _run_one(writer, f, done, "large", uniform(M, N, seed=s), args.large_limit, args.seed, None)
                print(f"large <{M},{N}> seed {s} done", flush=True)
        if args.top:
            best = _best_known()
            for name in args.top:
                inst = mssbcr.read_instance(C.TOP_DIR / f"{name}.txt")
                _run_one(writer, f, done, "top", inst, args.limit, args.seed, best.get(name))
                print(f"top {name} done", flush=True)


# ---------------------------------------------------------------------------------------------- summary
def _rows(csv_path: Path) -> list[dict]:
    with csv_path.open(newline="") as f:
        rows = list(csv.DictReader(f))
    for r in rows:
        r["reward"], r["limit"], r["time_s"] = float(r["reward"]), float(r["limit"]), float(r["time_s"])
    return rows


def _by_instance(rows: list[dict]) -> dict[tuple, dict[str, dict]]:
    out: dict[tuple, dict[str, dict]] = defaultdict(dict)
    for r in rows:
        out[(r["part"], r["M"], r["N"], r["limit"], r["instance"])][r["method"]] = r
    return out


def _compare(groups: list[dict[str, dict]], a: str, b: str) -> str:
    """``mean ratio a/b, wins/ties/losses of a against b`` over instances where both ran."""
    pairs = [(g[a]["reward"], g[b]["reward"]) for g in groups if a in g and b in g]
    if not pairs:
        return "n/a"
    ratios = [x / y for x, y in pairs if y > 0]
    tol = 1e-6
    wins = sum(x > y + tol * max(1.0, y) for x, y in pairs)
    losses = sum(x < y - tol * max(1.0, y) for x, y in pairs)
    mean = f"{np.mean(ratios):.4f}" if ratios else "n/a"
    return f"{mean} ({wins}/{len(pairs) - wins - losses}/{losses})"


def _top_section(top: list[dict[str, dict]], names: list[str]) -> list[str]:
    """The Chao TOP rows (one per file, the methods' rewards beside the best-known value) and the mean
    reward / best known per method; nothing without TOP rows."""
    if not top:
        return []
    lines = [
        "",
        "## Chao TOP files (limit as in the table)",
        "",
        "| file | M | N | best known | " + " | ".join(names) + " |",
        "| --- | ---: | ---: | ---: | " + " | ".join("---:" for _ in names) + " |",
    ]
    for g in sorted(top, key=lambda g: next(iter(g.values()))["instance"]):
        r0 = next(iter(g.values()))
        lines.append(
            f"| {r0['instance']} | {r0['M']} | {r0['N']} | {r0['best_known']} | "
            + " | ".join(f"{g[n]['reward']:g}" if n in g else "n/a" for n in names)
            + " |"
        )
    bk = [g for g in top if next(iter(g.values()))["best_known"] not in ("", None)]
    summary = []
    for n in names:
        rat = [
            g[n]["reward"] / float(next(iter(g.values()))["best_known"])
            for g in bk
            if n in g and float(next(iter(g.values()))["best_known"]) > 0
        ]
        summary.append(f"{np.mean(rat):.4f}" if rat else "n/a")
    lines += [
        "",
        "Mean reward / best known: "
        + ", ".join(f"{n} {v}" for n, v in zip(names, summary, strict=True))
        + f"; grip_search / pyvrp (w/t/l): {_compare(top, 'grip_search', 'pyvrp')}; "
        + f"insertion_search / pyvrp: {_compare(top, 'insertion_search', 'pyvrp')}; "
        + f"grip vs ins: {_compare(top, 'grip_search', 'insertion_search')}.",
    ]
    return lines


def _plot_curve(curve: list[tuple[tuple, list]], names: list[str], png_path: Path) -> None:
    """The mean reward of each method against the time limit on the curve instances."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for n in names:
        pts = sorted(
            (k[3], np.mean([g[n]["reward"] for g in gs if n in g])) for k, gs in curve if any(n in g for g in gs)
        )
        ax.plot([p[0] for p in pts], [p[1] for p in pts], marker="o", label=n)
    M, N = curve[0][0][1], curve[0][0][2]
    ax.set_xscale("log")
    ax.set_xlabel("time limit (s)")
    ax.set_ylabel(f"mean reward, {len(curve[0][1])} instances <{M},{N}>")
    ax.set_title("GRIP search mode vs PyVRP (equal wall-clock)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(png_path, dpi=120)
    plt.close(fig)


def summarise(csv_path: Path, md_path: Path, png_path: Path | None, command: str) -> str:
    rows = _rows(csv_path)
    inst = _by_instance(rows)
    cells: dict[tuple, list[dict[str, dict]]] = defaultdict(list)
    for (part, M, N, limit, _), g in inst.items():
        cells[(part, int(M), int(N), limit)].append(g)
    names = list(METHODS)
    lines = [
        "# GRIP search mode against PyVRP at equal wall-clock",
        "",
        f"Command: `{command}`",
        "",
        "Every row through `mssbcr.solve` (checker-measured rewards); for each instance the three methods ran one "
        "after the other in one process (warm-ups before the clocks), on a shared 2-core machine with other "
        "engineers' jobs running (1-minute load average per row in the CSV: "
        f"{min(float(r['load1']) for r in rows):.1f} to {max(float(r['load1']) for r in rows):.1f}).",
        "Ratio = mean over instances of reward / pyvrp's reward; (w/t/l) = instances won / tied / lost against "
        "pyvrp. `grip vs ins` compares grip_search with insertion_search (the learned start's effect).",
        "",
        "| part | size | limit (s) | n | "
        + " | ".join(f"mean {n}" for n in names)
        + " | grip_search / pyvrp (w/t/l) | insertion_search / pyvrp (w/t/l) | grip vs ins (w/t/l) |"
        + " mean wall (s) grip_search |",
        "| --- | --- | ---: | ---: | " + " | ".join("---:" for _ in names) + " | ---: | ---: | ---: | ---: |",
    ]
    order = {"table": 0, "large": 1, "curve": 2, "top": 3}
    for (part, M, N, limit), groups in sorted(cells.items(), key=lambda kv: (order.get(kv[0][0], 9), kv[0][1:])):
        if part == "top":
            continue
        means = []
        for n in names:
            v = [g[n]["reward"] for g in groups if n in g]
            means.append(f"{np.mean(v):.3f}" if v else "n/a")
        walls = [g["grip_search"]["time_s"] for g in groups if "grip_search" in g]
        lines.append(
            f"| {part} | <{M},{N}> | {limit:g} | {len(groups)} | "
            + " | ".join(means)
            + f" | {_compare(groups, 'grip_search', 'pyvrp')} | {_compare(groups, 'insertion_search', 'pyvrp')}"
            + f" | {_compare(groups, 'grip_search', 'insertion_search')} | "
            + (f"{np.mean(walls):.3f}" if walls else "n/a")
            + " |"
        )
    lines += _top_section([g for (part, *_), g in inst.items() if part == "top"], names)
    text = "\n".join(lines) + "\n"
    md_path.write_text(text)
    curve = [(k, gs) for k, gs in cells.items() if k[0] == "curve"]
    if png_path is not None and curve:
        _plot_curve(curve, names, png_path)
    return text


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", nargs="*", default=["5x50", "5x200"], metavar="MxN")
    ap.add_argument("--count", type=int, default=20)
    ap.add_argument("--limit", type=float, default=1.0)
    ap.add_argument("--curve-size", default="5x200", metavar="MxN")
    ap.add_argument("--curve-count", type=int, default=5)
    ap.add_argument("--curve-limits", type=float, nargs="*", default=[0.1, 0.3, 1.0, 3.0, 10.0])
    ap.add_argument("--large-sizes", nargs="*", default=["10x500", "20x1000"], metavar="MxN")
    ap.add_argument("--large-count", type=int, default=5)
    ap.add_argument("--large-limit", type=float, default=10.0)
    ap.add_argument("--top", nargs="*", default=DEFAULT_TOP, help="Chao TOP file names (no .txt)")
    ap.add_argument("--seed", type=int, default=0, help="the solvers' seed (PyVRP's, GRIP's sampling)")
    ap.add_argument("--out", default=str(RESULTS / "grip_search"), help="output stem (.csv, .md, .png)")
    args = ap.parse_args(argv)
    args.sizes = C.parse_sizes(args.sizes, allow_none=True)
    args.large_sizes = C.parse_sizes(args.large_sizes, allow_none=True)
    args.curve_size = C.parse_size(args.curve_size)
    for name in ("count", "curve_count", "large_count", "seed"):
        if getattr(args, name) < 0:
            raise mssbcr.InvalidParameterError(f"--{name.replace('_', '-')} must be >= 0, got {getattr(args, name)}")
    for lim in [args.limit, args.large_limit, *args.curve_limits]:
        if not (math.isfinite(lim) and lim > 0):
            raise mssbcr.InvalidParameterError(f"time limits must be finite and > 0, got {lim}")
    stem = Path(args.out)
    csv_path, md_path, png_path = stem.with_suffix(".csv"), stem.with_suffix(".md"), stem.with_suffix(".png")
    csv_path.parent.mkdir(parents=True, exist_ok=True)
    measure(args, csv_path)
    env = f"OMP_NUM_THREADS={os.environ['OMP_NUM_THREADS']} " if "OMP_NUM_THREADS" in os.environ else ""
    command = env + "python -m " + " ".join(["benchmarks.grip_search", *(sys.argv[1:] if argv is None else argv)])
    print(summarise(csv_path, md_path, png_path, command))
    return 0


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
