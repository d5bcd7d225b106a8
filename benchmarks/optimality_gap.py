"""How far every method is from the exact optimum, on the sizes the exact solvers prove.

Full run (100 instances per size; a few hours on one core)::

    OMP_NUM_THREADS=1 python -m benchmarks.optimality_gap --count 100 --curve-count 10

Reduced run that produced the committed files (10 instances per size, shared 2-core machine, about 10
minutes; GRIP's rows were then redone with the shipped weights by adding ``--redo grip``)::

    OMP_NUM_THREADS=1 python -m benchmarks.optimality_gap --count 10 --exact-time-limit 30 \
        --anytime-limits 0.1,0.3,1 --curve-count 3

The paper's sizes, with branch-and-price as the exact method (committed as ``gap_summary_large.md``)::

    OMP_NUM_THREADS=1 python -m benchmarks.optimality_gap --tag _large --sizes 5x50,10x100 --count 10 \
        --exact bnp --exact-time-limit 120 --anytime-limits 0.3,1,3 --curve-methods ""

Steps (each resumable: results CSVs through :func:`mssbcr.batch.run_batch`, reruns skip finished rows):

1. Instances: :func:`mssbcr.generators.uniform` at ``--sizes`` (default ⟨2,10⟩, ⟨3,15⟩, ⟨3,20⟩), generator
   seeds ``SEED..SEED+count-1``, written once into ``<out>/gap_instances/``.
2. The optimum: every ``--exact`` method (default ``milp,cpsat``) with ``--exact-time-limit`` seconds
   (``gap_exact.csv``). An instance is *proven* if some exact method proves it (status ``optimal``); when
   two prove it, their values must agree (a disagreement is reported in the summary). The exact methods are
   also scored against that optimum (a timed-out one may have a gap). On an instance that none proves, the
   reference is the smallest certified bound of the exact runs: every method's gap to it is an upper bound on
   its true gap, reported in separate tables (the certified tables hold proven instances only).
3. Every ``--methods`` entry with ``--time-limit`` (``gap_methods.csv``): gap = (optimum - R) / optimum
   (:func:`mssbcr.metrics.gap_to_reference`), a run without a solution counting as R = 0.
4. Gap against time: the ``--anytime`` methods (default ``el,ortools,pyvrp``) at each of ``--anytime-limits``
   seconds (one CSV per limit, ``gap_anytime_t<limit>.csv``, since the CSV key has no time limit), and the
   incumbent curves (``Result.incumbents``: seconds and reward of each improving solution) of the
   ``--curve-methods`` (default the exact solvers and the anytime methods) on the first ``--curve-count``
   instances of each size, in ``gap_curves.jsonl`` (one JSON object per run: the results CSV has no column
   for a curve).

Written into ``<out>`` (with ``--tag`` appended to every name): the CSVs and JSONL above,
``gap_summary.md`` (tables: per method mean / median / max gap, share at gap 0, times; per size; against
time), ``gap_distribution.png`` (box plots of gap and time per method, cumulative distribution of the gaps) and
``gap_vs_time.png`` (gap against time limit, and mean incumbent-curve gap against time).
"""

from __future__ import annotations

import argparse
import functools
import json
import math
import os
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

import mssbcr
from benchmarks import _common as C
from mssbcr._atomic import atomic_write_text
from mssbcr.batch import error_message
from mssbcr.metrics import OPTIMALITY_TOL, gap_to_reference

SIZES = [(2, 10), (3, 15), (3, 20)]
METHODS = "insertion,insertion+refine,greedy,greedy+refine,el,ortools,pyvrp,grip"
EXACT = "milp,cpsat"
ANYTIME = "el,ortools,pyvrp"
ANYTIME_LIMITS = "0.1,0.3,1,3"
CURVE_METHODS = "cpsat,milp,ortools,pyvrp,el"

#: A gap at or below this counts as "gap 0" (the solver tolerance of OPTIMAL, relative).
ZERO_GAP = OPTIMALITY_TOL


def _limit_text(limit: float) -> str:
    return f"{limit:g}"


def paths(out: Path, tag: str = "", anytime_limits: Iterable[float] = ()) -> dict[str, Any]:
    """The files this script writes under ``out`` (``anytime``: limit -> CSV)."""
    return {
        "exact": out / f"gap_exact{tag}.csv",
        "methods": out / f"gap_methods{tag}.csv",
        "anytime": {lim: out / f"gap_anytime_t{_limit_text(lim)}{tag}.csv" for lim in anytime_limits},
        "curves": out / f"gap_curves{tag}.jsonl",
        "md": out / f"gap_summary{tag}.md",
        "dist_png": out / f"gap_distribution{tag}.png",
        "time_png": out / f"gap_vs_time{tag}.png",
    }


def anytime_csvs(out: Path, tag: str = "") -> dict[float, Path]:
    """The ``gap_anytime_t<limit><tag>.csv`` files present in ``out``, by limit (for readers such as the
    notebooks, which do not know the limits of the run)."""
    found = {}
    for p in out.glob(f"gap_anytime_t*{tag}.csv"):
        text = p.name[len("gap_anytime_t") : len(p.name) - len(f"{tag}.csv")]
        try:
            found[float(text)] = p
        except ValueError:
            continue
    return dict(sorted(found.items()))


# ---------------------------------------------------------------------------------------------- analysis
def optima(exact_rows: Sequence[dict]) -> tuple[dict[str, float], list[str]]:
    """``({instance: proven optimum}, [disagreement messages])`` from the exact methods' rows.

    Only rows with status ``optimal`` count. When two methods prove an instance with values that differ by more
    than :data:`mssbcr.metrics.OPTIMALITY_TOL` (relative), the instance is left out and a message says so.
    """
    proven: dict[str, list[tuple[str, float]]] = {}
    for r in exact_rows:
        if r["status"] == "optimal" and not r["error"]:
            proven.setdefault(r["instance"], []).append((r["method"], r["reward"]))
    out, bad = {}, []
    for inst, vals in proven.items():
        values = [v for _, v in vals]
        if max(values) - min(values) > OPTIMALITY_TOL * max(1.0, abs(max(values))):
            bad.append(f"{inst}: " + ", ".join(f"{m} proves {v:.10g}" for m, v in vals))
            continue
        out[inst] = max(values)
    return out, bad


def best_bounds(exact_rows: Sequence[dict], opt: dict[str, float]) -> dict[str, float]:
    """``{instance: smallest certified upper bound}`` over the exact methods' rows, for the instances that no
    exact method proved (those in ``opt`` are left out). Only finite bounds of rows without an error count; a
    bound is the backend's own certificate (checked by :func:`mssbcr.solve`), so the smallest is the tightest."""
    out: dict[str, float] = {}
    for r in exact_rows:
        inst = r["instance"]
        if inst in opt or r["error"] or not math.isfinite(r["bound"]):
            continue
        out[inst] = min(out.get(inst, math.inf), float(r["bound"]))
    return out


def gap_records(
    rows: Sequence[dict], opt: dict[str, float], bounds: dict[str, float] | None = None
) -> list[dict[str, Any]]:
    """One record per row on an instance with a reference: ``instance, method, M, N, gap, time_s, status,
    reference``.

    ``reference`` is ``"optimum"`` on a proven instance (``opt``): the gap is the certified gap to the optimum.
    On an instance that only has a bound (``bounds``) it is ``"bound"``: the gap is measured to the smallest
    certified upper bound, so it is an upper bound on the true gap. Rows with an error are left out; a row
    without a solution (``no_solution``) has R = 0, so gap 1.
    """
    bounds = bounds or {}
    out = []
    for r in rows:
        inst = r["instance"]
        if r["error"] or (inst not in opt and inst not in bounds):
            continue
        proven = inst in opt
        reward = r["reward"] if math.isfinite(r["reward"]) else 0.0
        out.append(
            {
                "instance": inst,
                "method": r["method"],
                "M": int(r["num_agents"]),
                "N": int(r["num_nodes"]),
                "gap": gap_to_reference(reward, opt[inst] if proven else bounds[inst]),
                "time_s": r["time_s"],
                "status": r["status"],
                "reference": "optimum" if proven else "bound",
            }
        )
    return out


def summarize(records: Sequence[dict], by: Sequence[str] = ("method",)) -> dict[tuple, dict[str, float]]:
    """Per group of ``by`` fields: ``n``, ``mean``, ``median``, ``max`` gap, ``zero`` (share with gap at most
    :data:`ZERO_GAP`), ``time_mean``, ``time_median``, ``optimal`` (share with status optimal)."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(tuple(r[k] for k in by), []).append(r)
    out = {}
    for key, rs in groups.items():
        g = np.array([r["gap"] for r in rs])
        t = np.array([r["time_s"] for r in rs])
        out[key] = {
            "n": len(rs),
            "mean": float(g.mean()),
            "median": float(np.median(g)),
            "max": float(g.max()),
            "zero": float(np.mean(g <= ZERO_GAP)),
            "time_mean": float(t.mean()),
            "time_median": float(np.median(t)),
            "optimal": float(np.mean([r["status"] == "optimal" for r in rs])),
        }
    return out


def read_curves(path: Path) -> list[dict[str, Any]]:
    """The incumbent-curve records of ``gap_curves.jsonl`` (a cut last line is ignored)."""
    if not path.exists():
        return []
    out = []
    for line in path.read_text().splitlines():
        if line.strip():
            try:
                out.append(json.loads(line))
            except json.JSONDecodeError:
                continue  # a line cut by a killed run
    return out


def curve_gaps(curves: Sequence[dict], opt: dict[str, float], grid: np.ndarray) -> dict[str, np.ndarray]:
    """``method -> mean gap at each time of grid`` over the curve runs on proven instances.

    At time t a run's gap is that of its best incumbent found by t (gap 1 before its first), as long as
    ``t`` is within its time limit (afterwards its final solution's gap).
    """
    per: dict[str, list[np.ndarray]] = {}
    for c in curves:
        if c.get("error") or c["instance"] not in opt:
            continue
        best = opt[c["instance"]]
        g = np.ones_like(grid)
        for t, v in sorted(c["incumbents"]):
            g[grid >= t] = np.minimum(g[grid >= t], gap_to_reference(v, best))
        if c.get("reward") is not None:
            final = gap_to_reference(c["reward"], best)
            g[grid >= c["time_s"]] = np.minimum(g[grid >= c["time_s"]], final)
        per.setdefault(c["method"], []).append(g)
    return {m: np.mean(gs, axis=0) for m, gs in sorted(per.items())}


def load_study(out: Path, tag: str = "") -> dict[str, Any]:
    """Everything a reader needs from a finished (or partial) study in ``out``: the rows of every CSV, the
    optima, the best bounds of the unproven instances, the gap records of the methods (each with its
    ``reference``), per anytime limit, and the curves (for the notebooks)."""
    exact_rows = C.load_rows(out / f"gap_exact{tag}.csv")
    opt, bad = optima(exact_rows)
    bounds = best_bounds(exact_rows, opt)
    method_rows = C.load_rows(out / f"gap_methods{tag}.csv")
    anytime = {lim: gap_records(C.load_rows(p), opt, bounds) for lim, p in anytime_csvs(out, tag).items()}
    return {
        "optima": opt,
        "bounds": bounds,
        "disagreements": bad,
        "exact_rows": exact_rows,
        "records": gap_records([*exact_rows, *method_rows], opt, bounds),
        "anytime": anytime,
        "curves": read_curves(out / f"gap_curves{tag}.jsonl"),
        "instances": sorted({r["instance"] for r in exact_rows}),
    }


# ---------------------------------------------------------------------------------------------- curves
def run_curves(
    instances: Sequence[C.InstanceFile], runs: Sequence[C.MethodRun], path: Path, limits: dict[str, float], log=print
) -> int:
    """Solve each instance with each method directly (:func:`mssbcr.solve`) and append one JSON line per run
    with its incumbents to ``path``, skipping the (instance, method, time limit) already there. Returns the
    number of runs made."""
    done = {(c["instance"], c["method"], c["time_limit"]) for c in read_curves(path) if not c.get("error")}
    made = 0
    path.parent.mkdir(parents=True, exist_ok=True)
    for f in instances:
        inst = None
        for run in runs:
            lim = limits[run.name]
            if (f.path, run.name, lim) in done:
                continue
            inst = inst or mssbcr.read_instance(f.file)
            rec: dict[str, Any] = {"instance": f.path, "method": run.name, "time_limit": lim}
            t0 = time.perf_counter()
            try:
                res = mssbcr.solve(inst, run.method, time_limit=lim, seed=0, refine=run.refine)
                rec.update(
                    status=str(res.status),
                    reward=res.reward if res.solution is not None else None,
                    bound=res.bound,
                    time_s=res.runtime,
                    incumbents=[list(p) for p in res.incumbents],
                    error="",
                )
            except mssbcr.MssbcrError as exc:
                rec.update(
                    status="",
                    reward=None,
                    bound=None,
                    time_s=time.perf_counter() - t0,
                    incumbents=[],
                    error=error_message(exc),
                )
                log(f"curve {run.name} on {f.path} failed: {rec['error']}")
            with path.open("a") as fh:
                fh.write(json.dumps(rec) + "\n")
                fh.flush()
                os.fsync(fh.fileno())
            made += 1
    return made


def redo_curves(path: Path, text: str) -> None:
    """``--redo`` for the curves file: drop the lines of those methods (rewritten atomically)."""
    names = {n.strip() for n in text.split(",") if n.strip()}
    if not names or not path.exists():
        return
    kept = [c for c in read_curves(path) if c["method"] not in names]
    atomic_write_text(path, "".join(json.dumps(c) + "\n" for c in kept))


# ---------------------------------------------------------------------------------------------- output
def plot_distribution(records: Sequence[dict], methods: Sequence[str], path: Path) -> Path:
    """Box plots of the gap and of the time per method, and the cumulative distribution of the gaps."""
    from mssbcr.plotting import agent_colors

    present = [m for m in methods if any(r["method"] == m for r in records)]
    fig, axes = C.new_figure(1, 3, 17.0, 5.0)
    gaps = [[100 * r["gap"] for r in records if r["method"] == m] for m in present]
    times = [[max(r["time_s"], 1e-4) for r in records if r["method"] == m] for m in present]
    ax = axes[0, 0]
    if present:
        ax.boxplot(gaps, tick_labels=present, showmeans=True)
    ax.set_ylabel("gap to the optimum (%)")
    ax.set_title("gap per method (triangle: mean)")
    ax.tick_params(axis="x", rotation=45, labelsize=8)
    ax.grid(alpha=0.3, axis="y")
    ax = axes[0, 1]
    if present:
        ax.boxplot(times, tick_labels=present)
    ax.set_yscale("log")
    ax.set_ylabel("wall time per instance (s)")
    ax.set_title("time per method")
    ax.tick_params(axis="x", rotation=45, labelsize=8)
    ax.grid(alpha=0.3, axis="y")
    ax = axes[0, 2]
    colors = agent_colors(max(1, len(present)))
    for k, (m, g) in enumerate(zip(present, gaps, strict=True)):
        xs = np.sort(np.maximum(np.asarray(g), 0.0))
        ax.step(
            np.concatenate([[0.0], xs]),
            np.arange(xs.size + 1) / xs.size,
            where="post",
            color=colors[k],
            linewidth=1.4,
            label=m,
        )
    ax.set_xlabel("gap to the optimum (%)")
    ax.set_ylabel("share of instances with at most this gap")
    ax.set_title("distribution of gaps (cumulative)")
    ax.grid(alpha=0.3)
    if present:
        ax.legend(fontsize=7, loc="lower right")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def _log_axes(ax: Any, xlabel: str, ylabel: str, title: str, legend: bool) -> None:
    """A log-x panel's labels, title and grid (and a small legend)."""
    ax.set_xscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.grid(alpha=0.3)
    if legend:
        ax.legend(fontsize=7)


def plot_vs_time(anytime: dict[float, list[dict]], curves: dict[str, np.ndarray], grid: np.ndarray, path: Path) -> Path:
    """Left: mean gap against the time limit of the anytime methods; right: mean incumbent-curve gap."""
    fig, axes = C.new_figure(1, 2, 12.0, 4.6)
    ax = axes[0, 0]
    methods = sorted({r["method"] for recs in anytime.values() for r in recs})
    for m in methods:
        xs, ys, meds = [], [], []
        for lim, recs in sorted(anytime.items()):
            g = [r["gap"] for r in recs if r["method"] == m]
            if g:
                xs.append(lim)
                ys.append(100 * float(np.mean(g)))
                meds.append(100 * float(np.median(g)))
        line = ax.plot(xs, ys, marker="o", label=f"{m} (mean)")[0]
        ax.plot(xs, meds, marker="x", linestyle="--", color=line.get_color(), label=f"{m} (median)")
    _log_axes(ax, "time limit (s)", "gap to the optimum (%)", "anytime methods at several time limits", bool(methods))
    ax = axes[0, 1]
    for m, g in curves.items():
        ax.step(grid, 100 * g, where="post", label=m)
    _log_axes(
        ax,
        "seconds since start",
        "mean gap of the best incumbent (%)",
        "incumbent curves (Result.incumbents)",
        bool(curves),
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=120)
    return path


def summary_markdown(
    study: dict[str, Any],
    methods: Sequence[str],
    command: str,
    files: dict[str, Any],
    grid: np.ndarray,
    curve_means: dict[str, np.ndarray],
    num_instances: int,
) -> str:
    """``gap_summary<tag>.md``: the head, the exact methods, the gaps per method and size (certified, then to
    the bound), the anytime methods, the incumbent curves and the failed runs."""
    opt = study["optima"]
    bounds = study.get("bounds", {})
    every = study["records"]
    recs = [r for r in every if r.get("reference", "optimum") == "optimum"]  # certified gaps only
    lines = [
        "# Optimality gap: every method against the exact optimum",
        "",
        f"Uniform instances (`mssbcr.generators.uniform`); {len(opt)} of {num_instances} proven optimal by an "
        "exact method. Gap = (optimum − R) / optimum (`mssbcr.metrics.gap_to_reference`), a certified gap; "
        f"`gap 0` = share of instances with gap ≤ {ZERO_GAP:g}; `optimal` = share where the method itself "
        "reports a proof; times are wall seconds per instance on one core of a shared machine."
        + (
            f" On the {len(bounds)} instances that no exact method proved, the reference is the smallest "
            "certified upper bound of the exact runs: the gap to it is an upper bound on the true gap, reported "
            "in its own tables, never mixed into the certified ones."
            if bounds
            else ""
        ),
        "",
        f"Command: `{command}`",
        "",
        f"Figures: `{files['dist_png'].name}`, `{files['time_png'].name}`.",
        "",
    ]
    if study["disagreements"]:
        lines += ["**Exact methods disagree** (instances left out):", ""]
        lines += [f"- {d}" for d in study["disagreements"]] + [""]
    lines += _exact_section(study)
    summ = summarize(recs)
    order = list(dict.fromkeys(m for m in [*methods, *sorted({r["method"] for r in recs})] if (m,) in summ))
    lines += _method_sections(recs, summ, order)
    lines += _bound_tables(every, order)
    if study["anytime"]:
        lines += _anytime_section(study["anytime"], bool(bounds))
    if curve_means:
        lines += _curves_section(study, grid, curve_means)
    lines += C.errors_section([*study["exact_rows"], *C.load_rows(files["methods"])])
    return "\n".join(lines) + "\n"


def _exact_section(study: dict[str, Any]) -> list[str]:
    """The exact methods' share proven, own certified gap and time per size, and the proven instances per size."""
    per_size: dict[tuple, int] = {}
    for inst in study["optima"]:
        for r in study["exact_rows"]:
            if r["instance"] == inst:
                per_size[(int(r["num_agents"]), int(r["num_nodes"]))] = (
                    per_size.get((int(r["num_agents"]), int(r["num_nodes"])), 0) + 1
                )
                break
    exact_ok = [
        {
            "method": r["method"],
            "M": int(r["num_agents"]),
            "N": int(r["num_nodes"]),
            "gap": r["gap"] if math.isfinite(r["gap"]) else 1.0,
            "time_s": r["time_s"],
            "status": r["status"],
        }
        for r in study["exact_rows"]
        if not r["error"]
    ]
    exact_table = [
        [
            key[0],
            f"⟨{key[1]},{key[2]}⟩",
            s["n"],
            f"{100 * s['optimal']:.0f}%",
            C.fmt(100 * s["mean"], 2),
            C.fmt(100 * s["max"], 2),
            C.fmt(s["time_mean"], 2),
            C.fmt(s["time_median"], 2),
        ]
        for key, s in sorted(summarize(exact_ok, ("method", "M", "N")).items())
    ]
    lines = [
        "## Exact methods: share proven, own certified gap and time",
        "",
        "`own gap`: the method's certified gap (bound − value) / bound at the end of its run (100 % without a bound).",
        "",
    ]
    lines += C.md_table(
        ["method", "size", "instances", "proven", "mean own gap %", "max own gap %", "mean time", "median time"],
        exact_table,
        "llrrrrrr",
    )
    return [
        *lines,
        "",
        "Proven instances per size: " + ", ".join(f"⟨{m},{n}⟩ {c}" for (m, n), c in sorted(per_size.items())) + ".",
        "",
    ]


def _method_sections(recs: list[dict], summ: dict[tuple, dict], order: list[str]) -> list[str]:
    """The certified gap per method over all sizes (``summ``, :func:`summarize` of ``recs``), then per size."""
    table = [
        [
            m,
            summ[(m,)]["n"],
            C.fmt(100 * summ[(m,)]["mean"], 2),
            C.fmt(100 * summ[(m,)]["median"], 2),
            C.fmt(100 * summ[(m,)]["max"], 2),
            f"{100 * summ[(m,)]['zero']:.0f}%",
            C.fmt(summ[(m,)]["time_mean"], 3),
            C.fmt(summ[(m,)]["time_median"], 3),
        ]
        for m in order
    ]
    lines = ["## Gap per method (all sizes)", ""]
    lines += C.md_table(
        ["method", "n", "mean gap %", "median gap %", "max gap %", "gap 0", "mean time", "median time"], table
    )
    lines.append("")
    by_size = summarize(recs, ("method", "M", "N"))
    sizes = sorted({(k[1], k[2]) for k in by_size})
    table = [
        [m, *(C.fmt(100 * by_size[(m, *s)]["mean"], 2) if (m, *s) in by_size else "" for s in sizes)] for m in order
    ]
    lines += ["## Mean gap % per size", ""]
    lines += C.md_table(["method", *(f"⟨{a},{b}⟩" for a, b in sizes)], table)
    return [*lines, ""]


def _anytime_section(anytime: dict[float, list[dict]], on_bounds: bool) -> list[str]:
    """Mean / median gap and the share at gap 0 of each anytime method at each time limit (over every instance,
    to the bound where unproven, when ``on_bounds``)."""
    lims = sorted(anytime)
    table = []
    for m in sorted({r["method"] for v in anytime.values() for r in v}):
        cells = [m]
        for lim in lims:
            s = summarize(
                [
                    r
                    for r in anytime[lim]
                    if r["method"] == m and (on_bounds or r.get("reference", "optimum") == "optimum")
                ]
            ).get((m,))
            cells.append(
                ""
                if s is None
                else f"{C.fmt(100 * s['mean'], 2)} / {C.fmt(100 * s['median'], 2)} / {100 * s['zero']:.0f}%"
            )
        table.append(cells)
    lines = [
        "## Anytime methods at several time limits",
        "",
        "Each cell: mean gap % / median gap % / share at gap 0"
        + (
            ", over every instance: to the optimum where proven, else to the best bound (so an upper bound on the gap)."
            if on_bounds
            else "."
        ),
        "",
    ]
    lines += C.md_table(["method", *(f"{_limit_text(lim)} s" for lim in lims)], table)
    return [*lines, ""]


def _curves_section(study: dict[str, Any], grid: np.ndarray, curve_means: dict[str, np.ndarray]) -> list[str]:
    """The incumbent curves' mean gap at a few times, with the runs that recorded no incumbent."""
    opt = study["optima"]
    marks = [t for t in (0.01, 0.1, 1.0, 10.0, 60.0) if t <= grid[-1]]
    idx = [int(np.searchsorted(grid, t, side="right") - 1) for t in marks]
    n_curves = {
        m: sum(1 for c in study["curves"] if c["method"] == m and not c.get("error") and c["instance"] in opt)
        for m in curve_means
    }
    bare = {
        m: sum(
            1
            for c in study["curves"]
            if c["method"] == m and not c.get("error") and c["instance"] in opt and not c["incumbents"]
        )
        for m in curve_means
    }
    table = [[m, n_curves[m], bare[m], *(C.fmt(100 * g[i], 2) for i in idx)] for m, g in curve_means.items()]
    lines = [
        "## Incumbent curves: mean gap % of the best solution found by time t",
        "",
        "`no incumbents`: runs whose `Result.incumbents` is empty; their solution counts only from the "
        "end of the run (so an early solution the backend did not record shows as gap 100 % until then).",
        "",
    ]
    lines += C.md_table(["method", "runs", "no incumbents", *(f"t = {t:g} s" for t in marks)], table)
    return [*lines, ""]


def _gap_cell(cell: dict | None) -> str:
    """``mean / max (n)`` of one method and size, in percent; empty without rows."""
    if cell is None:
        return ""
    return f"{C.fmt(100 * cell['mean'], 2)} / {C.fmt(100 * cell['max'], 2)} ({cell['n']})"


def _bound_tables(records: Sequence[dict], order: Sequence[str]) -> list[str]:
    """Markdown for the sizes where some instance has only a bound: the gap to the best bound per method and
    size (an upper bound on the true gap), and the same over every instance (optimum where proven)."""
    on_bound = [r for r in records if r.get("reference") == "bound"]
    if not on_bound:
        return []
    lines = [
        "## Gap to the best certified bound, where no exact method proved the optimum",
        "",
        "Gap = (bound − R) / bound ≥ the true gap. Cells: mean / max gap % over those instances (n).",
        "",
    ]
    by = summarize(on_bound, ("method", "M", "N"))
    sizes = sorted({(k[1], k[2]) for k in by})
    present = [m for m in order if any((m, *sz) in by for sz in sizes)]
    lines += C.md_table(
        ["method", *(f"⟨{a},{b}⟩" for a, b in sizes)],
        [
            [
                m,
                *(_gap_cell(by.get((m, *sz))) for sz in sizes),
            ]
            for m in present
        ],
    )
    lines.append("")
    every = summarize(records, ("method", "M", "N"))
    lines += [
        "## Mean gap % per size, every instance",
        "",
        "To the optimum where proven, else to the best bound (an upper bound on the gap at those sizes).",
        "",
    ]
    lines += C.md_table(
        ["method", *(f"⟨{a},{b}⟩" for a, b in sizes)],
        [[m, *(C.fmt(100 * every[(m, *sz)]["mean"], 2) if (m, *sz) in every else "" for sz in sizes)] for m in present],
    )
    lines.append("")
    return lines


def _parser() -> argparse.ArgumentParser:
    """The command-line options: the common ones and the exact, anytime and curve steps'."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    C.add_common_options(ap, methods=METHODS, count=100)
    ap.add_argument("--sizes", default=",".join(f"{m}x{n}" for m, n in SIZES), help="comma-separated MxN")
    ap.add_argument("--exact", default=EXACT, help=f"exact methods that give the optimum (default: {EXACT})")
    ap.add_argument("--exact-time-limit", type=float, default=60.0, help="seconds per exact run (default 60)")
    ap.add_argument("--anytime", default=ANYTIME, help=f"methods run at every --anytime-limits (default: {ANYTIME})")
    ap.add_argument("--anytime-limits", default=ANYTIME_LIMITS, help=f"seconds (default: {ANYTIME_LIMITS})")
    ap.add_argument(
        "--curve-methods",
        default=CURVE_METHODS,
        help=f"methods whose incumbent curves are recorded (default: {CURVE_METHODS}); '' for none",
    )
    ap.add_argument("--curve-count", type=int, default=5, help="instances per size with curves (default 5)")
    return ap


def _run_results(
    args: argparse.Namespace,
    instances: Sequence[C.InstanceFile],
    files: dict[str, Any],
    exact: Sequence[C.MethodRun],
    runs: Sequence[C.MethodRun],
    anytime: Sequence[C.MethodRun],
    limits: Sequence[float],
) -> None:
    """Steps 2 to 4 of the module docstring, up to the curves: the exact runs, the methods, and the anytime
    methods at each limit, each into its results CSV (``--redo`` applied first)."""
    progress = not args.no_progress
    redo_curves(files["curves"], args.redo)
    redone = C.redo([files["exact"], files["methods"], *files["anytime"].values()], args.redo)
    C.check_settings(files["exact"], {f"time_limit[{r.name}]": args.exact_time_limit for r in exact}, forget=redone)
    run = functools.partial(C.run_methods, instances, root=args.out, jobs=args.jobs, progress=progress)
    run(exact, files["exact"], limit=lambda r, n: args.exact_time_limit)
    C.check_settings(
        files["methods"],
        {
            **{
                f"time_limit[{r.name}]": args.exact_time_limit if r.exact else args.time_limit
                for r in runs
                if r.anytime
            },
            **C.weights_settings(runs),
        },
        forget=redone,
    )
    run(
        runs,
        files["methods"],
        limit=lambda r, n: args.exact_time_limit if r.exact else C.time_limit_for(r, n, args.time_limit),
    )
    for lim in limits:
        run(anytime, files["anytime"][lim], limit=lambda r, n, lim=lim: lim)


def _run_curve_step(
    args: argparse.Namespace,
    instances: Sequence[C.InstanceFile],
    path: Path,
    curve_runs: Sequence[C.MethodRun],
    limits: Sequence[float],
) -> None:
    """The incumbent curves of ``curve_runs`` on the first ``--curve-count`` instances of each size."""
    if not curve_runs:
        return
    curve_limits = {r.name: args.exact_time_limit if r.exact else max(limits) for r in curve_runs}
    chosen = [f for f in instances if f.seed < args.seed + args.curve_count]
    C.warm_up(curve_runs)  # imports and compilation out of the first curve's clock
    made = run_curves(chosen, curve_runs, path, curve_limits)
    print(f"{made} incumbent curve run(s) added to {path}")


def _study_of(out: Path, tag: str, instances: Sequence[C.InstanceFile], limits: Sequence[float]) -> dict[str, Any]:
    """:func:`load_study` restricted to this run's ``instances`` and anytime ``limits``."""
    keep = {f.path for f in instances}
    study = load_study(out, tag)
    study["exact_rows"] = [r for r in study["exact_rows"] if r["instance"] in keep]
    study["records"] = [r for r in study["records"] if r["instance"] in keep]
    study["anytime"] = {
        lim: [r for r in recs if r["instance"] in keep] for lim, recs in study["anytime"].items() if lim in limits
    }
    study["curves"] = [c for c in study["curves"] if c["instance"] in keep]
    study["optima"] = {k: v for k, v in study["optima"].items() if k in keep}
    study["bounds"] = {k: v for k, v in study["bounds"].items() if k in keep}
    return study


def main(argv: list[str] | None = None) -> int:
    args = C.parse_args(_parser(), argv)
    runs = C.parse_methods(args.methods)
    exact = C.parse_methods(args.exact)
    anytime = C.parse_methods(args.anytime)
    curve_runs = C.parse_methods(args.curve_methods) if args.curve_methods.strip() else []
    sizes = C.parse_sizes(args.sizes)
    limits = C.parse_floats(args.anytime_limits, "--anytime-limits")
    if not (math.isfinite(args.exact_time_limit) and args.exact_time_limit > 0):
        raise mssbcr.InvalidParameterError(f"--exact-time-limit must be finite and > 0, got {args.exact_time_limit}")
    files = paths(args.out, args.tag, limits)
    instances = C.ensure_instances(args.out, "gap_instances", "uniform", sizes, args.count, args.seed)

    _run_results(args, instances, files, exact, runs, anytime, limits)
    _run_curve_step(args, instances, files["curves"], curve_runs, limits)

    study = _study_of(args.out, args.tag, instances, limits)
    grid = np.geomspace(1e-3, max([args.exact_time_limit, *limits]), 400)
    curve_means = curve_gaps(study["curves"], study["optima"], grid)
    names = [r.name for r in [*exact, *runs]]
    plot_distribution([r for r in study["records"] if r["reference"] == "optimum"], names, files["dist_png"])
    plot_vs_time(study["anytime"], curve_means, grid, files["time_png"])
    md = summary_markdown(
        study, names, C.command_line("optimality_gap", argv), files, grid, curve_means, len(instances)
    )
    return C.report(md, files["md"], files["md"], files["dist_png"], files["time_png"])


if __name__ == "__main__":
    raise SystemExit(C.run_cli(main))
