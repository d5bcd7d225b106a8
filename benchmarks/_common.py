"""Shared pieces of the experiment scripts (table2_cities, fig1_scaling, fig2_routes, optimality_gap,
baselines_table1, grip_table1, grip_ablation).

Every script follows the same path, so that reruns resume and every number comes from the checker:

1. :func:`ensure_instances` writes the instance set as ``mssbcr.instance.v1`` JSON (a file is generated only
   when it is missing, so a rerun reuses the set and the CSV keys stay the same);
2. :func:`run_methods` runs each method with :func:`mssbcr.batch.make_tasks` and :func:`mssbcr.batch.run_batch`
   into one results CSV (rows already there are skipped, error rows are retried);
3. :func:`load_rows` reads the CSV back (:func:`mssbcr.read_results`), keeps the rows of the instances of this
   run and converts the numbers, and the script summarises them in markdown (:func:`md_table`).

The results CSV's key is ``(instance, method, seed, time_limit, params)`` (:func:`mssbcr.csvio.row_key`). The
settings that change a row's value outside that key (generator options, a fingerprint of GRIP's weights) are
kept beside the CSV in ``<csv>.settings.json``, and :func:`mssbcr.csvio.check_settings` refuses to resume a CSV
made with other settings (pass another ``--tag``, ``--redo`` the methods, or delete the CSV).

Method names on the command line are registry names, optionally with ``+refine`` (``insertion+refine`` runs
``insertion`` and then the ``refine`` local search, as ``mssbcr.solve(..., refine=True)``). A script that
compares several parameter sets of one method (GRIP's stages, pruning, checkpoints, inference options) makes
each a :func:`variant`: a ``(label, method, params)`` triple whose label is the CSV's ``method`` text (the
batch key), with its parameters recorded by :func:`params_settings`.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import re
import warnings
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

import mssbcr
from mssbcr import registry
from mssbcr._atomic import atomic_path
from mssbcr.batch import BatchSummary, LocalExecutor, Task, error_message, make_tasks, record_method, run_batch
from mssbcr.csvio import check_settings, drop_method_rows
from mssbcr.exceptions import InvalidParameterError, MssbcrError
from mssbcr.params import check_int

#: Default output folder of the scripts.
RESULTS = Path(__file__).resolve().parent / "results"
#: The Chao et al. (1996) TOP files shipped with the repository.
TOP_DIR = Path(__file__).resolve().parent.parent / "instances" / "top" / "chao1996"

#: Numeric columns of the results CSV converted by :func:`load_rows` (empty text becomes ``nan``).
NUMERIC = ("reward", "length", "rpcb", "vlp", "bound", "gap", "time_s", "num_nodes", "num_agents", "num_visited")


# ---------------------------------------------------------------------------------------------- parsing
@dataclass(frozen=True)
class MethodRun:
    """One entry of ``--methods``: a registry ``method``, with or without ``refine`` afterwards, and, for a
    variant (several parameter sets of one method, e.g. GRIP's stages), its ``label`` and ``params``.

    ``name`` is the text of the CSV's ``method`` column (``greedy``, ``greedy+refine``, or the ``label``).
    """

    method: str
    refine: bool
    label: str | None = None
    params: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.method, str) or not self.method:
            raise InvalidParameterError(f"MethodRun.method must be a non-empty string, got {self.method!r}")
        if self.label is not None and (not isinstance(self.label, str) or not self.label.strip()):
            raise InvalidParameterError(f"MethodRun.label must be None or a non-empty string, got {self.label!r}")
        if not isinstance(self.params, dict):
            raise InvalidParameterError(f"MethodRun.params must be a dict, got {self.params!r}")

    @property
    def name(self) -> str:
        return self.label if self.label is not None else record_method(self.method, self.refine)

    @property
    def spec(self) -> registry.MethodSpec:
        return registry.get(self.method)

    @property
    def anytime(self) -> bool:
        return self.spec.anytime

    @property
    def exact(self) -> bool:
        return self.spec.exact


def parse_methods(text: str | Sequence[str]) -> list[MethodRun]:
    """``"greedy,insertion+refine,bnp[ng_size=0;smoothing=0.3]"`` -> method runs, in order, each once.

    The one method syntax of the scripts: comma-separated registry names, each optionally with ``+refine``
    (the ``refine`` local search afterwards) or with parameters in brackets, ``;``-separated ``KEY=VALUE``
    (values read as ``mssbcr solve --param`` reads them: a JSON literal, else text); an entry with parameters
    is a labelled run whose label (the CSV's ``method`` text) is the entry as written. A sequence of such
    texts (``--methods a b`` as well as ``--methods a,b``) is read as one list.

    Unknown names raise :class:`mssbcr.UnknownMethodError` (listing the registered ones). Methods whose
    dependencies are missing are kept: their runs become error rows naming the pip extra.
    """
    from mssbcr.cli import parse_params

    items = [text] if isinstance(text, str) else list(text)
    out: dict[str, MethodRun] = {}
    for item in (m.group(0).strip() for part in items for m in re.finditer(r"[^,\[\]]+(?:\[[^\]]*\])?", part)):
        if not item:
            continue
        name, bracket, rest = item.partition("[")
        base, plus, suffix = name.strip().partition("+")
        if plus and suffix != "refine":
            raise InvalidParameterError(f"method {item!r}: the only suffix is '+refine', got '+{suffix}'")
        registry.get(base)  # raises UnknownMethodError with the list of methods
        if bracket:
            params = parse_params([kv for kv in rest.removesuffix("]").split(";") if kv.strip()])
            run = MethodRun(base, bool(plus), item, params)
        else:
            run = MethodRun(base, bool(plus))
        out.setdefault(run.name, run)
    if not out:
        raise InvalidParameterError(f"--methods must name at least one method, got {text!r}")
    return list(out.values())


def split_names(values: str | Sequence[str]) -> list[str]:
    """``"a,b"`` or ``["a", "b,c"]`` -> ``["a", "b", "c"]``: a comma-separated list (the scripts' one list syntax),
    also given as several words; empty items dropped."""
    items = [values] if isinstance(values, str) else list(values)
    return [n.strip() for part in items for n in part.split(",") if n.strip()]


def variant(label: str, method: str, params: dict | None = None) -> MethodRun:
    """A labelled run of ``method`` with ``params`` (a ``(label, method, params)`` triple); ``params`` may
    hold ``refine`` (run the ``refine`` local search afterwards, as ``solve(..., refine=True)``). The
    method must be registered (:class:`mssbcr.UnknownMethodError`)."""
    registry.get(method)
    p = dict(params or {})
    refine = p.pop("refine", False)
    if not isinstance(refine, bool):
        raise InvalidParameterError(f"variant {label!r}: refine must be True or False, got {refine!r}")
    return MethodRun(method, refine, label, p)


def parse_size(text: str) -> tuple[int, int]:
    """``"5x50"`` (or ``"<5,50>"``, ``"⟨5,50⟩"``, as the summaries print sizes) -> ``(5, 50)``: M agents x N nodes,
    both >= 1. The one size parser of the scripts."""
    item = text.strip().lower()
    if item[:1] in "<⟨" and item[-1:] in ">⟩":
        item = item[1:-1].replace(",", "x")
    m, sep, n = item.partition("x")
    try:
        size = (int(m), int(n))
    except ValueError:
        raise InvalidParameterError(f"size {text.strip()!r} must be MxN, e.g. 5x50") from None
    if not sep or size[0] < 1 or size[1] < 1:
        raise InvalidParameterError(f"size {text.strip()!r} must be MxN with M >= 1 and N >= 1")
    return size


def parse_sizes(text: str | Sequence[str], *, allow_none: bool = False) -> list[tuple[int, int]]:
    """``"5x50,10x100"`` (or ``["5x50", "10x100"]``) -> ``[(5, 50), (10, 100)]``, each once, in order
    (:func:`parse_size`); an empty list is refused unless ``allow_none``."""
    out = dict.fromkeys(parse_size(item) for item in split_names(text))
    if not out and not allow_none:
        raise InvalidParameterError(f"sizes must hold at least one MxN, got {text!r}")
    return list(out)


def parse_floats(text: str, label: str) -> list[float]:
    """``"0.1,1,3"`` -> ``[0.1, 1.0, 3.0]``: positive finite numbers, each once, sorted."""
    out = set()
    for raw in text.split(","):
        if not raw.strip():
            continue
        out.add(
            _positive(
                raw,
                f"{label}: {raw.strip()!r} is not a number",
                lambda v: f"{label}: values must be finite and > 0, got {v}",
            )
        )
    if not out:
        raise InvalidParameterError(f"{label} must hold at least one number, got {text!r}")
    return sorted(out)


def top_files(sets: Iterable[int], every: int, folder: Path = TOP_DIR) -> list[Path]:
    """Chao TOP files of the given sets in ``folder`` (every ``every``-th in sorted order)."""
    return sorted(p for s in sets for p in folder.glob(f"p{s}.*.txt"))[::every]


def time_limit_for(run: MethodRun, num_nodes: int, setting: str) -> float | None:
    """The time limit given to ``run`` on instances of ``num_nodes`` nodes.

    ``setting`` is the ``--time-limit`` text: ``auto`` gives the anytime methods (``el``, ``ortools``,
    ``pyvrp``, the exact solvers) ``0.01 * N`` seconds, at least 0.1 s, as the Table 1 baselines do, and the
    others none (they run to completion); ``none`` gives nobody a limit (anytime methods then use their own
    default stopping rule); a number gives that many seconds to the anytime methods only.
    """
    if not run.anytime:
        return None
    if setting == "auto":
        return max(0.1, 0.01 * num_nodes)
    if setting == "none":
        return None
    return _positive(
        setting,
        f"--time-limit must be 'auto', 'none' or seconds, got {setting!r}",
        lambda v: f"--time-limit must be finite and > 0, got {setting!r}",
    )


def _positive(text: str, not_a_number: str, not_positive: Callable[[float], str]) -> float:
    """``float(text)``, finite and > 0; otherwise :class:`InvalidParameterError` with the sentence given."""
    try:
        v = float(text)
    except ValueError:
        raise InvalidParameterError(not_a_number) from None
    if not (math.isfinite(v) and v > 0):
        raise InvalidParameterError(not_positive(v))
    return v


def add_common_options(ap: argparse.ArgumentParser, *, methods: str, count: int, out: Path = RESULTS) -> None:
    """``--methods --count --seed --time-limit --jobs --out --tag --no-progress`` (the same in every script)."""
    ap.add_argument(
        "--methods", default=methods, help=f"comma-separated registry names, '+refine' allowed (default: {methods})"
    )
    ap.add_argument("--count", type=int, default=count, help=f"instances per size (default: {count})")
    ap.add_argument(
        "--seed",
        type=int,
        default=0,
        help="the k-th instance of a size uses generator seed SEED+k; every method gets seed 0",
    )
    ap.add_argument(
        "--time-limit",
        default="auto",
        help="'auto' (anytime methods get 0.01 s per node, at least 0.1 s), 'none', or seconds",
    )
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--out", type=Path, default=out, help=f"output folder (default: {out})")
    ap.add_argument("--tag", default="", help="suffix of the output file names, for another configuration")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_redo_option(ap)


def add_stem_options(ap: argparse.ArgumentParser, stem: str) -> None:
    """``--out STEM --out-dir FOLDER --jobs --no-progress --redo`` of the Table 1 / Table 3 GRIP scripts (files
    ``<out-dir>/<out>_records.csv`` and ``<out-dir>/<out>.md``)."""
    ap.add_argument("--out", default=stem, help="stem of the output files (<out>_records.csv, <out>.md)")
    ap.add_argument("--out-dir", type=Path, default=RESULTS, help=f"output folder (default: {RESULTS})")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes (default 1)")
    ap.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_redo_option(ap)


def add_redo_option(ap: argparse.ArgumentParser) -> None:
    """``--redo``: methods whose existing rows are removed first, so they run again."""
    ap.add_argument(
        "--redo",
        default="",
        help="comma-separated methods whose rows are removed from the CSVs "
        "first and rerun (e.g. grip after new weights)",
    )


def redo(csv_paths: Iterable[Path], text: str, log: Callable[[str], None] = print) -> list[str]:
    """Apply ``--redo`` to every CSV of a script; returns the method names (for :func:`check_settings`)."""
    names = [n.strip() for n in text.split(",") if n.strip()]
    for p in csv_paths:
        k = drop_method_rows(p, names)
        if k:
            log(f"removed {k} row(s) of {', '.join(names)} from {p}")
    return names


def run_cli(main: Callable[[], int]) -> int:
    """Run a script's ``main()``; a usage error (an :class:`mssbcr.MssbcrError`: unknown method, bad size,
    settings clash) is printed as one ``error:`` line with exit status 2 instead of a traceback."""
    import sys

    try:
        return main()
    except MssbcrError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2


def command_line(module: str, argv: Sequence[str] | None, *, env: str = "OMP_NUM_THREADS=1 ") -> str:
    """The command that reproduces a run of ``python -m benchmarks.<module>`` (for the markdown summaries),
    without the one-off actions ``--redo`` and ``--no-progress``."""
    import shlex
    import sys

    args = list(sys.argv[1:] if argv is None else argv)
    for opt in ("--redo", "--no-progress"):  # actions of one run, not settings of the results
        while opt in args:
            k = args.index(opt)
            del args[k : k + (2 if opt == "--redo" else 1)]
        args = [a for a in args if not a.startswith(opt + "=")]
    return f"{env}python -m " + " ".join([f"benchmarks.{module}", *map(shlex.quote, args)])


# ---------------------------------------------------------------------------------------------- instances
@dataclass(frozen=True)
class InstanceFile:
    """One instance of a run: its key in the results CSV, its file, and what it is.

    ``path`` is the file's path relative to the output folder (``table2_instances/denver/...json``), so that
    a results CSV stays valid when the repository moves; ``file`` is where it is now.
    """

    path: str
    file: Path
    kind: str
    num_agents: int
    num_nodes: int
    seed: int


def ensure_instances(
    root: Path,
    subfolder: str,
    kind: str,
    sizes: Iterable[tuple[int, int]],
    count: int,
    seed: int = 0,
    *,
    max_points: int | None = None,
    log: Callable[[str], None] = print,
) -> list[InstanceFile]:
    """The ``count`` instances of each size of ``kind`` (``uniform`` or a city) in ``root/subfolder``,
    generating only the missing files.

    Instance ``k`` of a size uses generator seed ``seed + k`` and is written as ``<name>.json`` with the
    generator's default name, as :func:`mssbcr.generators.write_set` does.
    """
    check_int("count", count, 1)
    folder = root / subfolder
    folder.mkdir(parents=True, exist_ok=True)
    out = []
    made = 0
    for m, n in sizes:
        for k in range(count):
            s = seed + k
            name = f"{kind}_M{m}_N{n}_s{s}" + (f"_p{max_points}" if max_points is not None else "")
            path = folder / f"{name}.json"
            if not path.exists():
                inst = mssbcr.generators.generate(kind, m, n, s, max_points=max_points)
                with atomic_path(path) as tmp:  # a killed run never leaves a half-written instance behind
                    mssbcr.write_instance(inst, tmp)
                made += 1
            out.append(InstanceFile(f"{Path(subfolder).as_posix()}/{name}.json", path, kind, m, n, s))
    if made:
        log(f"generated {made} {kind} instance(s) in {folder}")
    return out


# ---------------------------------------------------------------------------------------------- running
def weights_settings(runs: Iterable[MethodRun]) -> dict[str, str]:
    """``{"weights[grip]": <sha256 prefix of the weights file>}`` for GRIP runs (the shipped weights, the run's
    ``checkpoint`` parameter, or the faithful weights of ``faithful=True``), so that a CSV made with other
    weights is not silently resumed
    (:func:`check_settings`; ``--redo grip`` reruns GRIP's rows)."""
    import hashlib

    out = {}
    for run in runs:
        if run.method != "grip":
            continue
        try:
            from solvers.grip.checkpoint import resolve_checkpoint
            from solvers.grip.inference import GripParams

            params = {k: v for k, v in run.params.items() if k in {"checkpoint", "faithful", "search"}}
            path = resolve_checkpoint(GripParams.from_kwargs(**params).checkpoint)  # faithful=True names one
        except (ImportError, InvalidParameterError):
            path = None
        digest = hashlib.sha256(path.read_bytes()).hexdigest()[:16] if path and path.exists() else "missing"
        out[f"weights[{run.name}]"] = digest
    return out


def params_settings(runs: Iterable[MethodRun]) -> dict[str, str]:
    """``{"params[<label>]": <params and refine as sorted JSON>}`` for the labelled runs (variants), so that a
    CSV made with other parameters under the same label is not silently resumed (:func:`check_settings`)."""
    return {
        f"params[{r.name}]": json.dumps({**r.params, "refine": r.refine}, sort_keys=True)
        for r in runs
        if r.label is not None
    }


def warm_up(runs: Sequence[MethodRun]) -> None:
    """Solve a tiny instance once with each method (result discarded), so that one-off costs - numba
    compilation, importing torch or OR-Tools, loading GRIP's weights - do not land in the first instance's
    time. Only for in-process runs (``jobs=1``); a method that fails here fails again, with its error row, in
    the batch."""
    tiny = mssbcr.generators.uniform(2, 6, seed=0)
    for run in runs:
        try:
            mssbcr.solve(tiny, run.method, time_limit=0.1 if run.anytime else None, refine=run.refine, **run.params)
        except MssbcrError:
            continue


def run_methods(
    instances: Sequence[InstanceFile],
    runs: Sequence[MethodRun],
    csv_path: Path,
    *,
    root: Path,
    limit: Callable[[MethodRun, int], float | None],
    jobs: int = 1,
    progress: bool = True,
    solutions_dir: Path | None = None,
    log: Callable[[str], None] = print,
) -> list[BatchSummary]:
    """Run every method on every instance into ``csv_path`` (resumable), one batch per (method, N).

    ``root`` is the folder the instances' keys are relative to (the output folder, see
    :func:`ensure_instances`); ``solutions_dir``, if given, must be absolute.
    ``limit(run, N)`` is the time limit of ``run`` on instances with N nodes. Every method is run with seed 0.
    A method that cannot be loaded (missing dependency) gets error rows like any failing run. With ``jobs=1``
    every method is first warmed up (:func:`warm_up`). Returns the batch summaries; failures are logged with
    their first error.
    """
    summaries = []
    if jobs == 1:
        warm_up(runs)
    by_n: dict[int, list[str]] = {}
    for f in instances:
        by_n.setdefault(f.num_nodes, []).append(f.path)
    batches: list[tuple[MethodRun, int, list[Task]]] = []
    for run in runs:
        for n, paths in by_n.items():
            try:
                with contextlib.chdir(root):  # keys relative to the output folder (see InstanceFile)
                    tasks = make_tasks(
                        paths,
                        run.method,
                        seeds=[0],
                        time_limit=limit(run, n),
                        refine=run.refine,
                        params=run.params,
                        solutions_dir=solutions_dir,
                    )
                tasks = [replace(t, label=run.label) for t in tasks]
            except MssbcrError as exc:  # e.g. a missing extra: one error row per instance, batch goes on
                tasks = [
                    Task(
                        p,
                        None,
                        error_message(exc),
                        run.method,
                        0,
                        limit(run, n),
                        run.refine,
                        dict(run.params),
                        label=run.label,
                    )
                    for p in paths
                ]
            batches.append((run, n, tasks))
    with LocalExecutor(jobs) as ex:
        for run, n, tasks in batches:
            s = run_batch(tasks, csv_path, ex, progress=progress)
            summaries.append(s)
            if s.failures:
                log(f"{run.name} N={n}: {len(s.failures)} failed, e.g. {s.failures[0][1]}")
    return summaries


# ---------------------------------------------------------------------------------------------- reading
def load_rows(csv_path: Path, instances: Sequence[InstanceFile] | None = None) -> list[dict[str, Any]]:
    """The rows of ``csv_path`` (of ``instances`` only, if given), numbers converted, with the instance's
    ``kind``, ``M``, ``N`` and ``instance_seed`` added (when ``instances`` is given).

    Numeric columns (:data:`NUMERIC`) become floats (``nan`` when empty); ``feasible`` becomes a bool.
    """
    if not csv_path.exists():
        return []
    meta = {f.path: f for f in instances} if instances is not None else None
    out = []
    for row in mssbcr.read_results(csv_path):
        rec: dict[str, Any] = dict(row)
        if meta is not None:
            f = meta.get(row["instance"])
            if f is None:
                continue
            rec.update(kind=f.kind, M=f.num_agents, N=f.num_nodes, instance_seed=f.seed)
        for k in NUMERIC:
            rec[k] = float(row[k]) if row[k] != "" else math.nan
        rec["feasible"] = row["feasible"] == "True"
        out.append(rec)
    return out


def mean(values: Iterable[float]) -> float:
    """Mean of the finite values (``nan`` when there are none)."""
    v = [x for x in values if isinstance(x, int | float) and math.isfinite(x)]
    return float(np.mean(v)) if v else math.nan


def fmt(x: float, digits: int = 3) -> str:
    """A table cell: ``nan`` is empty; large values get thousands separators and no decimals."""
    if not isinstance(x, int | float) or not math.isfinite(x):
        return ""
    if abs(x) >= 10_000:
        return f"{x:,.0f}"
    if abs(x) < 0.5 * 10.0**-digits:
        x = 0.0  # no "-0.00" for a value that rounds to zero
    return f"{x:.{digits}f}"


def md_table(header: Sequence[str], rows: Iterable[Sequence[Any]], align: str | None = None) -> list[str]:
    """Markdown table lines; ``align`` is one character per column (``l`` left, ``r`` right; default: first
    column left, the others right)."""
    header = list(header)
    align = align or "l" + "r" * (len(header) - 1)
    if len(align) != len(header):
        raise InvalidParameterError(f"align must have one character per column ({len(header)}), got {align!r}")
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join("---:" if a == "r" else "---" for a in align) + "|"]
    for r in rows:
        lines.append("| " + " | ".join(str(c) for c in r) + " |")
    return lines


def errors_section(rows: Sequence[dict[str, Any]]) -> list[str]:
    """Markdown lines listing failed runs per method (count and the first message), or nothing."""
    failed: dict[str, list[str]] = {}
    for r in rows:
        if r.get("error"):
            failed.setdefault(r["method"], []).append(r["error"])
    if not failed:
        return []
    lines = ["## Failed runs", "", "Failed runs are left out of every mean above (they are retried on a rerun).", ""]
    lines += md_table(
        ["method", "failed runs", "first error"],
        [(m, len(e), e[0][:200].replace("|", "/")) for m, e in sorted(failed.items())],
        "lrl",
    )
    return [*lines, ""]


def markdown(lines: Sequence[str], rows: Sequence[dict[str, Any]]) -> str:
    """A summary's ``lines`` and the errors section of ``rows`` (:func:`errors_section`) as one text."""
    return "\n".join([*lines, *errors_section(rows)]) + "\n"


def new_figure(nrows: int, ncols: int, width: float, height: float) -> tuple[Any, np.ndarray]:
    """A matplotlib Figure (Agg, no pyplot state) and its ``(nrows, ncols)`` array of axes."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), layout="constrained")
    axes = np.asarray(fig.subplots(nrows, ncols, squeeze=False))
    return fig, axes


def quiet_instance_warnings() -> None:
    """Generated instances often have nodes no agent can reach: legal, and not worth a warning per file."""
    warnings.simplefilter("ignore", mssbcr.InstanceWarning)


def parse_args(ap: argparse.ArgumentParser, argv: Sequence[str] | None) -> argparse.Namespace:
    """The script's arguments with ``--out`` resolved to an absolute folder; instance warnings silenced
    (:func:`quiet_instance_warnings`)."""
    args = ap.parse_args(argv)
    args.out = args.out.resolve()
    quiet_instance_warnings()
    return args


def run_timed(
    instances: Sequence[InstanceFile], runs: Sequence[MethodRun], csv_path: Path, args: argparse.Namespace
) -> list[dict[str, Any]]:
    """:func:`run_methods` with the common options (``--out``, ``--jobs``, ``--no-progress``, ``--time-limit``
    as :func:`time_limit_for` reads it), then the CSV's rows of ``instances`` (:func:`load_rows`)."""
    if runs:
        run_methods(
            instances,
            runs,
            csv_path,
            root=args.out,
            jobs=args.jobs,
            progress=not args.no_progress,
            limit=lambda r, n: time_limit_for(r, n, args.time_limit),
        )
    return load_rows(csv_path, instances)


def run_labelled(
    csv_path: Path,
    runs: Sequence[MethodRun],
    limits: Mapping[str, float | None],
    args: argparse.Namespace,
    root: Path,
    groups: Iterable[tuple[Sequence[InstanceFile], Sequence[MethodRun]]],
) -> None:
    """Solve into ``csv_path`` with a time limit per run label (``limits``): ``--redo`` and the settings check of
    all ``runs`` first (their limits, parameters and weights), then :func:`run_methods` of each ``(instances,
    runs)`` group that has both (``--jobs``, ``--no-progress``; keys relative to ``root``)."""
    redone = redo([csv_path], args.redo)
    check_settings(
        csv_path,
        {**{f"time_limit[{r.name}]": limits[r.name] for r in runs}, **params_settings(runs), **weights_settings(runs)},
        forget=redone,
    )
    for group_instances, group_runs in groups:
        if group_runs and group_instances:
            run_methods(
                group_instances,
                group_runs,
                csv_path,
                root=root,
                jobs=args.jobs,
                progress=not args.no_progress,
                limit=lambda r, n: limits[r.name],
            )


def report(md: str, md_path: Path, *written: Path) -> int:
    """Write the summary ``md`` to ``md_path``, print it and the files the script wrote; the exit status, 0."""
    md_path.write_text(md)
    print(md)
    names = [str(p) for p in written]
    print("wrote " + (", ".join(names[:-1]) + " and " + names[-1] if len(names) > 1 else names[0]))
    return 0


__all__ = [
    "NUMERIC",
    "RESULTS",
    "TOP_DIR",
    "InstanceFile",
    "MethodRun",
    "add_common_options",
    "add_redo_option",
    "add_stem_options",
    "check_settings",
    "command_line",
    "drop_method_rows",
    "ensure_instances",
    "errors_section",
    "fmt",
    "load_rows",
    "markdown",
    "md_table",
    "mean",
    "new_figure",
    "params_settings",
    "parse_args",
    "parse_floats",
    "parse_methods",
    "parse_size",
    "parse_sizes",
    "quiet_instance_warnings",
    "redo",
    "report",
    "run_cli",
    "run_labelled",
    "run_methods",
    "run_timed",
    "split_names",
    "time_limit_for",
    "top_files",
    "variant",
    "warm_up",
    "weights_settings",
]


def parse_extra(items: list[str]) -> dict[str, str]:
    """``["big=ck/big.pt"]`` -> ``{"big": "ck/big.pt"}``; an item without ``=`` is refused by name."""
    out: dict[str, str] = {}
    for item in items:
        label, sep, path = item.partition("=")
        if not sep or not label or not path:
            raise mssbcr.InvalidParameterError(f"--extra-checkpoint: {item!r} must be LABEL=PATH")
        out[label] = path
    return out
