"""Indoor maps: rooms with doors and warehouse aisles, deterministic per seed, at real scales."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import ndimage

from common.maps.indoor import DOOR_ROBOT, generate_indoor_map


@pytest.mark.parametrize("kind", ["rooms", "warehouse"])
@pytest.mark.parametrize("resolution", [0.25, 0.5])
def test_the_same_seed_gives_the_same_map_and_another_seed_another(
    kind: str, resolution: float
) -> None:
    a = generate_indoor_map(kind, 7, resolution)  # type: ignore[arg-type]
    b = generate_indoor_map(kind, 7, resolution)  # type: ignore[arg-type]
    c = generate_indoor_map(kind, 8, resolution)  # type: ignore[arg-type]
    assert np.array_equal(a.grid.blocked, b.grid.blocked)
    assert (a.start, a.goal) == (b.start, b.goal)
    assert a.grid.blocked.shape != c.grid.blocked.shape or not np.array_equal(
        a.grid.blocked, c.grid.blocked
    )


@pytest.mark.parametrize("kind", ["rooms", "warehouse"])
@pytest.mark.parametrize("resolution", [0.25, 0.5])
@pytest.mark.parametrize("seed", range(6))
def test_maps_are_30_to_60_m_with_a_robot_sized_way_from_start_to_goal(
    kind: str, resolution: float, seed: int
) -> None:
    m = generate_indoor_map(kind, seed, resolution)  # type: ignore[arg-type]
    g = m.grid
    assert g.resolution == resolution
    for side in (g.width * resolution, g.height * resolution):
        assert 30.0 - resolution <= side <= 60.0 + resolution
    # Walled all round.
    assert g.blocked[0].all()
    assert g.blocked[-1].all()
    assert g.blocked[:, 0].all()
    assert g.blocked[:, -1].all()
    # Start south-west, goal north-east, and cells a 0.25 m robot may stand in join them.
    assert m.start[0] < 0.25 * g.width
    assert m.start[1] >= 0.6 * g.height
    assert m.goal[0] >= 0.65 * g.width
    assert m.goal[1] < 0.4 * g.height
    d = (ndimage.distance_transform_edt(~g.blocked) - math.sqrt(0.5)) * resolution
    labels, _ = ndimage.label(d > DOOR_ROBOT)
    assert labels[m.start[1], m.start[0]] != 0
    assert labels[m.start[1], m.start[0]] == labels[m.goal[1], m.goal[0]]


def test_rooms_have_inner_walls_and_doors() -> None:
    m = generate_indoor_map("rooms", 3, 0.25)
    inner = m.grid.blocked[1:-1, 1:-1]
    # Whole columns or rows of wall with gaps: some column is mostly wall but not all.
    share = inner.mean(axis=0)
    walls = np.nonzero(share > 0.7)[0]
    assert len(walls) >= 1
    assert (share[walls] < 1.0).all()  # every inner wall has a door somewhere


def test_warehouse_racks_leave_aisles() -> None:
    m = generate_indoor_map("warehouse", 3, 0.25)
    b = m.grid.blocked
    _, n = ndimage.label(b[1:-1, 1:-1])
    assert n >= 6  # rack rows, each its own block
    mid = b[:, b.shape[1] // 2]
    runs = np.diff(np.flatnonzero(np.diff(mid.astype(np.int8)) != 0))
    assert runs.size > 4  # racks and aisles alternate across the middle


def test_bad_arguments() -> None:
    with pytest.raises(ValueError, match="kind must be rooms or warehouse"):
        generate_indoor_map("garden", 0, 0.25)  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="resolution must lie in"):
        generate_indoor_map("rooms", 0, 2.0)
    with pytest.raises(ValueError, match="seed must be non-negative"):
        generate_indoor_map("rooms", -1, 0.25)
    with pytest.raises(ValueError, match="clear must be a distance > 0 m"):
        generate_indoor_map("rooms", 0, 0.25, clear=0.0)
