"""mssbcr.plotting: what is drawn where, written files, and the lazy matplotlib import."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure

import mssbcr
from mssbcr import Instance, InvalidParameterError, InvalidSolutionError, Solution
from mssbcr.plotting import UNVISITED_COLOR, agent_colors, node_sizes, plot_solution, save_plot


def _ax():
    return Figure().add_subplot()


def test_one_line_per_busy_agent_through_its_depots(line_instance):
    sol = Solution([[1, 0], [2]])
    ax = plot_solution(line_instance, sol, ax=_ax())
    assert len(ax.lines) == 2
    colors = agent_colors(2)
    first, second = ax.lines
    # agent 0: depot 0 -> node 1 -> node 0 -> depot 0; agent 1: depot 1 -> node 2 -> depot 1
    np.testing.assert_allclose(first.get_xydata(), [[0, 0], [2, 0], [1, 0], [0, 0]])
    np.testing.assert_allclose(second.get_xydata(), [[10, 0], [9, 0], [10, 0]])
    assert to_rgba(first.get_color()) == colors[0] and to_rgba(second.get_color()) == colors[1]
    assert "agent 0: R=3, L=4/4" in first.get_label()
    assert "R=6" in ax.get_title()


def test_idle_agent_has_no_line_and_open_tours_end_at_their_end_depot():
    inst = Instance(
        depots=[[0, 0], [4, 0]],
        nodes=[[2, 1], [1, 3]],
        rewards=[1, 1],
        budgets=[10, 10],
        starts=[0, 0],
        ends=[1, 0],
        name="open",
    )
    ax = plot_solution(inst, Solution([[0], []]), ax=_ax())
    (line,) = ax.lines
    np.testing.assert_allclose(line.get_xydata(), [[0, 0], [2, 1], [4, 0]])


def test_nodes_coloured_by_agent_and_sized_by_reward(line_instance):
    ax = plot_solution(line_instance, Solution([[0], [2]]), ax=_ax())
    nodes, depots = ax.collections
    face = nodes.get_facecolors()
    colors = agent_colors(2)
    np.testing.assert_allclose(face[0], colors[0])
    np.testing.assert_allclose(face[2], colors[1])
    np.testing.assert_allclose(face[1], to_rgba(UNVISITED_COLOR))
    np.testing.assert_allclose(face[3], to_rgba(UNVISITED_COLOR))
    sizes = nodes.get_sizes()
    assert list(np.argsort(sizes)) == list(np.argsort(line_instance.rewards))
    # depots are coloured by the agent starting there
    np.testing.assert_allclose(depots.get_facecolors(), colors)


def test_node_sizes():
    s = node_sizes(np.array([0.0, 5.0, 10.0]))
    assert s[0] < s[1] < s[2] and s[1] == pytest.approx((s[0] + s[2]) / 2)
    assert np.ptp(node_sizes(np.array([2.0, 2.0]))) == 0
    assert node_sizes(np.array([])).size == 0


def test_agent_colors_are_distinct():
    for m in (1, 7, 15, 33):
        assert len(set(agent_colors(m))) == m


def test_over_budget_is_marked(line_instance):
    ax = plot_solution(line_instance, Solution([[0, 1, 3], []]), ax=_ax())
    assert "OVER BUDGET" in ax.lines[0].get_label() and "INFEASIBLE" in ax.get_title()


def test_structurally_wrong_solution_raises(line_instance):
    with pytest.raises(InvalidSolutionError, match="one tour per agent"):
        plot_solution(line_instance, Solution([[0]]), ax=_ax())
    with pytest.raises(InvalidParameterError, match="instance must be an Instance"):
        plot_solution("line.json", None)


def test_instance_only_and_no_nodes():
    empty = Instance(depots=[[0, 0]], nodes=[], rewards=[], budgets=[1.0], distances=[[0.0]], name="e")
    ax = plot_solution(empty, None, ax=_ax())
    assert len(ax.lines) == 0 and len(ax.collections) == 1 and ax.get_title() == "e"


def test_save_plot_writes_png_and_svg(tmp_path, line_instance):
    png = save_plot(line_instance, Solution([[0, 1], [2]]), tmp_path / "sub" / "fig.png", dpi=60)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    svg = save_plot(mssbcr.generators.uniform(3, 20, seed=2), None, tmp_path / "fig.svg")
    assert b"<svg" in svg.read_bytes()[:400]
    with pytest.raises(InvalidParameterError, match="dpi must be an integer >= 10, got 0"):
        save_plot(line_instance, None, tmp_path / "x.png", dpi=0)


def test_matplotlib_is_imported_lazily():
    code = (
        "import sys, mssbcr, mssbcr.plotting, mssbcr.cli, mssbcr.batch; "
        "print(sorted(m for m in ('matplotlib', 'torch', 'tqdm') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60, check=True)
    assert out.stdout.strip() == "[]"


def test_an_image_too_large_to_render_is_refused_before_drawing(tmp_path, line_instance):
    # matplotlib raised "ValueError: Image size of 70000x70000 pixels is too large" after drawing everything
    with pytest.raises(InvalidParameterError, match=r"dpi must keep the image under 65536 pixels a side .*got 10000"):
        save_plot(line_instance, None, tmp_path / "big.png", dpi=10000)
    assert not (tmp_path / "big.png").exists()
