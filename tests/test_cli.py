"""The ``mssbcr`` command line, run in-process through ``mssbcr.cli.main``."""

from __future__ import annotations

import csv
import importlib.metadata
import json
import logging
import textwrap
from collections import Counter
from pathlib import Path

import pytest

import mssbcr
from mssbcr import registry
from mssbcr.cli import UsageError, parse_params
from mssbcr.io import read_instance, read_solution, write_instance, write_solution


def _read(path: Path) -> mssbcr.Instance:
    return read_instance(path)


def _rows(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def _keys(rows: list[dict[str, str]]) -> Counter:
    return Counter((r["instance"], r["method"], int(r["seed"])) for r in rows)


def _one_error_line(err: str) -> str:
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert len(lines) == 1, err
    assert lines[0].startswith("mssbcr: error: "), err
    assert "Traceback" not in err
    return lines[0]


# ---------------------------------------------------------------------------------------------- solve
def test_solve_folder_one_row_per_instance_and_seed(cli, tiny_dir, tmp_path):
    out, sols = tmp_path / "res.csv", tmp_path / "sols"
    rc, _, err = cli(
        "solve",
        tiny_dir,
        "--method",
        "insertion",
        "--seed",
        "0",
        "1",
        "--out",
        out,
        "--solutions",
        sols,
        "--no-progress",
    )
    assert rc == 0, err
    rows = _rows(out)
    files = sorted(str(p) for p in tiny_dir.glob("*.json"))
    assert _keys(rows) == Counter({(f, "insertion", s): 1 for f in files for s in (0, 1)})
    assert all(r["error"] == "" and r["feasible"] == "True" for r in rows)
    # every solution file is there and the checker reproduces the row's reward
    written = sorted(sols.glob("*.json"))
    assert len(written) == len(rows)
    for r in rows:  # the solution column names the row's file: inside sols/, one per row
        sol_file = Path(r["solution"])
        stem = Path(r["instance"]).with_suffix("").name
        assert sol_file.parent == sols and stem in sol_file.name and f".insertion.s{r['seed']}." in sol_file.name
        ev = mssbcr.evaluate(_read(r["instance"]), read_solution(sol_file))
        assert ev.feasible and float(r["reward"]) == pytest.approx(ev.reward, rel=1e-12)
    assert "8 row(s) written" in err


def test_solve_with_refine_and_params(cli, tiny_dir, tmp_path):
    out = tmp_path / "res.csv"
    one = sorted(tiny_dir.glob("*.json"))[0]
    rc, _, err = cli("solve", one, "--method", "bruteforce", "--refine", "--out", out, "--no-progress")
    assert rc == 0, err
    (row,) = _rows(out)
    assert row["method"] == "bruteforce+refine" and row["status"] == "optimal"
    # a known parameter reaches the method and the row (JSON value parsed: false -> False)
    out2 = tmp_path / "res2.csv"
    rc, _, err = cli("solve", one, "--method", "insertion", "--param", "improve=false", "--out", out2, "--no-progress")
    assert rc == 0, err
    (row,) = _rows(out2)
    assert row["error"] == "" and json.loads(row["params"]) == {"improve": False}


def test_resume_after_interrupted_batch(cli, tiny_dir, tmp_path):
    out = tmp_path / "res.csv"
    argv = ("solve", tiny_dir, "--method", "bruteforce", "--seed", "0", "1", "2", "--out", out, "--no-progress")
    first = sorted(tiny_dir.glob("*.json"))[:2]
    # a first run on part of the folder ...
    rc, _, err = cli("solve", *first, "--method", "bruteforce", "--seed", "0", "1", "2", "--out", out, "--no-progress")
    assert rc == 0, err
    lines = out.read_text(encoding="utf-8").splitlines(keepends=True)
    assert len(lines) == 1 + 6
    # ... killed while writing its last row: half of that row, no newline
    out.write_text("".join(lines[:-1]) + lines[-1][: len(lines[-1]) // 2], encoding="utf-8")
    kept = lines[1:-1]
    rc, _, err = cli(*argv)
    assert rc == 0, err
    rows = _rows(out)
    files = sorted(str(p) for p in tiny_dir.glob("*.json"))
    assert _keys(rows) == Counter({(f, "bruteforce", s): 1 for f in files for s in (0, 1, 2)})
    text = out.read_text(encoding="utf-8")
    assert text.startswith(lines[0] + "".join(kept))  # finished rows untouched, not rerun
    assert "7 row(s) written" in err and "5 of 12 already done" in err
    # a third run finds everything done and writes nothing
    rc, _, err = cli(*argv)
    assert rc == 0 and out.read_text(encoding="utf-8") == text
    assert "0 row(s) written" in err


def test_failing_instance_inside_batch(cli, tiny_dir, tmp_path):
    (tiny_dir / "broken.json").write_text('{"format": "mssbcr.instance.v1", "name": ', encoding="utf-8")
    big = mssbcr.generators.uniform(num_agents=2, num_nodes=12, seed=3)
    write_instance(big, tiny_dir / "sub" / "too_big_for_bruteforce.json")
    out = tmp_path / "res.csv"
    argv = ("solve", tiny_dir, "--method", "bruteforce", "--out", out, "--no-progress")
    rc, _, err = cli(*argv)
    assert rc == 1
    rows = {r["instance"]: r for r in _rows(out)}
    assert len(rows) == 6
    broken = rows[str(tiny_dir / "broken.json")]
    assert "malformed JSON" in broken["error"] and broken["reward"] == ""
    too_big = rows[str(tiny_dir / "sub" / "too_big_for_bruteforce.json")]
    assert "at most 9 nodes" in too_big["error"] and too_big["num_nodes"] == "12"
    good = [r for k, r in rows.items() if "uniform_M2" in k]
    assert len(good) == 4 and all(r["error"] == "" and r["status"] == "optimal" for r in good)
    assert "2 failed" in err and "mssbcr: failed: " in err and "Traceback" not in err
    # a rerun retries the two error rows and replaces them: still one row per key
    rc, _, err = cli(*argv)
    assert rc == 1 and "2 row(s) written" in err
    assert sorted(_keys(_rows(out)).values()) == [1] * 6
    # with --no-retry-errors the error rows count as done, and the exit code still reports them
    rc, _, err = cli(*argv, "--no-retry-errors")
    assert rc == 1 and "0 row(s) written" in err and "2 failed" in err


def test_solve_jobs_two(cli, tiny_dir, tmp_path):
    out = tmp_path / "res.csv"
    rc, _, err = cli("solve", tiny_dir, "--method", "bruteforce", "--jobs", "2", "--out", out, "--no-progress")
    assert rc == 0, err
    assert len(_rows(out)) == 4


def test_solve_on_a_dask_local_cluster_matches_local(cli, tiny_dir, tmp_path):
    pytest.importorskip("distributed")
    argv = ("solve", tiny_dir, "--method", "insertion", "--seed", "0", "1", "--no-progress")
    assert cli(*argv, "--out", tmp_path / "local.csv")[0] == 0
    rc, _, err = cli(*argv, "--executor", "dask", "--jobs", "1", "--out", tmp_path / "dask.csv")
    assert rc == 0, err

    def strip(rows):  # without the clock: time_s, and the seconds in stats (*_s)
        return sorted(
            (
                {k: v for k, v in r.items() if k not in ("time_s", "stats")}
                | {"stats": {k: v for k, v in json.loads(r["stats"]).items() if not k.endswith("_s")}}
                for r in rows
            ),
            key=lambda r: (r["instance"], r["seed"]),
        )

    assert strip(_rows(tmp_path / "dask.csv")) == strip(_rows(tmp_path / "local.csv"))


# ---------------------------------------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        # unknown method: the message lists what is available
        (["solve", "{tiny}", "--method", "no_such_method", "--out", "{out}"], "available methods: "),
        # a path that does not exist
        (["solve", "{tiny}/missing.json", "--method", "insertion", "--out", "{out}"], "no such file"),
        # negative time limit (argparse type check)
        (["solve", "{tiny}", "--method", "insertion", "--time-limit", "-1", "--out", "{out}"], "> 0"),
        (["solve", "{tiny}", "--method", "insertion", "--time-limit", "nan", "--out", "{out}"], "> 0"),
        (["solve", "{tiny}", "--method", "insertion", "--seed", "-3", "--out", "{out}"], "--seed"),
        (["solve", "{tiny}", "--method", "insertion", "--jobs", "0", "--out", "{out}"], "--jobs"),
        # --param without '=' and twice the same key
        (["solve", "{tiny}", "--method", "insertion", "--param", "oops", "--out", "{out}"], "KEY=VALUE"),
        (
            ["solve", "{tiny}", "--method", "insertion", "--param", "a=1", "--param", "a=2", "--out", "{out}"],
            "given twice",
        ),
        # a solve() argument passed as a method parameter
        (["solve", "{tiny}", "--method", "insertion", "--param", "seed=3", "--out", "{out}"], "'seed'"),
        (["solve", "{tiny}", "--method", "insertion", "--scheduler", "tcp://x:1", "--out", "{out}"], "--executor dask"),
        (
            [
                "solve",
                "{tiny}",
                "--method",
                "insertion",
                "--executor",
                "dask",
                "--scheduler",
                "tcp://x:1",
                "--jobs",
                "2",
                "--out",
                "{out}",
            ],
            "external Dask cluster",
        ),
        # missing required option
        (["solve", "{tiny}", "--method", "insertion"], "--out"),
        # an empty folder
        (["solve", "{empty}", "--method", "insertion", "--out", "{out}"], "no instance files"),
        # the results file is not a results CSV
        (["solve", "{tiny}", "--method", "insertion", "--out", "{notcsv}"], "not a mssbcr results CSV"),
        (["frobnicate"], "invalid choice"),
        ([], "COMMAND"),
        (["evaluate", "{tiny}/missing.json", "{tiny}/missing.json"], "no such file"),
        (["generate", "incidents", "--size", "2x5", "-o", "{out}"], "--city"),
        (["generate", "uniform", "--size", "2by5", "-o", "{out}"], "MxN"),
        (["generate", "uniform", "--size", "2x5", "--budget-range", "3", "1", "-o", "{out}"], "budget_range"),
        (["plot", "{tiny}/missing.json", "-o", "{out}"], "no such file"),
        # an image suffix matplotlib cannot write: refused before drawing (was a ValueError traceback)
        (["plot", "{one}", "-o", "{tmp}/fig.xyz"], "path must end in an image suffix (.avif, "),
        # --solutions naming a file: one usage error, not a FileExistsError in every row
        (
            ["solve", "{tiny}", "--method", "insertion", "--solutions", "{one}", "--out", "{out}"],
            "solutions_dir must be a folder, got the file",
        ),
        # a TOP file with m = 10**15 agents (8 PB of list, beyond any address space, so it fails at once even
        # with memory overcommit): one line, not a MemoryError traceback
        (["evaluate", "{data}/ChaoQuadrillionVehicles.txt", "{one}"], "out of memory"),
        # bad sizes are argparse errors
        (["generate", "uniform", "--size", "0x5", "-o", "{tmp}/gen"], "needs at least 1 agent"),
        (["generate", "uniform", "--size", "5x-1", "-o", "{tmp}/gen"], "needs at least 1 agent"),
        (
            ["generate", "incidents", "--size", "2x5", "--city", "atlantis", "-o", "{tmp}/gen"],
            "--city must be one of: ",
        ),
        (
            ["solve", "{tiny}", "--method", "insertion", "--time-limit", "abc", "--out", "{out}"],
            "must be a number of seconds, got 'abc'",
        ),
        (["solve", "{tiny}", "--method", "insertion", "--jobs", "-1", "--out", "{out}"], "--jobs"),
    ],
)
def test_bad_arguments_give_one_error_line(cli, tiny_dir, tmp_path, argv, needle):
    (tmp_path / "empty").mkdir()
    notcsv = tmp_path / "notes.csv"
    notcsv.write_text("a,b\n1,2\n", encoding="utf-8")
    subst = {
        "tiny": str(tiny_dir),
        "out": str(tmp_path / "o.csv"),
        "empty": str(tmp_path / "empty"),
        "notcsv": str(notcsv),
        "tmp": str(tmp_path),
        "one": str(Path(__file__).parent / "data" / "TinyTwoAgentsOwnDepots.json"),
        "data": str(Path(__file__).parent / "data"),
    }
    rc, _, err = cli(*[a.format(**subst) for a in argv])
    assert rc != 0
    line = _one_error_line(err)
    assert needle in line
    if argv[:3] == ["solve", "{tiny}", "--method"] and argv[3] == "no_such_method":
        assert "insertion" in line and "bruteforce" in line


def test_two_batches_on_one_csv(cli, tiny_dir, tmp_path):
    # while another batch writes o.csv, a second one gets one line and exit 1, and o.csv is untouched
    from mssbcr.csvio import results_lock

    out = tmp_path / "o.csv"
    with results_lock(out):
        rc, _, err = cli("solve", tiny_dir, "--method", "insertion", "--out", out, "--no-progress")
    assert rc == 1 and "another batch is writing this results file right now" in _one_error_line(err)
    assert not out.exists()
    rc, _, err = cli("solve", tiny_dir, "--method", "insertion", "--out", out, "--no-progress")
    assert rc == 0, err


def test_missing_extra_is_one_line(cli, tiny_dir, tmp_path):
    spec = registry.MethodSpec(
        name="needs_xyz",
        target="mssbcr_nowhere:run",
        description="test spec",
        requires=("mssbcr_surely_missing_module",),
        extra="xyz",
    )
    registry.register(spec)
    try:
        rc, out, err = cli("solve", tiny_dir, "--method", "needs_xyz", "--out", tmp_path / "o.csv")
        assert rc == 1 and "mssbcr[xyz]" in _one_error_line(err)
        rc, out, err = cli("methods")
        assert rc == 0
        (line,) = [ln for ln in out.splitlines() if ln.startswith("needs_xyz ")]
        assert line.endswith("missing: pip install 'mssbcr[xyz]' (needs mssbcr_surely_missing_module)")
        assert "test spec" in line
    finally:
        registry.unregister("needs_xyz")
    assert not (tmp_path / "o.csv").exists()


@pytest.mark.parametrize(
    ("items", "expected"),
    [
        (["lr=1e-3"], {"lr": 0.001}),
        (["n=3", "flag=true", "none=null"], {"n": 3, "flag": True, "none": None}),
        (["sizes=[1, 2]"], {"sizes": [1, 2]}),
        (["mode=fast"], {"mode": "fast"}),  # not JSON: kept as text
        (['name="quoted"'], {"name": "quoted"}),
        (["expr=a=b"], {"expr": "a=b"}),  # only the first '=' splits
        (["empty="], {"empty": ""}),
    ],
)
def test_parse_params(items, expected):
    assert parse_params(items) == expected


@pytest.mark.parametrize("items", [["noequals"], ["=3"], ["1x=3"], ["a=1", "a=2"]])
def test_parse_params_rejects(items):
    with pytest.raises(UsageError, match="--param"):
        parse_params(items)


# ---------------------------------------------------------------------------------------------- evaluate
def test_evaluate_exit_codes(cli, line_instance, tmp_path):
    inst = write_instance(line_instance, tmp_path / "line.json")
    good = write_solution(mssbcr.Solution([[0, 1], [2]]), tmp_path / "good.json", "line")
    over = write_solution(mssbcr.Solution([[0, 1, 3], [2]]), tmp_path / "over.json", "line")
    twice = write_solution(mssbcr.Solution([[0, 1], [1]]), tmp_path / "twice.json", "line")

    rc, out, err = cli("evaluate", inst, good)
    assert rc == 0 and "reward 6 " in out and "(feasible, 3 nodes visited)" in out
    # the instance's diagnostic (node 3 is out of reach) is one warning line, not a Python warning dump
    assert err.splitlines() == [
        "mssbcr: warning: line: 1 node(s) cannot be reached by any agent within its budget (nodes 3)"
    ]
    rc, out, _ = cli("evaluate", inst, over)
    assert rc == 1 and "INFEASIBLE" in out and "agent 0" in out and "OVER BUDGET" in out
    rc, out, err = cli("evaluate", inst, twice)
    err = "\n".join(ln for ln in err.splitlines() if not ln.startswith("mssbcr: warning: line: 1 node"))
    assert rc == 1 and out == "" and "visited twice" in _one_error_line(err)
    rc, out, _ = cli("evaluate", inst, good, "--json")
    data = json.loads(out)
    assert rc == 0 and data["instance"] == "line" and data["reward"] == 6.0 and data["feasible"] is True


def test_a_solution_written_for_another_instance_is_flagged(cli, line_instance, tmp_path):
    # same shape, other instance: the numbers would be meaningless, so evaluate and plot say so
    inst = write_instance(line_instance, tmp_path / "line.json")
    other = write_solution(mssbcr.Solution([[0, 1], [2]]), tmp_path / "other.json", "not_line")
    for argv in (["evaluate", inst, other], ["plot", inst, other, "-o", tmp_path / "o.png"]):
        rc, _, err = cli(*argv)
        assert rc == 0, err
        assert f"mssbcr: warning: {other} was written for instance 'not_line', not 'line'" in err.splitlines()


@pytest.mark.parametrize(
    ("change", "needle"),
    [
        # a JSON true where a reward belongs (numpy would read it as 1.0)
        ({"rewards": [1.0, True, 1.0, 1.0]}, "rewards[1] must be a number, got True"),
        # a quoted number in the distance matrix
        ({"distances": [["0"] * 6] * 6}, "distances[0][0] must be a number, got '0'"),
        # a misspelt field would silently mean Euclidean distances
        ({"distance": None}, "unknown field 'distance' in the instance"),
    ],
)
def test_bad_instance_data_is_one_line_and_one_row(cli, line_instance, tmp_path, change, needle):
    from mssbcr.io import instance_to_dict

    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**instance_to_dict(line_instance), **change}), encoding="utf-8")
    sol = write_solution(mssbcr.Solution([[], []]), tmp_path / "empty_sol.json", "line")
    rc, out, err = cli("evaluate", bad, sol)
    assert rc == 1 and out == ""
    assert needle in _one_error_line(err)
    # in a batch: one row holding the error, exit 1, no traceback
    rc, _, err = cli("solve", bad, "--method", "insertion", "--out", tmp_path / "o.csv", "--no-progress")
    (row,) = _rows(tmp_path / "o.csv")
    assert rc == 1 and needle in row["error"] and "Traceback" not in err


# ---------------------------------------------------------------------------------------------- methods
def test_methods_lists_every_registered_method(cli):
    rc, out, _ = cli("methods")
    assert rc == 0
    names = [ln.split()[0] for ln in out.splitlines()]
    assert names == list(registry.all_specs())
    for name, spec in registry.all_specs().items():
        (line,) = [ln for ln in out.splitlines() if ln.split()[0] == name]
        assert spec.description in line
        assert ("available" in line) == spec.available
    rc, out, _ = cli("methods", "--json")
    assert rc == 0 and [r["name"] for r in json.loads(out)] == names


def test_every_shipped_method_says_when_to_use_it_in_one_short_line():
    for name, spec in registry.all_specs().items():
        if spec.target.startswith("solvers."):
            assert 0 < len(spec.description) <= 90 and "\n" not in spec.description, name


def test_version_prints_the_package_version(cli):
    rc, out, err = cli("--version")
    assert (rc, out, err) == (0, f"mssbcr {mssbcr.__version__}\n", "")


# ---------------------------------------------------------------------------------------------- generate
def test_generate_uniform_is_deterministic(cli, tmp_path):
    args = ["generate", "uniform", "--size", "2x5", "3x7", "--count", "2", "--seed", "4"]
    rc, out, _ = cli(*args, "-o", tmp_path / "a")
    assert rc == 0
    rc, _, _ = cli(*args, "-o", tmp_path / "b")
    assert rc == 0
    names = sorted(p.name for p in (tmp_path / "a").iterdir())
    assert names == ["uniform_M2_N5_s4.json", "uniform_M2_N5_s5.json", "uniform_M3_N7_s4.json", "uniform_M3_N7_s5.json"]
    assert out.split() == [str(tmp_path / "a" / n) for n in names]  # written size by size, then seed
    for n in names:
        assert (tmp_path / "a" / n).read_bytes() == (tmp_path / "b" / n).read_bytes()
    inst = _read(tmp_path / "a" / "uniform_M3_N7_s5.json")
    assert (inst.num_agents, inst.num_nodes) == (3, 7)
    assert inst == mssbcr.generators.uniform(3, 7, seed=5)
    rc, _, _ = cli("generate", "uniform", "--size", "2x5", "--seed", "5", "-o", tmp_path / "c")
    assert (tmp_path / "c" / "uniform_M2_N5_s5.json").read_bytes() == (tmp_path / "a" / names[1]).read_bytes()
    assert (tmp_path / "c" / "uniform_M2_N5_s5.json").read_bytes() != (tmp_path / "a" / names[0]).read_bytes()


def test_generate_incidents_is_deterministic(cli, tmp_path):
    cities = mssbcr.generators.cities()
    if not cities:
        pytest.skip("no city incident data shipped")
    args = ["generate", "incidents", "--city", cities[0], "--size", "2x6", "--max-points", "500"]
    assert cli(*args, "-o", tmp_path / "a")[0] == 0
    assert cli(*args, "-o", tmp_path / "b")[0] == 0
    (a,) = (tmp_path / "a").iterdir()
    assert a.read_bytes() == (tmp_path / "b" / a.name).read_bytes()
    inst = _read(a)
    assert (inst.num_agents, inst.num_nodes) == (2, 6) and inst.rewards.min() >= 1
    rc, _, err = cli("generate", "incidents", "--city", "atlantis", "--size", "2x6", "-o", tmp_path / "c")
    assert rc == 2 and "atlantis" in _one_error_line(err)


# ---------------------------------------------------------------------------------------------- plot
def test_plot_writes_png(cli, line_instance, tmp_path):
    inst = write_instance(line_instance, tmp_path / "line.json")
    sol = write_solution(mssbcr.Solution([[0, 1], [2]]), tmp_path / "sol.json", "line")
    for extra in ([sol], []):
        png = tmp_path / f"out{len(extra)}.png"
        rc, out, err = cli("plot", inst, *extra, "-o", png)
        assert rc == 0, err
        assert out.strip() == str(png)
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 5000


# ---------------------------------------------------------------------------------------------- plugins
PLUGIN_SOURCE = textwrap.dedent(
    """
    def run(args):
        print("hello", args.who)
        return 0

    def register(subparsers):
        p = subparsers.add_parser("hello", help="say hello (test plugin)")
        p.add_argument("who")
        p.set_defaults(func=run)
    """
)


@pytest.fixture
def plugins(monkeypatch, tmp_path):
    """A working plugin ``hello`` and a broken one ``broken`` (its module does not exist)."""
    (tmp_path / "mssbcr_test_plugin.py").write_text(PLUGIN_SOURCE, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    eps = [
        importlib.metadata.EntryPoint("hello", "mssbcr_test_plugin:register", "mssbcr.commands"),
        importlib.metadata.EntryPoint("broken", "mssbcr_no_such_plugin_module:register", "mssbcr.commands"),
    ]
    monkeypatch.setattr("mssbcr.cli.entry_points", lambda group: eps if group == "mssbcr.commands" else [])


def test_plugin_commands(cli, plugins):
    rc, out, err = cli("hello", "world")
    assert (rc, out, err) == (0, "hello world\n", "")
    # a built-in command never imports plugins, so a broken one cannot disturb it
    rc, out, err = cli("methods")
    assert rc == 0 and err == ""
    # the help lists the plugin and warns about the broken one, in one line
    rc, out, err = cli("--help")
    assert rc == 0 and "hello" in out and "say hello" in out
    (warning,) = err.splitlines()
    assert warning.startswith("mssbcr: warning: command 'broken' is unavailable")
    assert "ModuleNotFoundError" in warning
    # naming the broken command is a one-line error
    rc, out, err = cli("broken", "--some", "args")
    assert rc == 1 and "command 'broken' is unavailable" in _one_error_line(err)


def test_logging_is_configured_only_inside_main(cli):
    log = logging.getLogger("mssbcr")
    before = list(log.handlers)
    assert cli("methods")[0] == 0
    assert log.handlers == before


def test_python_dash_m(tmp_path):
    import subprocess
    import sys

    proc = subprocess.run(
        [sys.executable, "-m", "mssbcr", "evaluate", str(tmp_path / "x.json"), "y.json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert proc.stderr.strip().splitlines() == [f"mssbcr: error: {tmp_path / 'x.json'}: no such file"]


def test_params_file_feeds_the_method_and_param_overrides(cli, tiny_dir, tmp_path):
    toml = tmp_path / "p.toml"
    toml.write_text('[insertion]\nimprove = false\nratio = "reward"\n', encoding="utf-8")
    out = tmp_path / "r.csv"
    code, _, err = cli(
        "solve",
        str(tiny_dir),
        "--method",
        "insertion",
        "--params-file",
        str(toml),
        "--param",
        "ratio=reward_per_length",
        "--out",
        str(out),
    )
    assert code == 0, err
    rows = mssbcr.read_results(out)
    assert rows and all(json.loads(r["params"]) == {"improve": False, "ratio": "reward_per_length"} for r in rows)


# ---------------------------------------------------------------------------------------------- solve: trust
def test_a_misspelt_param_is_a_usage_error_before_any_row(cli, tiny_dir, tmp_path):
    out = tmp_path / "res.csv"
    rc, _, err = cli(
        "solve", tiny_dir, "--method", "insertion", "--param", "improv=false", "--out", out, "--no-progress"
    )
    assert rc == 2
    line = _one_error_line(err)
    assert "unknown parameter(s) for method 'insertion': improv" in line and "known: granular, improve," in line
    assert not out.exists() or _rows(out) == []


def test_out_that_is_not_a_results_csv_is_refused_byte_for_byte(cli, tiny_dir, tmp_path):
    out = tmp_path / "config.json"
    out.write_bytes(b'{"keep": "me"}')
    rc, _, err = cli("solve", tiny_dir, "--method", "insertion", "--out", out, "--no-progress")
    assert rc == 1 and "not a mssbcr results CSV" in _one_error_line(err)
    assert out.read_bytes() == b'{"keep": "me"}'


def test_another_time_limit_is_not_skipped_and_is_recorded(cli, tiny_dir, tmp_path):
    out = tmp_path / "res.csv"
    for limit, written in (("1", "4 row(s) written"), ("2", "4 row(s) written"), ("2", "0 row(s) written")):
        rc, _, err = cli(
            "solve", tiny_dir, "--method", "insertion", "--time-limit", limit, "--out", out, "--no-progress"
        )
        assert rc == 0 and written in err, err
    assert Counter(r["time_limit"] for r in _rows(out)) == {"1.0": 4, "2.0": 4}


# ---------------------------------------------------------------------------------------------- hostile input
DATA = Path(__file__).parent / "data"


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        # deep nesting: RecursionError tracebacks in evaluate and plot
        (["evaluate", "{data}/DeeplyNestedInstance.json", "{sol}"], "field nodes[0][0]... is nested too deeply"),
        (["evaluate", "{inst}", "{data}/DeeplyNestedSolution.json"], "field tours[1][0]... is nested too deeply"),
        (["plot", "{data}/DeeplyNestedInstance.json", "-o", "{tmp}/f.png"], "is nested too deeply"),
        (["plot", "{inst}", "{data}/DeeplyNestedSolution.json", "-o", "{tmp}/f.png"], "is nested too deeply"),
        # hundreds or thousands of digits: ValueError (int digit limit) and OverflowError (float(int))
        (["evaluate", "{data}/RewardWith5001Digits.json", "{sol}"], "field rewards[1] is an integer of 5001 digits"),
        (["evaluate", "{data}/BudgetWith401Digits.json", "{sol}"], "agents[0].budget must be finite, got an integer"),
        (["evaluate", "{data}/StartDepotWith401Digits.json", "{sol}"], "agents[0].start must be a depot index"),
        (["evaluate", "{data}/DistanceWith401Digits.json", "{sol}"], "distances[1][2] must be finite"),
        (["evaluate", "{inst}", "{data}/SolutionNodeWith5001Digits.json"], "field tours[0][0] is an integer of 5001"),
        (["plot", "{inst}", "{data}/SolutionNodeWith5001Digits.json", "-o", "{tmp}/f.png"], "5001 digits"),
        # a structurally wrong solution names its file
        (
            ["evaluate", "{inst}", "{data}/SolutionNodeWith401Digits.json"],
            "SolutionNodeWith401Digits.json: tours[0][0] = an integer of about 401 digits is not a node index",
        ),
        # coordinates whose distances overflow: plot raised "Axis limits cannot be NaN or Inf"
        (["plot", "{data}/CoordinateTooLargeForDistances.json", "-o", "{tmp}/f.png"], "must be at most 1e+150"),
        (["evaluate", "{data}/ChaoCoordinateTooLarge.txt", "{sol}"], "ChaoCoordinateTooLarge.txt: nodes[0][0]"),
        # binary, empty, a folder, NaN/Infinity, shapes that do not match
        (["evaluate", "{tmp}/garbage.json", "{sol}"], "garbage.json: not UTF-8 text"),
        (["evaluate", "{tmp}/garbage.txt", "{sol}"], "garbage.txt: not UTF-8 text"),
        (["evaluate", "{inst}", "{tmp}/garbage.json"], "garbage.json: not UTF-8 text"),
        (["evaluate", "{tmp}/empty.json", "{sol}"], "empty.json: malformed JSON at line 1, column 1"),
        (["evaluate", "{tmp}/empty.txt", "{sol}"], "empty.txt: expected header line 1 'n <number of points>'"),
        (["evaluate", "{inst}", "{tmp}/empty.json"], "empty.json: malformed JSON"),
        (["evaluate", "{tmp}", "{sol}"], "is a directory, not a file"),
        (["evaluate", "{inst}", "{tmp}"], "is a directory, not a file"),
        (["plot", "{tmp}", "-o", "{tmp}/f.png"], "is a directory, not a file"),
        (["evaluate", "{data}/NaNReward.json", "{sol}"], "field rewards[0] is NaN"),
        (["evaluate", "{data}/InfinityBudget.json", "{sol}"], "field agents[0].budget is Infinity"),
        (["evaluate", "{tmp}/mismatch.json", "{sol}"], "rewards must have one entry per node (100000), got 2"),
        # TOP files: garbage lines, negative and huge vehicle counts, 10**6 points declared and 3 given
        (["evaluate", "{data}/ChaoGarbageLine.txt", "{sol}"], "line 5: x must be a number, got 'hello'"),
        (["evaluate", "{data}/ChaoNegativeVehicles.txt", "{sol}"], "m must be a non-negative integer, got '-2'"),
        (["evaluate", "{data}/ChaoVehicleCountBeyondIndex.txt", "{sol}"], "m must be at most 9223372036854775807"),
        (["evaluate", "{data}/MstopSourceWith1e30Vehicles.txt", "{sol}"], "the sources start more"),
        (["evaluate", "{data}/ChaoMillionPointsDeclaredThreeGiven.txt", "{sol}"], "n = 1000000 points, but 3"),
        # a DPI matplotlib cannot render: ValueError "Image size ... is too large" after drawing
        (["plot", "{inst}", "-o", "{tmp}/f.png", "--dpi", "100000"], "dpi must keep the image under 65536 pixels"),
        # --params-file: not UTF-8, nested too deeply, [METHOD] not a table
        (
            ["solve", "{inst}", "--method", "greedy", "--params-file", "{tmp}/latin1.toml", "--out", "{tmp}/r.csv"],
            "latin1.toml: not UTF-8 text",
        ),
        (
            ["solve", "{inst}", "--method", "greedy", "--params-file", "{tmp}/deep.toml", "--out", "{tmp}/r.csv"],
            "deep.toml, line 1 (key 'x'): a value is nested too deeply",
        ),
        (
            ["solve", "{inst}", "--method", "greedy", "--params-file", "{tmp}/scalar.toml", "--out", "{tmp}/r.csv"],
            "scalar.toml: greedy must be a table of parameters ([greedy]), got int 3",
        ),
        (
            ["solve", "{inst}", "--method", "greedy", "--params-file", "{tmp}", "--out", "{tmp}/r.csv"],
            "is a directory, not a file",
        ),
        # train --config: a JSON that is not a config object
        (["train", "--config", "{sol}", "--steps", "1", "--run-dir", "{tmp}/run"], "unknown training config field"),
        (["train", "--config", "{data}/DeeplyNestedInstance.json", "--run-dir", "{tmp}/run"], "nested too deeply"),
        (["train", "--config", "{data}/TopLevelList.json", "--run-dir", "{tmp}/run"], "expected a JSON object"),
        (["train", "--config", "{tmp}/empty.json", "--run-dir", "{tmp}/run"], "empty.json: malformed JSON"),
    ],
)
def test_hostile_files_give_one_error_line(cli, tmp_path, argv, needle):
    if argv[0] == "train":
        pytest.importorskip("torch")
    (tmp_path / "garbage.json").write_bytes(bytes(range(128, 256)) * 8)
    (tmp_path / "garbage.txt").write_bytes(bytes(range(128, 256)) * 8)
    (tmp_path / "empty.json").write_text("", encoding="utf-8")
    (tmp_path / "empty.txt").write_text("", encoding="utf-8")
    mismatch = json.loads((DATA / "TinyOneAgentTwoNodes.json").read_text(encoding="utf-8"))
    mismatch["nodes"] = [[0.5, 0.5]] * 100_000
    (tmp_path / "mismatch.json").write_text(json.dumps(mismatch), encoding="utf-8")
    (tmp_path / "latin1.toml").write_bytes(b"x = '\xe9'\n")
    (tmp_path / "deep.toml").write_bytes(b"x = " + b"[" * 5000 + b"]" * 5000 + b"\n")
    (tmp_path / "scalar.toml").write_bytes(b"greedy = 3\n")
    subst = {
        "data": str(DATA),
        "tmp": str(tmp_path),
        "inst": str(DATA / "TinyOneAgentTwoNodes.json"),
        "sol": str(DATA / "SolutionTinyOneAgent.json"),
    }
    rc, _, err = cli(*[a.format(**subst) for a in argv])
    assert rc != 0
    line = _one_error_line(err)
    assert needle in line and len(line) < 300, line
    assert not (tmp_path / "r.csv").exists()


def test_hostile_instances_in_a_batch_are_one_line_rows(cli, tmp_path):
    # solve records a file it cannot read as an error row; the reason is the reader's sentence, not a traceback
    files = [DATA / n for n in ("DeeplyNestedInstance.json", "RewardWith5001Digits.json", "BudgetWith401Digits.json")]
    out = tmp_path / "r.csv"
    rc, _, err = cli("solve", *files, "--method", "greedy", "--out", out, "--no-progress")
    assert rc == 1 and "Traceback" not in err
    errors = {Path(r["instance"]).name: r["error"] for r in _rows(out)}
    assert "field nodes[0][0]... is nested too deeply" in errors["DeeplyNestedInstance.json"]
    assert "field rewards[1] is an integer of 5001 digits" in errors["RewardWith5001Digits.json"]
    assert "agents[0].budget must be finite" in errors["BudgetWith401Digits.json"]


def test_train_without_torch_names_the_extra(tmp_path):
    # a core install: `import torch` fails (sys.modules['torch'] = None makes it raise ModuleNotFoundError)
    import os
    import subprocess
    import sys

    (tmp_path / "sitecustomize.py").write_text("import sys\nsys.modules['torch'] = None\n", encoding="utf-8")
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(tmp_path), os.environ.get("PYTHONPATH", "")])}
    run = [sys.executable, "-m", "mssbcr", "train", "--steps", "1", "--run-dir", str(tmp_path / "run"), "--no-progress"]
    proc = subprocess.run(run, capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.strip().splitlines() == [
        "mssbcr: error: mssbcr train needs PyTorch, which is not installed; install it with pip install 'mssbcr[grip]'"
    ]
    assert not (tmp_path / "run").exists()
    helped = subprocess.run([*run[:4], "--help"], capture_output=True, text=True, timeout=120, env=env, cwd=tmp_path)
    assert helped.returncode == 0 and "--run-dir" in helped.stdout and helped.stderr == ""


CRASHING_PLUGIN_SOURCE = textwrap.dedent(
    """
    def run(args):
        raise ValueError("a plugin bug\\nover two lines")

    def register(subparsers):
        subparsers.add_parser("crash", help="raise an unexpected error (test plugin)").set_defaults(func=run)
    """
)


def test_an_unexpected_exception_is_still_one_line(cli, monkeypatch, tmp_path):
    (tmp_path / "mssbcr_crash_plugin.py").write_text(CRASHING_PLUGIN_SOURCE, encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    eps = [importlib.metadata.EntryPoint("crash", "mssbcr_crash_plugin:register", "mssbcr.commands")]
    monkeypatch.setattr("mssbcr.cli.entry_points", lambda group: eps if group == "mssbcr.commands" else [])
    rc, _, err = cli("crash")
    assert rc == 1
    assert _one_error_line(err) == (
        "mssbcr: error: unexpected ValueError: a plugin bug over two lines (this is a "
        "bug; rerun with -vv for the traceback)"
    )
    rc, _, err = cli("-vv", "crash")
    assert rc == 1 and "Traceback" in err and "ValueError: a plugin bug" in err
