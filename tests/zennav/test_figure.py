"""The figures keep everything they draw: no legend cut at the image's edges."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PIL import Image

from zennav.figure import RunPanel, draw_runs


def test_a_drive_figures_legend_is_whole_inside_the_image(tmp_path: Path) -> None:
    blocked = np.zeros((20, 20), dtype=np.bool_)
    blocked[5:8, 5:15] = True
    kp = np.array([[1.0, 1.0], [10.0, 10.0], [18.0, 18.0]])
    panel = RunPanel(
        title="a drive", blocked=blocked, unknown=np.zeros_like(blocked), resolution=1.0,
        origin=(0.0, 0.0), start=(1.0, 1.0), goal=(18.0, 18.0), trajectory=kp,
        global_paths=[kp, kp + 0.5], trails=[np.array([[15.0, 3.0], [15.0, 6.0]])], radii=[0.3],
    )  # fmt: skip
    out = tmp_path / "drive.png"
    draw_runs(out, [panel])
    img = np.asarray(Image.open(out).convert("L"))
    # the legend's nine entries in one row were wider than the figure: their text ran off
    # both edges. Now they wrap, and the image is cut to what is drawn, with a white margin.
    for edge in (img[:, 0], img[:, -1], img[0, :], img[-1, :]):
        assert edge.min() == 255
