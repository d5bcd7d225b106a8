"""``python -m benchmarks.exact`` on a tiny case: uniform instances and a Chao-format TOP folder (``--top-dir``), run
through ``mssbcr.batch.run_batch`` with ``milp`` (checked against the bruteforce oracle); resuming, ``--redo``
and the summary."""

from __future__ import annotations

from pathlib import Path

import pytest

import mssbcr
from mssbcr import registry

if not registry.get("milp").available:
    pytest.skip("milp needs the 'exact' extra", allow_module_level=True)

from benchmarks import exact as E

#: A Chao-format file: 2 vehicles, 5 sites between a start (first line) and an end (last line) depot.
TINY_TOP = """n 7
m 2
tmax 6.0
0.0 0.0 0
1.0 0.0 10
2.0 1.0 20
1.0 2.0 30
3.0 3.0 40
0.5 3.5 50
4.0 4.0 0
"""


def _args(out: Path, top: Path, *extra: str) -> list[str]:
    return [
        "--backends",
        "milp",
        "--sizes",
        "2x5",
        "--count",
        "2",
        "--top-sets",
        "1",
        "--top-dir",
        str(top),
        "--time-limit",
        "20",
        "--workers",
        "1",
        "--out",
        str(out),
        "--tag",
        "t",
        "--no-progress",
        *extra,
    ]


@pytest.fixture
def top_dir(tmp_path: Path) -> Path:
    folder = tmp_path / "chao"
    folder.mkdir()
    (folder / "p1.2.z.txt").write_text(TINY_TOP)
    (folder / "p2.2.z.txt").write_text(TINY_TOP)  # another set: not taken with --top-sets 1
    return folder


def test_exact_benchmark_runs_batches_resumes_and_summarises(tmp_path, top_dir, capsys):
    out = tmp_path / "out"
    assert E.main(_args(out, top_dir)) == 0
    uni = mssbcr.read_results(out / "exact_t_uniform.csv")
    top = mssbcr.read_results(out / "exact_t_top.csv")
    assert sorted(r["instance"] for r in uni) == [f"exact_instances/uniform_M2_N5_s{s}.json" for s in (0, 1)]
    assert [r["instance"] for r in top] == ["p1.2.z.txt"]  # relative to --top-dir, set 2 left out
    assert {(r["method"], r["status"], r["time_limit"], r["params"], r["error"]) for r in [*uni, *top]} == {
        ("milp", "optimal", "20.0", '{"workers": 1}', "")
    }
    inst = mssbcr.read_instance(top_dir / "p1.2.z.txt")
    assert float(top[0]["reward"]) == pytest.approx(mssbcr.solve(inst, "bruteforce").reward)
    md = (out / "exact_t_summary.md").read_text()
    assert "| top_set1 | milp | 1 | 1 | 1 (<= 60 s) |" in md
    assert "| uniform_M2_N5 | milp | 2 | 2 |  |" in md

    assert E.main(_args(out, top_dir)) == 0  # resumed: no row runs twice
    assert len(mssbcr.read_results(out / "exact_t_uniform.csv")) == 2
    assert len(mssbcr.read_results(out / "exact_t_top.csv")) == 1
    capsys.readouterr()
    assert E.main(_args(out, top_dir, "--redo", "milp")) == 0
    assert "removed 1 row(s) of milp" in capsys.readouterr().out
    assert len(mssbcr.read_results(out / "exact_t_top.csv")) == 1


def test_exact_benchmark_refuses_a_csv_that_is_not_a_results_csv(tmp_path, top_dir, capsys):
    """A CSV in another layout (e.g. the committed ``exact_top.csv``, written before the script ran on
    ``run_batch``) is refused in one sentence and left as it is, not resumed or overwritten."""
    out = tmp_path / "out"
    out.mkdir()
    text = "instance,method,group,proven,cpu_note\np1.2.z,milp,top_set1,True,x\n"
    (out / "exact_t_top.csv").write_text(text)
    assert E.C.run_cli(lambda: E.main(_args(out, top_dir))) == 2
    assert "exact_t_top.csv: not a mssbcr results CSV" in capsys.readouterr().err
    assert (out / "exact_t_top.csv").read_text() == text
