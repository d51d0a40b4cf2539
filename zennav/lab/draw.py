"""Figures: a planned path (`zennav plan --png`) and the paper's Figure 5 (`experiment table1`).

Cells are drawn in map orientation: row 0 at the top, cell (x, y) centred at (x, y).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from common.grid import OccupancyGrid
from services.global_planner.planner import Cell, GridPlan
from zennav.figure import pyplot, save


@dataclass(frozen=True)
class Layer:
    """Cells to shade: a boolean mask over the grid."""

    mask: npt.NDArray[np.bool_]
    color: tuple[float, float, float, float]  # RGBA
    label: str


@dataclass(frozen=True)
class Line:
    """A polyline of cell coordinates (x, y)."""

    points: npt.NDArray[np.int64]
    style: dict[str, Any]
    label: str


def draw_grid(
    ax: Any,
    blocked: npt.NDArray[np.bool_],
    layers: Sequence[Layer],
    lines: Sequence[Line],
    start: Cell,
    goal: Cell,
    title: str = "",
) -> None:
    h, w = blocked.shape
    rgba = np.ones((h, w, 4))
    for layer in layers:
        rgba[layer.mask & ~blocked] = layer.color
    rgba[blocked] = (0.0, 0.0, 0.0, 1.0)
    ax.imshow(rgba, origin="upper", extent=(-0.5, w - 0.5, h - 0.5, -0.5), interpolation="nearest")
    if max(h, w) <= 60:  # grid lines help on paper-sized maps and only blur large ones
        ax.set_xticks(np.arange(-0.5, w, 1.0), minor=True)
        ax.set_yticks(np.arange(-0.5, h, 1.0), minor=True)
        ax.grid(which="minor", color=(0.8, 0.8, 0.8), linewidth=0.4)
        ax.tick_params(which="minor", length=0)
    for layer in layers:
        ax.plot([], [], "s", color=layer.color, markersize=8, label=layer.label)
    for line in lines:
        pts = np.asarray(line.points)
        ax.plot(pts[:, 0], pts[:, 1], label=line.label, **line.style)
    ax.plot(*start, marker="^", color="tab:blue", markersize=10, linestyle="none", label="start")
    ax.plot(*goal, marker="o", color="tab:green", markersize=10, linestyle="none", label="goal")
    ax.set_xlim(-0.5, w - 0.5)
    ax.set_ylim(h - 0.5, -0.5)
    ax.set_aspect("equal")
    if title:
        ax.set_title(title, fontsize=10)


def draw_plan(
    out: Path,
    grid: OccupancyGrid,
    result: GridPlan | None,
    start: Cell,
    goal: Cell,
    searched: npt.NDArray[np.bool_] | None,
) -> None:
    """One query: the map, the cells the search expanded, the cell path and the key points."""
    plt = pyplot()
    size = 8.0 if max(grid.width, grid.height) > 60 else 6.0
    fig, ax = plt.subplots(figsize=(size, size * grid.height / max(grid.width, 1) + 0.6))
    layers = [Layer(searched, (0.75, 0.75, 0.75, 1.0), "searched")] if searched is not None else []
    lines = []
    if result is not None:
        lines.append(Line(result.path, {"color": "tab:orange", "linewidth": 1.0}, "cell path"))
        lines.append(
            Line(
                result.key_points,
                {"color": "tab:red", "linewidth": 1.6, "marker": "*", "markersize": 7},
                "key points",
            )
        )
        title = (
            f"length {result.length:.2f} m, {result.expanded} expanded, {result.turns} turns, "
            f"{result.plan_ms:.2f} ms"
        )
    else:
        title = "no path"
    draw_grid(ax, grid.blocked, layers, lines, start, goal, title)
    ax.legend(loc="upper left", bbox_to_anchor=(1.0, 1.0), fontsize=8)
    fig.tight_layout()
    save(fig, out, 120)


@dataclass(frozen=True)
class ComparisonPanel:
    """One map of Figure 5: both planners' searched cells and paths."""

    name: str
    blocked: npt.NDArray[np.bool_]
    start: Cell
    goal: Cell
    traditional: GridPlan
    improved: GridPlan
    searched_traditional: npt.NDArray[np.bool_]
    searched_improved: npt.NDArray[np.bool_]


def draw_comparison(out: Path, panels: Sequence[ComparisonPanel]) -> None:
    """The paper's Figure 5: one panel per map, traditional vs improved A*."""
    plt = pyplot()
    fig, axes = plt.subplots(1, len(panels), figsize=(5.2 * len(panels), 5.8))
    axes = np.atleast_1d(axes)
    for ax, p in zip(axes, panels, strict=True):
        layers = [
            Layer(p.searched_traditional, (0.85, 0.85, 0.85, 1.0), "searched (traditional)"),
            Layer(p.searched_improved, (0.6, 0.6, 0.6, 1.0), "searched (improved)"),
        ]
        lines = [
            Line(
                p.traditional.path,
                {"color": "tab:blue", "linewidth": 1.6, "linestyle": "--"},
                "traditional A*",
            ),
            Line(
                p.improved.key_points,
                {"color": "tab:red", "linewidth": 2.0, "marker": "*", "markersize": 8},
                "improved A*",
            ),
        ]
        t, i = p.traditional, p.improved
        title = (
            f"({p.name}) nodes {t.expanded} -> {i.expanded}, turns {t.turns} -> {i.turns}\n"
            f"length {t.length:.2f} -> {i.length:.2f} m"
        )
        draw_grid(ax, p.blocked, layers, lines, p.start, p.goal, title)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="lower center", ncol=len(labels), fontsize=9)
    fig.tight_layout(rect=(0, 0.06, 1, 1))
    save(fig, out, 110)
