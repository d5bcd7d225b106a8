"""``python -m benchmarks.grip_search`` (GRIP's search mode against PyVRP at equal wall-clock) on a tiny case:
the table, the Chao row, the figure, and a rerun that measures nothing again."""

from __future__ import annotations

import pytest

from solvers.grip import checkpoint as ckpt

pytest.importorskip("pyvrp", reason="search mode's last phase is PyVRP: pip install 'mssbcr[references]'")
needs_weights = pytest.mark.skipif(not ckpt.resolve_checkpoint(None).is_file(), reason="no shipped GRIP weights")

from benchmarks import grip_search  # noqa: E402  (after the skip)


@needs_weights
def test_benchmark_script_tiny(tmp_path):
    stem = tmp_path / "gs"
    argv = [
        "--sizes",
        "2x10",
        "--count",
        "1",
        "--limit",
        "0.15",
        "--curve-size",
        "2x10",
        "--curve-count",
        "1",
        "--curve-limits",
        "0.1",
        "--large-sizes",
        "--top",
        "p1.2.h",
        "--out",
        str(stem),
    ]
    assert grip_search.main(argv) == 0
    text = stem.with_suffix(".md").read_text()
    assert "| table | <2,10> | 0.15 | 1 |" in text and "p1.2.h" in text and stem.with_suffix(".png").is_file()
    lines = stem.with_suffix(".csv").read_text().splitlines()
    assert len(lines) == 1 + 3 * 3  # header + three methods on three instances
    assert grip_search.main(argv) == 0  # a rerun measures nothing again
    assert len(stem.with_suffix(".csv").read_text().splitlines()) == len(lines)
