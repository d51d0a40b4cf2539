"""The figures an operator's command draws too: a drive as the paper's Figure 6 panel
(`zennav up --out`'s drive.png, the fusion experiment's runs), and saving a figure.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt


def pyplot() -> Any:
    """matplotlib's pyplot on the headless backend (files only)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@dataclass(frozen=True)
class RunPanel:
    """One navigation run for Figure 6."""

    title: str
    blocked: npt.NDArray[np.bool_]  # the known map
    unknown: npt.NDArray[np.bool_]  # unknown static obstacle cells
    resolution: float  # [m/cell]
    origin: tuple[float, float]  # [m]
    start: tuple[float, float]  # [m]
    goal: tuple[float, float]  # [m]
    trajectory: npt.NDArray[np.float64]  # (n, >=2) [m]
    global_paths: Sequence[npt.NDArray[np.float64]]  # key points [m], first = initial plan
    trails: Sequence[npt.NDArray[np.float64]]  # moving obstacles' positions [m]
    radii: Sequence[float]  # [m] of the moving obstacles


def draw_runs(out: Path, panels: Sequence[RunPanel]) -> None:
    """The paper's Figure 6: known map black, unknown obstacles grey, the global path dotted
    with its key points as red stars, the moving obstacles' trails, the robot's path."""
    plt = pyplot()
    from matplotlib.patches import Circle

    fig, axes = plt.subplots(1, len(panels), figsize=(5.4 * len(panels), 5.9))
    axes = np.atleast_1d(axes)
    for ax, p in zip(axes, panels, strict=True):
        h, w = p.blocked.shape
        x0, y0 = p.origin
        rgba = np.ones((h, w, 4))
        rgba[p.unknown] = (0.6, 0.6, 0.6, 1.0)
        rgba[p.blocked] = (0.0, 0.0, 0.0, 1.0)
        ext = (x0, x0 + w * p.resolution, y0, y0 + h * p.resolution)
        ax.imshow(rgba, origin="upper", extent=ext, interpolation="nearest")
        ax.plot([], [], "s", color=(0.6, 0.6, 0.6), label="unknown obstacle")
        for i, gp in enumerate(p.global_paths):
            first = i == 0
            ax.plot(
                gp[:, 0],
                gp[:, 1],
                ":" if first else "--",
                color="tab:blue",
                linewidth=1.5 if first else 0.8,
                alpha=1.0 if first else 0.5,
                label="global path" if first else ("replanned" if i == 1 else None),
            )
            if first:
                ax.plot(
                    gp[1:-1, 0], gp[1:-1, 1], "*", color="red", markersize=10, label="key points"
                )
        for trail, r in zip(p.trails, p.radii, strict=True):
            if len(trail):
                ax.plot(trail[:, 0], trail[:, 1], "-", color="tab:orange", linewidth=4, alpha=0.35)
                ax.add_patch(Circle((trail[-1, 0], trail[-1, 1]), r, color="tab:orange"))
        ax.plot([], [], "-", color="tab:orange", linewidth=4, alpha=0.35, label="moving obstacle")
        tr = p.trajectory
        if len(tr):
            ax.plot(tr[:, 0], tr[:, 1], "-", color="tab:green", linewidth=2, label="robot")
        ax.plot(*p.start, "^", color="tab:blue", markersize=11, label="start")
        ax.plot(*p.goal, "o", color="tab:green", markersize=11, label="goal")
        ax.set_xlim(ext[0], ext[1])
        ax.set_ylim(ext[2], ext[3])
        ax.set_aspect("equal")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_title(p.title, fontsize=10)
    handles, labels = axes[-1].get_legend_handles_labels()
    ncol = min(len(labels), 5 * len(panels))  # about what one panel's width holds
    rows = -(-len(labels) // ncol)
    fig.legend(handles, labels, loc="lower center", ncol=ncol, fontsize=8)
    fig.tight_layout(rect=(0, 0.045 * rows, 1, 1))
    save(fig, out, 110)


def save(fig: Any, out: Path, dpi: int) -> None:
    """``fig`` to ``out`` and closed. The image is cut to what is drawn, legends outside the
    axes included, with a margin: a legend wider than the figure was cut at both edges."""
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=dpi, bbox_inches="tight", pad_inches=0.1)
    plt.close(fig)
