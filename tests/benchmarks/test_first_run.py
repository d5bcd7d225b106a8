"""The first-run benchmark's table (benchmarks/first_run.py): min / median / max per method, load and cache."""

from __future__ import annotations

import sys

from benchmarks import first_run


def test_the_table_summarises_each_method_load_and_cache():
    rows = [
        {"method": "insertion", "load": "idle", "cache": c, "rep": r, "wall_s": w, "cpu_s": w / 2}
        for c, r, w in (("cold", 0, 9.0), ("warm", 0, 3.0), ("warm", 1, 1.0), ("warm", 2, 2.0))
    ]
    text = first_run.report(rows, {}, {}, 3, cold=1)
    assert "--repeat 3 --cold 1" in text
    assert "| insertion | idle | cold | 9.00 / 9.00 / 9.00 | 4.50 / 4.50 / 4.50 | <= 3 s |" in text
    assert "| insertion | idle | warm | 1.00 / 2.00 / 3.00 | 0.50 / 1.00 / 1.50 | <= 1 s |" in text


def test_a_timed_child_reports_its_own_cpu_and_failures_raise():
    wall, cpu, out = first_run._timed([sys.executable, "-c", "print(sum(range(10**6)))"], {})
    assert out.strip() == str(sum(range(10**6))) and wall > 0 and 0 < cpu
    try:
        first_run._timed([sys.executable, "-c", "raise SystemExit(3)"], {})
    except RuntimeError as exc:
        assert "failed (3)" in str(exc)
    else:
        raise AssertionError("a failing child must raise")
