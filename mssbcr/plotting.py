"""Drawings of instances and solutions, in the manner of the GRIP paper's Fig. 2.

Depots are squares, nodes are discs whose area grows with their reward, and each agent's tour is a line in
its own colour from its start depot through its nodes to its end depot; visited nodes take their agent's
colour, unvisited ones stay grey. matplotlib is imported only when a drawing is made, and no pyplot state
is used (figures are plain :class:`matplotlib.figure.Figure` objects rendered by Agg), so this works on
headless machines and inside worker processes.

With an explicit distance matrix (street networks), the straight segments only show the order of the visits.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .exceptions import InvalidParameterError
from .instance import Instance
from .params import check_int
from .solution import Solution, evaluate

if TYPE_CHECKING:  # pragma: no cover
    from matplotlib.axes import Axes

#: Marker areas (points^2) of the smallest and the largest reward.
NODE_SIZE_RANGE = (12.0, 140.0)
DEPOT_SIZE = 110.0
#: Agents beyond this many are drawn but left out of the legend.
MAX_LEGEND_AGENTS = 12
UNVISITED_COLOR = "#b5b5b5"
#: matplotlib's Agg renderer draws images of fewer than this many pixels a side.
MAX_PIXELS = 2**16


def _num(x: float) -> str:
    """Short text of a number: ``25170`` -> ``25,170``, ``0.45163`` -> ``0.4516``."""
    return f"{x:,.0f}" if abs(x) >= 1000 else f"{x:.4g}"


def agent_colors(num_agents: int) -> list[tuple[float, float, float, float]]:
    """One distinct RGBA colour per agent (tab10, tab20, then evenly spaced hues)."""
    from matplotlib import colormaps

    if num_agents <= 10:
        cmap = colormaps["tab10"]
        return [cmap(j) for j in range(num_agents)]
    if num_agents <= 20:
        cmap = colormaps["tab20"]
        return [cmap(j) for j in range(num_agents)]
    cmap = colormaps["hsv"]
    return [cmap(j / num_agents) for j in range(num_agents)]


def node_sizes(rewards: np.ndarray) -> np.ndarray:
    """Marker areas growing linearly with reward over :data:`NODE_SIZE_RANGE` (equal rewards: the middle)."""
    lo, hi = NODE_SIZE_RANGE
    r = np.asarray(rewards, dtype=float)
    if r.size == 0:
        return r
    span = float(r.max() - r.min())
    if span <= 0:
        return np.full(r.shape, 0.5 * (lo + hi))
    return lo + (hi - lo) * (r - r.min()) / span


def plot_solution(
    instance: Instance,
    solution: Solution | None = None,
    *,
    ax: Axes | None = None,
    title: str | None = None,
    legend: bool = True,
) -> Axes:
    """Draw ``instance`` (and ``solution``, if given) on ``ax`` (new figure's axes if None); return the axes.

    The solution is checked with :func:`mssbcr.evaluate` first (a structurally wrong one raises
    :class:`~mssbcr.InvalidSolutionError`); an over-budget agent is marked in the legend. One line is drawn
    per agent with a non-empty tour (``ax.lines``, in agent order); the nodes are one scatter collection.
    """
    if not isinstance(instance, Instance):
        raise InvalidParameterError(f"instance must be an Instance, got {type(instance).__name__}")
    ev = None if solution is None else evaluate(instance, solution)
    if ax is None:
        from matplotlib.figure import Figure

        ax = Figure(figsize=(7.0, 7.0), layout="constrained").add_subplot()
    colors = agent_colors(instance.num_agents)
    _draw_nodes(ax, instance, solution, colors)
    if solution is not None and ev is not None:
        _draw_tours(ax, instance, solution, ev, colors)
    _draw_depots(ax, instance, colors)
    if title is None:
        title = instance.name
        if ev is not None:
            title += f"\nR={_num(ev.reward)}  RPCB={_num(ev.rpcb)}  VLP={ev.vlp:.3f}" + (
                "" if ev.feasible else "  INFEASIBLE"
            )
    ax.set_title(title, fontsize=10)
    ax.set_aspect("equal", adjustable="datalim")
    ax.tick_params(labelsize=8)
    if legend:
        _legend(ax)
    return ax


def _draw_nodes(ax: Axes, instance: Instance, solution: Solution | None, colors: list[Any]) -> None:
    """The nodes, one scatter collection, coloured by the agent serving them, sized by reward."""
    node_colors: list[Any] = [UNVISITED_COLOR] * instance.num_nodes
    if solution is not None:
        for j, tour in enumerate(solution.tours):
            for i in tour:
                node_colors[i] = colors[j]
    if instance.num_nodes:
        ax.scatter(
            instance.nodes[:, 0],
            instance.nodes[:, 1],
            s=node_sizes(instance.rewards),
            c=node_colors,
            edgecolors="#555555",
            linewidths=0.4,
            zorder=3,
            label="_nodes",
        )


def _draw_tours(ax: Axes, instance: Instance, solution: Solution, ev: Any, colors: list[Any]) -> None:
    """One line per agent with a non-empty tour, through its depots; the legend label carries R and L."""
    coords, D = instance.coords, instance.num_depots
    for j, tour in enumerate(solution.tours):
        if not tour:
            continue
        locs = [int(instance.starts[j]), *(D + i for i in tour), int(instance.ends[j])]
        xy = coords[locs]
        label = f"agent {j}: R={_num(ev.rewards[j])}, L={_num(ev.lengths[j])}/{_num(instance.budgets[j])}"
        if ev.excess[j] > 0:
            label += " (OVER BUDGET)"
        ax.plot(
            xy[:, 0],
            xy[:, 1],
            color=colors[j],
            linewidth=1.6,
            alpha=0.9,
            zorder=2,
            label=label if j < MAX_LEGEND_AGENTS else "_" + label,
        )


def _draw_depots(ax: Axes, instance: Instance, colors: list[Any]) -> None:
    """The depots as squares, each coloured by the lowest agent starting there (white: none)."""
    depot_face: list[Any] = ["white"] * instance.num_depots
    for j in range(instance.num_agents - 1, -1, -1):  # the lowest agent starting at a depot colours it
        depot_face[int(instance.starts[j])] = colors[j]
    ax.scatter(
        instance.depots[:, 0],
        instance.depots[:, 1],
        s=DEPOT_SIZE,
        marker="s",
        c=depot_face,
        edgecolors="black",
        linewidths=1.2,
        zorder=4,
        label="_depots",
    )


def _legend(ax: Axes) -> None:
    """The agents' lines and one entry for the depots."""
    from matplotlib.lines import Line2D

    handles, _ = ax.get_legend_handles_labels()
    depot = Line2D(
        [],
        [],
        marker="s",
        linestyle="",
        markerfacecolor="white",
        markeredgecolor="black",
        markersize=8,
        label="depot (coloured: start of an agent)",
    )
    ax.legend(handles=[*handles, depot], loc="best", fontsize=7, framealpha=0.85)


def save_plot(
    instance: Instance,
    solution: Solution | None,
    path: str | os.PathLike[str],
    *,
    title: str | None = None,
    dpi: int = 150,
    size: float = 7.0,
) -> Path:
    """Draw with :func:`plot_solution` and write the figure to ``path`` (format from the suffix)."""
    check_int("dpi", dpi, 10)
    if not (isinstance(size, int | float) and np.isfinite(size) and size > 0):
        raise InvalidParameterError(f"size must be a positive number of inches, got {size!r}")
    if size * dpi >= MAX_PIXELS:  # matplotlib refuses such an image only after drawing, with a traceback
        raise InvalidParameterError(
            f"dpi must keep the image under {MAX_PIXELS} pixels a side ({size:g} inches x dpi), got {dpi}"
        )
    from matplotlib.figure import Figure

    fig = Figure(figsize=(size, size), layout="constrained")
    p = Path(path)
    kinds = fig.canvas.get_supported_filetypes()
    if p.suffix and p.suffix.lower().lstrip(".") not in kinds:  # no suffix: matplotlib's default (png)
        raise InvalidParameterError(
            f"path must end in an image suffix ({', '.join('.' + k for k in sorted(kinds))}), got {str(p)!r}"
        )
    plot_solution(instance, solution, ax=fig.add_subplot(), title=title)
    p.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(p, dpi=dpi)
    return p


__all__ = ["agent_colors", "node_sizes", "plot_solution", "save_plot"]
