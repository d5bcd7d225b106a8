"""The ``mssbcr`` command line: a few library calls per subcommand.

::

    mssbcr solve FILES_OR_DIRS... --method NAME [--time-limit S] [--seed N ...] [--jobs K] --out results.csv
                 [--solutions DIR] [--param KEY=VALUE ...] [--refine] [--executor local|dask]
                 [--scheduler ADDRESS]
    mssbcr evaluate INSTANCE SOLUTION
    mssbcr generate uniform|incidents --size MxN ... [--count K] [--seed S] -o DIR
    mssbcr methods
    mssbcr plot INSTANCE [SOLUTION] -o out.png

Plugins add subcommands through the ``mssbcr.commands`` entry-point group: each value is
``"module:register"`` and ``register(subparsers)`` adds a subparser whose ``func(args) -> int`` runs it.
Plugins are imported only when the command line does not name a built-in command (a plugin command,
``--help``, or nothing), so a broken plugin can never break a built-in one; one that fails to load is then
skipped with a one-line warning, and naming it gives a one-line error.

Exit codes: 0 success; 1 a failure (an infeasible solution, a batch with failed rows, a file that cannot be
read); 2 a usage error (argparse, an unknown method, a malformed or unknown ``--param``, ``train`` without
PyTorch); 130 interrupted
(``solve``: 143 after SIGTERM). Every error is one line on stderr, ``mssbcr: error: ...``, never a traceback
(``-vv`` logs the traceback of a run that failed with an unexpected exception, when it ran in this process:
``--jobs 1``; an unexpected exception outside a batch is one ``unexpected <type>: ...`` line, exit 1).
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import os
import sys
import warnings
from collections.abc import Sequence
from importlib.metadata import entry_points
from typing import Any, NoReturn

from . import __version__
from .exceptions import InvalidParameterError, InvalidSolutionError, MssbcrError, UnknownMethodError, error_message

logger = logging.getLogger("mssbcr")

PLUGIN_GROUP = "mssbcr.commands"
BUILTIN_COMMANDS = ("solve", "evaluate", "generate", "methods", "plot")


class UsageError(MssbcrError):
    """A bad command line that argparse itself cannot see (exit code 2)."""


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors: ``mssbcr: error: <message> (see 'mssbcr solve --help')``."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"mssbcr: error: {message} (see '{self.prog} --help')\n")


# ---------------------------------------------------------------------------------------------- arg types
def _positive_float(text: str) -> float:
    try:
        v = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number of seconds, got {text!r}") from None
    if not (math.isfinite(v) and v > 0):
        raise argparse.ArgumentTypeError(f"must be finite and > 0, got {text}")
    return v


def _int_at_least(lo: int) -> Any:
    def parse(text: str) -> int:
        try:
            v = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {text!r}") from None
        if v < lo:
            raise argparse.ArgumentTypeError(f"must be an integer >= {lo}, got {v}")
        return v

    parse.__name__ = f"integer >= {lo}"
    return parse


def _size(text: str) -> tuple[int, int]:
    m, sep, n = text.lower().partition("x")
    try:
        if not sep:
            raise ValueError
        size = (int(m), int(n))
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be MxN (agents x nodes, e.g. 5x50), got {text!r}") from None
    if size[0] < 1 or size[1] < 0:
        raise argparse.ArgumentTypeError(f"needs at least 1 agent and 0 nodes, got {text!r}")
    return size


def parse_params(items: Sequence[str]) -> dict[str, Any]:
    """``["k=v", ...]`` -> ``{k: v}``, each value parsed as a JSON literal when it is one, else kept as text.

    ``lr=1e-3`` -> ``0.001``, ``verbose=true`` -> ``True``, ``sizes=[1,2]`` -> ``[1, 2]``,
    ``mode=fast`` -> ``"fast"``. A missing ``=``, an empty or non-identifier key, or a key given twice
    raises :class:`UsageError`.
    """
    out: dict[str, Any] = {}
    for item in items:
        key, sep, raw = item.partition("=")
        key = key.strip()
        if not sep or not key.isidentifier():
            raise UsageError(f"--param expects KEY=VALUE with KEY a Python identifier, got {item!r}")
        if key in out:
            raise UsageError(f"--param {key!r} is given twice")
        try:
            value = json.loads(raw)
        except json.JSONDecodeError:
            value = raw
        out[key] = value
    return out


def _exit_now_if_a_solver_still_runs(code: int) -> None:
    """After an interrupt: if a native solver is still busy in its thread (HiGHS's root LP does not check
    for interrupts, see ``solvers.exact._common.interruptible``), end the process now with ``code`` instead
    of letting the C++ runtime abort at interpreter exit (exit -6). Every row was already made durable."""
    import threading

    if any(t.name == "mssbcr-exact-solve" and t.is_alive() for t in threading.enumerate()):
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(code)


# ---------------------------------------------------------------------------------------------- commands
def cmd_solve(args: argparse.Namespace) -> int:
    from .batch import BatchInterrupted, Executor, LocalExecutor, check_params, make_tasks, run_batch
    from .csvio import check_appendable

    params = parse_params(args.param)
    if args.params_file is not None:
        from .params import load_params

        params = {**load_params(args.params_file, args.method), **params}  # --param wins over the file
    if args.scheduler is not None and args.executor != "dask":
        raise UsageError("--scheduler needs --executor dask")
    if args.executor == "dask" and args.scheduler is not None and args.jobs is not None:
        raise UsageError("--jobs sizes a local pool or LocalCluster; an external Dask cluster sizes itself")
    check_appendable(args.out)  # not a results CSV, or an older one: refused before any work, file untouched
    try:
        tasks = make_tasks(
            args.paths,
            args.method,
            seeds=args.seed or [0],
            time_limit=args.time_limit,
            refine=args.refine,
            params=params,
            solutions_dir=args.solutions,
        )
        check_params(args.method, params, refine=args.refine)  # a misspelt --param: once, not in every row
    except (UnknownMethodError, InvalidParameterError) as exc:
        raise UsageError(str(exc)) from None
    executor: Executor
    if args.executor == "dask":
        try:
            from .dask_executor import DaskExecutor
        except ImportError as exc:
            raise UsageError(f"--executor dask is not available: {exc}") from None
        if args.scheduler is not None:
            executor = DaskExecutor(scheduler=args.scheduler)
        else:  # a LocalCluster of --jobs workers (default: one per core)
            executor = DaskExecutor(scheduler=None, n_workers=args.jobs)
    else:
        executor = LocalExecutor(args.jobs or 1)
    try:
        summary = run_batch(
            tasks, args.out, executor, progress=not args.no_progress, retry_errors=not args.no_retry_errors
        )
    except BatchInterrupted as exc:  # SIGINT/SIGTERM: no row for the runs it cut; workers are stopped
        print(f"mssbcr: {exc.message()}", file=sys.stderr)
        _exit_now_if_a_solver_still_runs(exc.exit_code)
        return exc.exit_code
    finally:
        executor.close()
    print(f"mssbcr: {summary.summary()}", file=sys.stderr)
    shown = summary.failures[:3]
    for (inst, method, seed, *_), err in shown:
        print(f"mssbcr: failed: {inst} ({method}, seed {seed}): {err}", file=sys.stderr)
    if summary.failed > len(shown):
        more = summary.failed - len(shown)
        print(f"mssbcr: ... {more} more failed row(s): see the error column of {args.out}", file=sys.stderr)
    return 0 if summary.ok else 1


def _read_solution_for(inst: Any, path: str) -> Any:
    """Read a solution file, warning when it names another instance (its numbers would be meaningless)."""
    from .io import _load_json, solution_from_dict

    sol, name = solution_from_dict(_load_json(path), where=str(path))
    if name and name != inst.name:
        logger.warning("%s was written for instance %r, not %r", path, name, inst.name)
    return sol


def cmd_evaluate(args: argparse.Namespace) -> int:
    from .io import read_instance
    from .solution import evaluate

    inst = read_instance(args.instance)
    sol = _read_solution_for(inst, args.solution)
    try:
        ev = evaluate(inst, sol)
    except InvalidSolutionError as exc:  # a node index out of range, a node twice, ...: name the file
        raise InvalidSolutionError(f"{args.solution}: {exc}") from None
    if args.json:
        from dataclasses import asdict

        print(json.dumps({"instance": inst.name, **asdict(ev)}))
    else:
        print(f"{inst.name} ({args.solution})")
        print(ev.summary())
    return 0 if ev.feasible else 1


def cmd_generate(args: argparse.Namespace) -> int:
    from . import generators

    if args.kind == "uniform":
        if args.city is not None or args.max_points is not None:
            raise UsageError("--city and --max-points apply to 'generate incidents' only")
        kind = "uniform"
    else:
        if args.city is None:
            cities = ", ".join(generators.cities()) or "none shipped"
            raise UsageError(f"'generate incidents' needs --city (one of: {cities})")
        if args.city not in generators.cities():
            cities = ", ".join(generators.cities()) or "none shipped"
            raise UsageError(f"--city must be one of: {cities}; got {args.city!r}")
        kind = args.city
    try:
        paths = generators.write_set(
            args.out,
            kind,
            args.size,
            args.count,
            args.seed,
            budget_range=tuple(args.budget_range),
            max_points=args.max_points,
        )
    except InvalidParameterError as exc:
        raise UsageError(str(exc)) from None
    for p in paths:
        print(p)
    return 0


def cmd_methods(args: argparse.Namespace) -> int:
    from .registry import all_specs

    specs = all_specs()
    if args.json:
        rows = [
            {
                "name": n,
                "available": s.available,
                "missing": s.missing(),
                "extra": s.extra,
                "description": s.description,
            }
            for n, s in specs.items()
        ]
        print(json.dumps(rows))
        return 0
    if not specs:
        print("no methods registered (is mssbcr installed with pip?)")
        return 0
    states = {name: _install_state(spec) for name, spec in specs.items()}
    w_name = max(len(n) for n in specs)
    w_desc = max(len(s.description) for s in specs.values())
    for name, spec in specs.items():  # name, when to use it, whether its extra is installed
        print(f"{name:<{w_name}}  {spec.description:<{w_desc}}  {states[name]}")
    return 0


def _install_state(spec: Any) -> str:
    """``available``, or ``missing: pip install 'mssbcr[EXTRA]' (MODULES)``: what ``mssbcr methods`` says of a
    method's extra."""
    missing = spec.missing()
    if not missing:
        return "available"
    what = f"'mssbcr[{spec.extra}]'" if spec.extra else " ".join(missing)
    return f"missing: pip install {what} (needs {', '.join(missing)})"


def cmd_plot(args: argparse.Namespace) -> int:
    from .io import read_instance
    from .plotting import save_plot

    inst = read_instance(args.instance)
    sol = None if args.solution is None else _read_solution_for(inst, args.solution)
    try:
        path = save_plot(inst, sol, args.out, title=args.title, dpi=args.dpi)
    except InvalidSolutionError as exc:  # the drawing checks the solution first: name the file
        raise InvalidSolutionError(f"{args.solution}: {exc}") from None
    print(path)
    return 0


# ---------------------------------------------------------------------------------------------- parser
def _add_solve(sub: Any) -> None:
    p = sub.add_parser(
        "solve",
        help="solve instance files (resumable batch, one CSV row per instance and seed)",
        description="Solve every instance in FILES_OR_DIRS (folders are searched recursively for *.json and "
        "*.txt; solution files found there are skipped) with one method and append one row per (instance, "
        "seed) to --out. A row is identified by instance, method, seed, time limit and parameters: rerunning "
        "with the same --out and settings skips the rows already there (rows with an error are retried), so "
        "a killed or interrupted batch resumes; other settings add new rows. Ctrl-C (or SIGTERM) stops the "
        "batch at once with exit code 130 (143), recording no interrupted run.",
    )
    p.add_argument("paths", nargs="+", metavar="FILE_OR_DIR", help="instance files or folders")
    p.add_argument("--method", required=True, help="a method from 'mssbcr methods'")
    p.add_argument(
        "--time-limit",
        type=_positive_float,
        default=None,
        metavar="S",
        help="seconds per run (default: the method decides)",
    )
    p.add_argument(
        "--seed",
        type=_int_at_least(0),
        nargs="+",
        action="extend",
        default=None,
        metavar="N",
        help="one or more seeds, one run each (default: 0); put it after the files",
    )
    p.add_argument(
        "--jobs",
        type=_int_at_least(1),
        default=None,
        metavar="K",
        help="worker processes (default: 1, in this process; with --executor dask and no "
        "--scheduler: the LocalCluster's workers, default one per core)",
    )
    p.add_argument("--out", required=True, metavar="CSV", help="results CSV (appended; created if missing)")
    p.add_argument(
        "--solutions",
        metavar="DIR",
        default=None,
        help="also write each solution as JSON into DIR, one file per run (named "
        "<instance path>.<method>.s<seed>.<hash>.json; the CSV's solution column has the path)",
    )
    p.add_argument(
        "--param",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="a method parameter; VALUE is parsed as JSON when possible (repeatable)",
    )
    p.add_argument(
        "--params-file",
        metavar="TOML",
        default=None,
        help="method parameters from a TOML file (its [METHOD] table if present); --param overrides",
    )
    p.add_argument("--refine", action="store_true", help="pass each solution through the 'refine' method")
    p.add_argument("--executor", choices=("local", "dask"), default="local", help="where runs happen")
    p.add_argument(
        "--scheduler",
        metavar="ADDRESS",
        default=None,
        help="Dask scheduler address or scheduler file (default: a LocalCluster)",
    )
    p.add_argument("--no-progress", action="store_true", help="no progress bar")
    p.add_argument(
        "--no-retry-errors", action="store_true", help="treat rows with an error as done (do not retry them)"
    )
    p.set_defaults(func=cmd_solve)


def _add_builtins(sub: Any) -> None:
    _add_solve(sub)

    p = sub.add_parser("evaluate", help="check a solution against an instance (exit 1 if infeasible)")
    p.add_argument("instance", help="instance file (.json, or TOP .txt)")
    p.add_argument("solution", help="solution file (mssbcr.solution.v1 JSON)")
    p.add_argument("--json", action="store_true", help="print the evaluation as JSON")
    p.set_defaults(func=cmd_evaluate)

    p = sub.add_parser(
        "generate",
        help="write seeded instance sets (uniform, or a city's incidents)",
        description="Write COUNT instances per size, with seeds SEED, SEED+1, ..., as "
        "<DIR>/<kind>_M<M>_N<N>_s<seed>.json; the same arguments give byte-identical files.",
    )
    p.add_argument("kind", choices=("uniform", "incidents"))
    p.add_argument(
        "--size",
        type=_size,
        nargs="+",
        action="extend",
        required=True,
        metavar="MxN",
        help="agents x nodes, e.g. 5x50 (one or more)",
    )
    p.add_argument("--count", type=_int_at_least(1), default=1, metavar="K", help="instances per size")
    p.add_argument("--seed", type=_int_at_least(0), default=0, metavar="S", help="seed of the first instance")
    p.add_argument(
        "--budget-range",
        type=float,
        nargs=2,
        default=(0.0, 2.0),
        metavar=("LO", "HI"),
        help="agent budgets ~ U[LO, HI] (default: 0 2)",
    )
    p.add_argument("--city", default=None, help="incidents: the city (see mssbcr.generators.cities())")
    p.add_argument(
        "--max-points",
        type=_int_at_least(1),
        default=None,
        metavar="P",
        help="incidents: cluster a seeded subsample of P points (faster)",
    )
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="output folder")
    p.set_defaults(func=cmd_generate)

    p = sub.add_parser("methods", help="list the methods, whether each is installed, and what it does")
    p.add_argument("--json", action="store_true", help="print as JSON")
    p.set_defaults(func=cmd_methods)

    p = sub.add_parser("plot", help="draw an instance and optionally a solution to an image file")
    p.add_argument("instance", help="instance file")
    p.add_argument("solution", nargs="?", default=None, help="solution file (optional)")
    p.add_argument("-o", "--out", required=True, metavar="FILE", help="image file (.png, .pdf, .svg)")
    p.add_argument("--title", default=None, help="figure title (default: name and metrics)")
    p.add_argument("--dpi", type=_int_at_least(10), default=150)
    p.set_defaults(func=cmd_plot)


def _unavailable(name: str, reason: str) -> Any:
    def run(args: argparse.Namespace) -> int:
        raise MssbcrError(f"command {name!r} is unavailable: {reason}")

    return run


def _add_plugins(sub: Any, wanted: str | None) -> None:
    """Add the ``mssbcr.commands`` plugins; a failing one is skipped with a warning (or errors if wanted)."""
    for ep in entry_points(group=PLUGIN_GROUP):
        if ep.name in BUILTIN_COMMANDS:
            logger.warning("plugin command %r (%s) is ignored: it shadows a built-in one", ep.name, ep.value)
            continue
        if wanted is not None and ep.name != wanted:
            continue
        try:
            register = ep.load()
            register(sub)
            if ep.name not in sub.choices:
                raise MssbcrError(f"{ep.value} did not add a subcommand named {ep.name!r}")
        except Exception as exc:  # a plugin's import or register() may fail in any way; isolate it
            reason = f"{ep.value} failed to load ({error_message(exc)})"
            if ep.name not in sub.choices:
                # prefix_chars that no argument uses: whatever follows the name is taken as it is
                p = sub.add_parser(ep.name, help=f"(unavailable: {reason})", add_help=False, prefix_chars="\0")
                p.add_argument("rest", nargs=argparse.REMAINDER)
                p.set_defaults(func=_unavailable(ep.name, reason))
            if wanted is None:
                logger.warning("command %r is unavailable: %s", ep.name, reason)


def _command_word(argv: Sequence[str]) -> str | None:
    """The first argument that is not an option: the subcommand's name, if any."""
    for a in argv:
        if a == "--":
            return None
        if not a.startswith("-"):
            return a
    return None


def build_parser(argv: Sequence[str] = ()) -> argparse.ArgumentParser:
    """The full parser; plugins are loaded unless ``argv`` names a built-in command (see the module doc)."""
    parser = _Parser(prog="mssbcr", description="Multi-Subset Selection with Budget-Constrained Routing.")
    parser.add_argument("--version", action="version", version=f"mssbcr {__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output (-vv: debug)")
    parser.add_argument("-q", "--quiet", action="store_true", help="errors only")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True, parser_class=_Parser)
    _add_builtins(sub)
    word = _command_word(argv)
    if word not in BUILTIN_COMMANDS:
        _add_plugins(sub, wanted=word)
        if word is not None and word not in sub.choices:
            _add_plugins(sub, wanted=None)  # an unknown word: argparse will list every command
    return parser


# ---------------------------------------------------------------------------------------------- main
class _Handler(logging.StreamHandler):
    """Logs to the ``sys.stderr`` of the moment (tests swap it), one line per record."""

    def __init__(self) -> None:
        super().__init__(sys.stderr)
        self.setFormatter(logging.Formatter("mssbcr: %(levelname_lc)s: %(message)s"))

    def emit(self, record: logging.LogRecord) -> None:
        record.levelname_lc = record.levelname.lower()
        super().emit(record)


def _show_warning(message: Any, category: type[Warning], *args: Any, **kwargs: Any) -> None:
    logger.warning("%s", " ".join(str(message).split()))


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line ``argv`` (default ``sys.argv[1:]``) and return the exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    handler = _Handler()
    loggers = [logging.getLogger("mssbcr"), logging.getLogger("solvers")]
    saved = [(lg, lg.level, lg.propagate) for lg in loggers]
    for lg in loggers:
        lg.addHandler(handler)
        lg.setLevel(logging.WARNING)
        lg.propagate = False
    try:
        with warnings.catch_warnings():
            warnings.showwarning = _show_warning
            try:
                parser = build_parser(argv)
                args = parser.parse_args(argv)
            except SystemExit as exc:  # argparse: --help, --version, or a usage error (already printed)
                return exc.code if isinstance(exc.code, int) else (0 if exc.code is None else 2)
            level = (
                logging.ERROR if args.quiet else (logging.WARNING, logging.INFO, logging.DEBUG)[min(args.verbose, 2)]
            )
            for lg in loggers:
                lg.setLevel(level)
            try:
                return int(args.func(args))
            except BrokenPipeError:  # the reader went away (mssbcr generate ... | head): nothing to say
                with contextlib.suppress(OSError, ValueError, AttributeError):
                    os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
                return 1
            except UsageError as exc:
                print(f"mssbcr: error: {error_message(exc)}", file=sys.stderr)
                return 2
            except (MssbcrError, OSError) as exc:
                logger.debug("traceback", exc_info=True)
                print(f"mssbcr: error: {error_message(exc)}", file=sys.stderr)
                return 1
            except MemoryError:  # e.g. generate --size 100000000x100000000, a TOP file with m = 10**11
                logger.debug("traceback", exc_info=True)
                print("mssbcr: error: out of memory: the instance or its distance matrix is too large", file=sys.stderr)
                return 1
            except Exception as exc:  # a bug (here or in a plugin): still one line; -vv logs the traceback
                logger.debug("traceback", exc_info=True)
                print(
                    f"mssbcr: error: unexpected {error_message(exc)[:300]} (this is a "
                    "bug; rerun with -vv for the traceback)",
                    file=sys.stderr,
                )
                return 1
            except KeyboardInterrupt:
                print("mssbcr: interrupted (rows already written are kept; rerun to resume)", file=sys.stderr)
                _exit_now_if_a_solver_still_runs(130)
                return 130
    finally:
        for lg, lvl, prop in saved:
            lg.removeHandler(handler)
            lg.setLevel(lvl)
            lg.propagate = prop


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
