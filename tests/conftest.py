"""Shared fixtures (kept small): a folder of tiny generated instances, a hand-made line instance, and a
runner that calls ``mssbcr.cli.main`` in-process and captures its output."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from mssbcr import Instance, generators


@pytest.fixture
def tiny_dir(tmp_path: Path) -> Path:
    """``tiny/`` with four uniform instances, 2 agents x 5 or 6 nodes, seeds 0 and 1 (bruteforce-sized)."""
    folder = tmp_path / "tiny"
    generators.write_set(folder, "uniform", [(2, 5), (2, 6)], count=2, seed=0)
    return folder


@pytest.fixture
def line_instance() -> Instance:
    """Two agents on the x-axis, depots at x=0 and x=10, budget 4 each.

    Nodes (reward): 0 at (1, 0) (1.0), 1 at (2, 0) (2.0), 2 at (9, 0) (3.0), 3 at (5, 5) (10.0, out of reach:
    its round trip from either depot is about 14.1). The optimum is 6: agent 0 takes 0 and 1 (length 4),
    agent 1 takes 2 (length 2).
    """
    return Instance(  # node 3 is unreachable on purpose
        depots=[[0.0, 0.0], [10.0, 0.0]],
        nodes=[[1.0, 0.0], [2.0, 0.0], [9.0, 0.0], [5.0, 5.0]],
        rewards=[1.0, 2.0, 3.0, 10.0],
        budgets=[4.0, 4.0],
        name="line",
    )


@pytest.fixture
def cli(capsys: pytest.CaptureFixture[str]) -> Callable[..., tuple[int, str, str]]:
    """``cli("solve", ...) -> (exit code, stdout, stderr)`` via ``mssbcr.cli.main`` in this process."""
    from mssbcr.cli import main

    def run(*argv: str | Path) -> tuple[int, str, str]:
        capsys.readouterr()
        rc = main([str(a) for a in argv])
        out, err = capsys.readouterr()
        return rc, out, err

    return run
