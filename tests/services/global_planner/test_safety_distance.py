"""The shortcut's safety distance is an option: the paper's D_st, or more for a wide robot."""

import math
from dataclasses import replace

import numpy as np
import pytest

from common.maps import generate_paper_map
from services.global_planner.planner import IMPROVED, GridPlanner, PlannerOptions
from services.global_planner.smoothing import D_ST


def _min_centre_distance(blocked: np.ndarray, pts: np.ndarray) -> float:
    """Smallest distance [cells] from a blocked cell centre to the polyline (brute force)."""
    ys, xs = np.nonzero(blocked)
    centres = np.stack([xs, ys], axis=1).astype(float)
    best = math.inf
    for a, b in zip(pts[:-1].astype(float), pts[1:].astype(float), strict=True):
        d = b - a
        ll = float(d @ d)
        t = np.clip(((centres - a) @ d) / ll, 0.0, 1.0) if ll > 0 else np.zeros(len(centres))
        proj = a + t[:, None] * d
        best = min(best, float(np.hypot(*(centres - proj).T).min()))
    return best


def test_default_is_the_papers_d_st() -> None:
    assert PlannerOptions().safety_distance == pytest.approx(math.sqrt(2) / 2)
    assert math.isclose(D_ST, math.sqrt(2) / 2)


@pytest.mark.parametrize("seed", range(5))
def test_shortcuts_keep_the_asked_distance(seed: int) -> None:
    m = generate_paper_map(30, 0.25, seed)
    planner = GridPlanner(m.grid)
    wide = planner.plan(m.start, m.goal, replace(IMPROVED, safety_distance=1.0))
    narrow = planner.plan(m.start, m.goal, IMPROVED)
    # Raw steps of a no-corner-cutting path keep 1 cell from blocked centres, shortcuts more.
    assert _min_centre_distance(m.grid.blocked, wide.key_points) >= 1.0 - 1e-9
    assert _min_centre_distance(m.grid.blocked, narrow.key_points) > D_ST
    assert len(wide.key_points) >= len(narrow.key_points) - 1


def test_negative_safety_distance_is_rejected() -> None:
    with pytest.raises(ValueError, match="safety_distance"):
        PlannerOptions(safety_distance=-0.1)


def test_a_bool_is_not_a_weight() -> None:
    with pytest.raises(ValueError, match="weight"):
        PlannerOptions(weight=True)
