"""The experiment scripts benchmarks/{table2_cities,fig1_scaling,fig2_routes,optimality_gap,baselines_table1,
grip_table1,grip_ablation}.py and their
shared helpers (benchmarks/_common.py): option parsing, the gap arithmetic over hand-made rows, and tiny
end-to-end runs (greedy and insertion only, a few small instances) that check resuming and the settings guard.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

import mssbcr
from benchmarks import _common as C
from benchmarks import baselines_table1 as B1
from benchmarks import fig1_scaling, fig2_routes, paper
from benchmarks import grip_ablation as GA
from benchmarks import grip_table1 as G1
from benchmarks import optimality_gap as G
from benchmarks import table2_cities as T

#: The paper's Table 1 GRIP row at <5,50> (R, RPCB, VLP), read from benchmarks/data/paper_results.json.
GRIP_5x50 = paper.table1()["GRIP"][(5, 50)]


# ---------------------------------------------------------------------------------------------- parsing
def test_parse_methods_keeps_order_and_refine_suffix():
    runs = C.parse_methods("greedy, insertion+refine,greedy")
    assert [r.name for r in runs] == ["greedy", "insertion+refine"]
    assert runs[1].method == "insertion" and runs[1].refine


@pytest.mark.parametrize(
    ("text", "error", "message"),
    [
        ("nosuch", mssbcr.UnknownMethodError, "unknown method 'nosuch'"),
        ("greedy+polish", mssbcr.InvalidParameterError, r"only suffix is '\+refine'"),  # a typo of +refine
        (" , ", mssbcr.InvalidParameterError, "at least one method"),
    ],
)
def test_parse_methods_rejects(text, error, message):
    with pytest.raises(error, match=message):
        C.parse_methods(text)


def test_parse_methods_reads_parameters_in_brackets_and_several_words():
    runs = C.parse_methods(["bnp,bnp[ng_size=0;smoothing=0.3]", "insertion+refine"])
    assert [(r.name, r.method, r.refine, r.params) for r in runs] == [
        ("bnp", "bnp", False, {}),
        ("bnp[ng_size=0;smoothing=0.3]", "bnp", False, {"ng_size": 0, "smoothing": 0.3}),
        ("insertion+refine", "insertion", True, {}),
    ]
    assert C.split_names(["a,b", " c ", ""]) == ["a", "b", "c"]


def test_parse_size_is_the_one_size_parser():
    assert C.parse_size("5x50") == C.parse_size("<5,50>") == C.parse_size("⟨5,50⟩") == (5, 50)
    assert C.parse_sizes(["5x50", "10x100,5x50"]) == [(5, 50), (10, 100)]
    assert C.parse_sizes("", allow_none=True) == []
    with pytest.raises(mssbcr.InvalidParameterError, match="at least one MxN"):
        C.parse_sizes(" ")
    with pytest.raises(mssbcr.InvalidParameterError, match=r"'0x5' must be MxN with M >= 1"):
        C.parse_size("0x5")


def test_parse_sizes_and_floats():
    assert C.parse_sizes("5x50, 10X100,5x50") == [(5, 50), (10, 100)]
    assert C.parse_floats("1,0.1,1", "--limits") == [0.1, 1.0]
    with pytest.raises(mssbcr.InvalidParameterError, match="'5-50' must be MxN"):
        C.parse_sizes("5-50")
    with pytest.raises(mssbcr.InvalidParameterError, match=r"--limits: values must be finite and > 0, got 0\.0"):
        C.parse_floats("0", "--limits")


def test_time_limit_for_gives_limits_to_anytime_methods_only():
    greedy, el = C.parse_methods("greedy,el")
    assert C.time_limit_for(greedy, 500, "auto") is None
    assert C.time_limit_for(el, 500, "auto") == pytest.approx(5.0)
    assert C.time_limit_for(el, 10, "auto") == pytest.approx(0.1)  # at least 0.1 s
    assert C.time_limit_for(el, 10, "2.5") == 2.5
    assert C.time_limit_for(el, 10, "none") is None
    with pytest.raises(mssbcr.InvalidParameterError, match="--time-limit must be 'auto', 'none' or seconds"):
        C.time_limit_for(el, 10, "soon")


def test_fmt_and_ranking_with_ties():
    assert C.fmt(-1e-9, 2) == "0.00"
    assert C.fmt(123456.0) == "123,456"
    assert C.fmt(math.nan) == ""
    assert T.ranking({"EL": 1.0, "Greedy": 3.0, "GRIP": 3.0, "none": math.nan}) == "GRIP = Greedy > EL"


# ---------------------------------------------------------------------------------------------- gap arithmetic
def _row(instance, method, status, reward, error=""):
    return {
        "instance": instance,
        "method": method,
        "status": status,
        "reward": reward,
        "error": error,
        "num_agents": 2.0,
        "num_nodes": 10.0,
        "time_s": 0.5,
    }


def test_optima_take_proven_rows_only_and_report_disagreement():
    rows = [
        _row("a", "milp", "optimal", 4.0),
        _row("a", "cpsat", "optimal", 4.0 + 1e-9),  # agrees within OPTIMALITY_TOL
        _row("b", "milp", "feasible", 3.0),  # not proven: b does not count
        _row("c", "milp", "optimal", 5.0),
        _row("c", "cpsat", "optimal", 5.5),  # disagreement: c is left out
    ]
    opt, bad = G.optima(rows)
    assert set(opt) == {"a"} and opt["a"] == pytest.approx(4.0)
    assert len(bad) == 1 and bad[0].startswith("c: ") and "cpsat proves 5.5" in bad[0]


def test_gap_records_count_no_solution_as_zero_reward_and_skip_errors():
    opt = {"a": 4.0}
    rows = [
        _row("a", "greedy", "feasible", 3.0),
        _row("a", "cpsat", "no_solution", math.nan),
        _row("a", "grip", "", math.nan, error="no weights"),
        _row("z", "greedy", "feasible", 1.0),  # not a proven instance
    ]
    recs = {r["method"]: r for r in G.gap_records(rows, opt)}
    assert set(recs) == {"greedy", "cpsat"}
    assert recs["greedy"]["gap"] == pytest.approx(0.25)
    assert recs["cpsat"]["gap"] == pytest.approx(1.0)
    s = G.summarize(list(recs.values()))
    assert s[("greedy",)]["zero"] == 0.0 and s[("greedy",)]["n"] == 1


def test_unproven_instances_are_measured_against_the_smallest_bound_in_their_own_tables():
    rows = [
        {**_row("a", "bnp", "optimal", 4.0), "bound": 4.0, "gap": 0.0},
        {**_row("b", "bnp", "feasible", 8.0), "bound": 10.0, "gap": 0.2},
        {**_row("b", "milp", "feasible", 7.0), "bound": 12.0, "gap": 5 / 12},  # the looser bound is ignored
        {**_row("c", "milp", "no_solution", math.nan), "bound": math.inf, "gap": math.nan},  # no reference
    ]
    opt, _ = G.optima(rows)
    bounds = G.best_bounds(rows, opt)
    assert opt == {"a": 4.0} and bounds == {"b": 10.0}
    recs = G.gap_records(
        [*rows, _row("b", "greedy", "feasible", 9.0), _row("a", "greedy", "feasible", 3.0)], opt, bounds
    )
    by = {(r["instance"], r["method"]): r for r in recs}
    assert ("c", "milp") not in by
    assert by[("b", "greedy")]["reference"] == "bound" and by[("b", "greedy")]["gap"] == pytest.approx(0.1)
    assert by[("a", "greedy")]["reference"] == "optimum" and by[("a", "greedy")]["gap"] == pytest.approx(0.25)
    study = {
        "optima": opt,
        "bounds": bounds,
        "records": recs,
        "exact_rows": rows[:3],
        "disagreements": [],
        "anytime": {},
        "curves": [],
    }
    files = {"dist_png": Path("d.png"), "time_png": Path("t.png"), "methods": Path("/nonexistent.csv")}
    md = G.summary_markdown(study, ["bnp", "milp", "greedy"], "cmd", files, None, {}, 3)
    certified = md.split("## Gap per method (all sizes)")[1].split("##")[0]
    assert "| greedy | 1 | 25.00 |" in certified  # only the proven instance: a certified gap
    assert "## Gap to the best certified bound" in md and "| greedy | 10.00 / 10.00 (1) |" in md
    assert "| bnp | ⟨2,10⟩ | 2 | 50% | 10.00 | 20.00 |" in md  # the exact run's own certified gap


def test_curve_gaps_follow_the_best_incumbent():
    import numpy as np

    grid = [0.001, 0.01, 0.1, 1.0]
    curves = [
        {
            "instance": "a",
            "method": "ortools",
            "incumbents": [[0.005, 2.0], [0.05, 4.0]],
            "reward": 4.0,
            "time_s": 0.5,
            "error": "",
        }
    ]
    g = G.curve_gaps(curves, {"a": 4.0}, np.array(grid))["ortools"]
    assert g.tolist() == pytest.approx([1.0, 0.5, 0.0, 0.0])


# ---------------------------------------------------------------------------------------------- end to end
def test_gap_study_end_to_end_resumes_and_guards_settings(tmp_path, capsys):
    args = [
        "--count",
        "2",
        "--sizes",
        "2x6",
        "--exact",
        "bruteforce",
        "--methods",
        "greedy,insertion",
        "--anytime",
        "el",
        "--anytime-limits",
        "0.05",
        "--curve-methods",
        "",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert G.main(args) == 0
    study = G.load_study(tmp_path)
    assert len(study["optima"]) == 2  # bruteforce proves both
    assert {r["method"] for r in study["records"]} == {"bruteforce", "greedy", "insertion"}
    assert all(r["gap"] >= -1e-9 for r in study["records"])  # nobody beats the optimum
    assert [r["gap"] for r in study["records"] if r["method"] == "bruteforce"] == [0.0, 0.0]
    before = (tmp_path / "gap_methods.csv").read_text()
    capsys.readouterr()
    assert G.main(args) == 0  # a rerun computes nothing new
    assert (tmp_path / "gap_methods.csv").read_text() == before
    assert "Gap per method" in (tmp_path / "gap_summary.md").read_text()
    with pytest.raises(mssbcr.InvalidParameterError, match="was made with other settings"):
        G.main([*args[:-1], "--exact-time-limit", "5", "--no-progress"])


def test_redo_drops_only_that_methods_rows(tmp_path):
    args = ["--count", "1", "--sizes", "2x6", "--methods", "greedy,insertion", "--out", str(tmp_path), "--no-progress"]
    assert fig1_scaling.main(args) == 0
    csv = tmp_path / "fig1_scaling.csv"
    assert C.drop_method_rows(csv, ["insertion"]) == 1
    assert [r["method"] for r in mssbcr.read_results(csv)] == ["greedy"]
    assert fig1_scaling.main(args) == 0
    assert sorted(r["method"] for r in mssbcr.read_results(csv)) == ["greedy", "insertion"]
    assert (tmp_path / "fig1_scaling.png").stat().st_size > 0


def test_city_scripts_tiny(tmp_path):
    assert (
        T.main(
            [
                "--count",
                "1",
                "--cities",
                "los_angeles",
                "--sizes",
                "2x10",
                "--methods",
                "greedy",
                "--max-points",
                "2000",
                "--out",
                str(tmp_path),
                "--no-progress",
            ]
        )
        == 0
    )
    md = (tmp_path / "table2_cities.md").read_text()
    assert "## Los Angeles" in md and "| ⟨2,10⟩ | greedy | 1 |" in md
    rows = mssbcr.read_results(tmp_path / "table2_cities.csv")
    assert [r["instance"] for r in rows] == ["table2_instances/los_angeles/los_angeles_M2_N10_s0_p2000.json"]
    assert (
        fig2_routes.main(
            ["--method", "greedy", "--cities", "los_angeles", "--size", "2x10", "--out", str(tmp_path), "--no-progress"]
        )
        == 0
    )
    assert (tmp_path / "fig2_routes.png").stat().st_size > 0
    assert "| Los Angeles |" in (tmp_path / "fig2_routes.md").read_text()


def test_command_line_leaves_out_one_off_actions():
    text = C.command_line("fig1_scaling", ["--count", "3", "--redo", "grip", "--no-progress", "--tag", "_a"])
    assert text == "OMP_NUM_THREADS=1 python -m benchmarks.fig1_scaling --count 3 --tag _a"


def test_settings_guard_names_the_clash_and_forgets_redone_methods(tmp_path):
    csv = tmp_path / "x.csv"
    csv.write_text("")  # the guard only applies to an existing CSV
    C.check_settings(csv, {"weights[grip]": "aaaa", "time_limit[el]": "auto"})
    with pytest.raises(mssbcr.InvalidParameterError, match=r"weights\[grip\]: 'aaaa' before, 'bbbb' now"):
        C.check_settings(csv, {"weights[grip]": "bbbb", "time_limit[el]": "auto"})
    C.check_settings(csv, {"weights[grip]": "bbbb", "time_limit[el]": "auto"}, forget=["grip"])  # after --redo grip
    with pytest.raises(mssbcr.InvalidParameterError, match=r"time_limit\[el\]: 'auto' before, '1' now"):
        C.check_settings(csv, {"time_limit[el]": "1"}, forget=["grip"])


def test_weights_settings_fingerprint_grip_only():
    got = C.weights_settings(C.parse_methods("greedy,grip"))
    assert list(got) == ["weights[grip]"]
    assert len(got["weights[grip]"]) == 16 or got["weights[grip]"] == "missing"


# ---------------------------------------------------------------------------------------------- Table 1 / Table 3
def test_baselines_table1_resumes_and_keeps_table1_layout(tmp_path, capsys):
    args = [
        "--count",
        "2",
        "--scales",
        "5x50,5x200",
        "--methods",
        "greedy,insertion+refine",
        "--out",
        str(tmp_path),
        "--no-progress",
    ]
    assert B1.main(args) == 0
    csv = tmp_path / "baselines_table1_records.csv"
    rows = mssbcr.read_results(csv)  # the shared results layout
    assert len(rows) == 8 and {r["method"] for r in rows} == {"greedy", "insertion+refine"}
    md = (tmp_path / "baselines_table1.md").read_text()
    assert "## NT" in md and "## GT" in md and "| paper GRIP | {:.3f} | {:.3f} | {:.3f} |  |".format(*GRIP_5x50) in md
    assert "| greedy | " in md and "Instances per scale: 2." in md
    assert "Command: `OMP_NUM_THREADS=1 python -m benchmarks.baselines_table1 --count 2" in md
    before = csv.read_text()
    capsys.readouterr()
    assert B1.main(args) == 0  # a rerun computes nothing new
    assert csv.read_text() == before
    with pytest.raises(mssbcr.InvalidParameterError, match="not among Table 1's"):
        B1.main(["--scales", "3x30", "--out", str(tmp_path)])


def test_a_csv_from_before_the_time_limit_column_is_refused_as_it_is(tmp_path):
    """A results CSV without the batch columns (an older mssbcr's) cannot be resumed: its rows have no time
    limit. The run stops with one sentence saying so and leaves the file as it is (the committed CSVs have the
    columns; the benchmarks keep no code that guesses them)."""
    from mssbcr.csvio import LEGACY_FIELDS, ResultsFile, format_row

    args = ["--count", "1", "--scales", "5x50", "--methods", "greedy,el", "--out", str(tmp_path), "--no-progress"]
    assert B1.main(args) == 0
    csv = tmp_path / "baselines_table1_records.csv"
    rows = mssbcr.read_results(csv)
    assert {r["method"]: r["time_limit"] for r in rows} == {"greedy": "none", "el": "0.5"}  # el: 1 s per 100 nodes
    old = [{k: r[k] for k in LEGACY_FIELDS} for r in rows]
    legacy = ",".join(LEGACY_FIELDS) + "\n" + "".join(format_row(r, LEGACY_FIELDS) for r in old)
    csv.write_text(legacy)
    assert ResultsFile.read(csv).legacy
    with pytest.raises(mssbcr.FormatError, match="without the time_limit column"):
        B1.main(args)
    assert csv.read_text() == legacy


def test_grip_scripts_label_variants_and_resume(tmp_path, capsys):
    pytest.importorskip("torch")
    args = [
        "--count-nt",
        "1",
        "--scales",
        "5x50",
        "--methods",
        "grip",
        "grip_best",
        "insertion",
        "--time-limit",
        "0.1",
        "--out-dir",
        str(tmp_path),
        "--no-progress",
    ]
    assert G1.main(args) == 0
    csv = tmp_path / "grip_table1_records.csv"
    rows = mssbcr.read_results(csv)
    assert sorted(r["method"] for r in rows) == ["grip", "grip_best", "insertion"]
    assert '"samples": 1024' in next(r["params"] for r in rows if r["method"] == "grip_best")
    md = (tmp_path / "grip_table1.md").read_text()
    assert "| ⟨5,50⟩ | 1 | grip | " in md and md.count(f"| {GRIP_5x50[0]:.3f} |") == 1
    assert "| 5x50 | " in md and "%" in md.split("Relative reward difference")[1]
    before = csv.read_text()
    assert G1.main(args) == 0  # resumed: nothing new
    assert csv.read_text() == before
    untrained = Path(__file__).resolve().parents[2] / "solvers/grip/weights/ablation/grip_untrained.pt"
    extra = [
        "--count-nt",
        "1",
        "--scales",
        "5x50",
        "--methods",
        "grip",
        "insertion",
        "--extra-checkpoint",
        f"u={untrained}",
        "--out",
        "extra",
        "--out-dir",
        str(tmp_path),
        "--no-progress",
    ]
    assert G1.main(extra) == 0
    rows = mssbcr.read_results(tmp_path / "extra_records.csv")
    assert sorted(r["method"] for r in rows) == ["grip", "grip[u]", "insertion"]
    md = (tmp_path / "extra.md").read_text()
    assert "| 5x50 | grip[u] | " in md and md.count(f"| {GRIP_5x50[0]:.3f} |") == 2
    with pytest.raises(mssbcr.InvalidParameterError, match="LABEL=PATH"):
        G1.main([*extra[:-5], "--extra-checkpoint", "nolabel", "--out-dir", str(tmp_path)])

    only = ["GRIP-S3", "GRIP-Full", "Full + refine (1 s)"]
    args = ["--count", "1", "--only", *only, "--out-dir", str(tmp_path), "--no-progress"]
    assert GA.main(args) == 0
    rows = mssbcr.read_results(tmp_path / "grip_ablation_records.csv")
    assert len(rows) == 6 and {r["method"] for r in rows} == set(only)
    md = (tmp_path / "grip_ablation.md").read_text()
    assert "| ⟨5,50⟩ | GRIP-Full | " in md and "| +0.00% |" in md and md.rstrip().endswith("|")
    assert "| ⟨5,100⟩ | GRIP-S3 | " in md and "| 9.157 |" in md
    capsys.readouterr()
    assert GA.main([*args, "--redo", "GRIP-S3"]) == 0
    assert "removed 2 row(s) of GRIP-S3" in capsys.readouterr().out
    assert len(mssbcr.read_results(tmp_path / "grip_ablation_records.csv")) == 6
    # the same label with other parameters is not resumed silently
    with pytest.raises(mssbcr.InvalidParameterError, match=r"params\[GRIP-Full\]"):
        GA.main([*args, "--checkpoint", "other.pt"])


def test_grip_imitation_study(tmp_path):
    pytest.importorskip("torch")
    from benchmarks import grip_imitation as GI

    out = tmp_path / "gi.md"
    assert GI.main(["--checkpoint", "u=shipped:grip_untrained", "--out", str(out)]) == 0
    md = out.read_text()
    assert "150 held-out instances" in md and "| u | " in md
    row = next(line for line in md.splitlines() if line.startswith("| u | "))
    cells = [c.strip() for c in row.strip("|").split("|")]
    # putting the teacher's labels in for the visited nodes helps an untrained policy
    assert float(cells[4]) > float(cells[3])


def test_grip_one_pass_compares_configurations_resumes_and_summarises(tmp_path, capsys):
    pytest.importorskip("torch")
    from benchmarks import grip_one_pass as OP

    out = tmp_path / "op"
    args = [
        "--parts",
        "open",
        "small",
        "--count-open",
        "2",
        "--count-small",
        "1",
        "--exact-limit",
        "20",
        "--grip",
        "v2",
        "faithful:faithful=true",
        "--out",
        str(out),
    ]
    assert OP.main(args) == 0
    import csv

    with out.with_suffix(".csv").open(newline="") as f:
        got = list(csv.DictReader(f))
    methods = {r["method"] for r in got}
    assert methods == {"insertion", "grip[v2]", "grip[faithful]", "optimum"}
    assert len(got) == 2 * 3 + 4 * 4 and all(r["feasible"] == "True" for r in got)
    text = capsys.readouterr().out
    assert "### open" in text and "Mean gap to the proven optimum" in text and "grip[v2] / insertion" in text
    assert OP.main(args) == 0  # resumed: nothing new
    with out.with_suffix(".csv").open(newline="") as f:
        assert len(list(csv.DictReader(f))) == len(got)
    assert OP.main([*args, "--redo", "grip[v2]"]) == 0  # those rows again, the others kept
    with out.with_suffix(".csv").open(newline="") as f:
        again = list(csv.DictReader(f))
    assert len(again) == len(got) and [r["method"] for r in again[-6:]].count("grip[v2]") == 6


def test_bnp_benchmark_runs_exact_and_heuristic_methods_and_resumes(tmp_path, capsys):
    """benchmarks/bnp.py passes ``workers`` to the exact methods only (a heuristic rejects it), keeps bnp's
    statistics in its rows and skips the rows already in the CSV on a rerun."""
    import csv

    from benchmarks import bnp as BNP

    argv = [
        "--tag",
        "t",
        "--sizes",
        "2x6",
        "--count",
        "2",
        "--methods",
        "bnp,insertion",
        "--time-limit",
        "10",
        "--out",
        str(tmp_path),
    ]
    assert BNP.main(argv) == 0
    rows = list(csv.DictReader(open(tmp_path / "bnp_t.csv", newline="")))
    assert sorted((r["instance"], r["method"]) for r in rows) == [
        ("uniform_M2_N6_s0", "bnp"),
        ("uniform_M2_N6_s0", "insertion"),
        ("uniform_M2_N6_s1", "bnp"),
        ("uniform_M2_N6_s1", "insertion"),
    ]
    assert all(not r["error"] for r in rows)
    assert all(r["status"] == "optimal" and r["columns"] for r in rows if r["method"] == "bnp")
    best = {r["instance"]: float(r["reward"]) for r in rows if r["method"] == "bnp"}
    assert all(float(r["reward"]) <= best[r["instance"]] + 1e-9 for r in rows if r["method"] == "insertion")
    capsys.readouterr()
    assert BNP.main(argv) == 0
    assert "{" not in capsys.readouterr().out.split("# bnp benchmark")[0]  # nothing solved again
    assert len(list(csv.DictReader(open(tmp_path / "bnp_t.csv", newline="")))) == 4
    # a CSV of an older release (without the cut columns) is resumed under today's columns
    old = tmp_path / "old"
    old.mkdir()
    legacy = [f for f in BNP.FIELDS if not f.startswith("sr_")]
    with open(old / "bnp_t.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=legacy, extrasaction="ignore")
        w.writeheader()
        w.writerows(r for r in rows if r["instance"] == "uniform_M2_N6_s0")
    assert BNP.main([*argv[:-1], str(old)]) == 0
    again = list(csv.DictReader(open(old / "bnp_t.csv", newline="")))
    assert tuple(again[0]) == BNP.FIELDS and len(again) == 4
    assert sorted(r["instance"] for r in again) == sorted(r["instance"] for r in rows)


def test_bnp_benchmark_cutoff_from_the_best_known_optimum(tmp_path):
    """``--cutoff best-known``: bnp on a TOP file whose best-known value is proven gets the optimum minus one as
    its cutoff (the anchor's ``-u``), recorded in the row, and still finds and proves the optimum; a file without
    a proven optimum (none here) or another method would run without one."""
    import csv

    from benchmarks import bnp as BNP
    from mssbcr.top import read_top_best_known

    known = read_top_best_known()
    files = ["p1.2.f", "p1.3.a", "p1.3.o"]
    assert all(known[f].proven for f in files)
    argv = ["--tag", "c", "--sizes", "", "--top-sets", "1", "--top-files", ",".join(files), "--methods", "bnp",
            "--time-limit", "20", "--out", str(tmp_path), "--cutoff", "best-known"]  # fmt: skip
    assert BNP.main(argv) == 0
    rows = list(csv.DictReader(open(tmp_path / "bnp_c.csv", newline="")))
    assert sorted(r["instance"] for r in rows) == files
    for r in rows:
        assert float(r["cutoff"]) == known[r["instance"]].value - 1
        assert r["status"] == "optimal" and float(r["reward"]) == known[r["instance"]].value
    assert BNP.anchor_cutoffs()["p1.3.o"] == known["p1.3.o"].value - 1 and "p1.2.h" not in BNP.anchor_cutoffs()
    assert all(known[f].proven for f in BNP.anchor_cutoffs())


def test_bnp_compare_puts_two_runs_in_one_csv_and_counts_the_proofs(tmp_path, capsys):
    """benchmarks/bnp_compare.py relabels the two runs, writes both in one CSV and names the instances that one
    run proves and the other does not (the TOP rows beside the shipped best-known values)."""
    import csv

    from benchmarks import bnp_compare as CMP
    from benchmarks.bnp import FIELDS

    def write(path, rows):
        with open(path, "w", newline="") as fh:
            w = csv.DictWriter(fh, fieldnames=FIELDS, extrasaction="ignore")
            w.writeheader()
            w.writerows(rows)

    def row(name, proven, t, reward, bound):
        st = "optimal" if proven else "feasible"
        return {"group": "top_set4", "instance": name, "method": "bnp", "status": st, "proven": str(proven),
                "time_s": t, "reward": reward, "bound": bound, "gap": 0.0}  # fmt: skip

    write(tmp_path / "a.csv", [row("p4.2.a", True, 0.1, 206, 206), row("p4.2.h", False, 60, 827, 839)])
    write(tmp_path / "b.csv", [row("p4.2.a", True, 0.2, 206, 206), row("p4.2.h", True, 33.3, 835, 835)])
    argv = ["--base", str(tmp_path / "a.csv"), "--base-label", "old", "--new", str(tmp_path / "b.csv")]
    assert CMP.main([*argv, "--out", str(tmp_path / "c")]) == 0
    rows = list(csv.DictReader(open(tmp_path / "c.csv", newline="")))
    assert [(r["instance"], r["method"]) for r in rows] == [
        ("p4.2.a", "old"),
        ("p4.2.h", "old"),
        ("p4.2.a", "bnp"),
        ("p4.2.h", "bnp"),
    ]
    md = (tmp_path / "c.md").read_text()
    assert "- `old`: 1 proven, summed time 60.1 s" in md and "- `bnp`: 2 proven, summed time 33.5 s" in md
    assert "- proven by `bnp` only: p4.2.h" in md and "- proven by `old` only: none" in md
    assert "proof of a TOP file equals the literature's best-known value: yes" in md
    assert "| p4.2.h | 835 | feasible | 60.0 | 827 / 839 | **proven** | 33.3 | 835 / 835 |" in md
    # one run alone (no --base): its proofs beside the best-known values; a wrong proof is flagged
    write(tmp_path / "d.csv", [row("p4.2.a", True, 0.2, 206, 206), row("p4.2.h", True, 3.0, 830, 830)])
    assert CMP.main(["--new", str(tmp_path / "d.csv"), "--new-label", "one", "--out", str(tmp_path / "e")]) == 0
    md = (tmp_path / "e.md").read_text()
    assert md.startswith("# `one`") and "- `one`: 2 proven, summed time 3.2 s" in md
    assert "best-known value: NO" in md and "| p4.2.h | 835 | **proven** | 3.0 | 830 / 830 |" in md
