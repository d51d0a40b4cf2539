from __future__ import annotations

import numpy as np
import pytest

from common.grid import OccupancyGrid
from sim.obstacles import (
    KNOWN,
    UNKNOWN,
    ConstantVelocityMotion,
    Motion,
    MovingObstacle,
    UnknownObstacle,
    WaypointMotion,
    discs_at,
    label_grid,
    map_bounds,
    rasterize_unknown,
    true_grid,
)

# --- unknown obstacles -------------------------------------------------------------------


def test_rasterize_covers_exactly_the_rectangle() -> None:
    grid = OccupancyGrid(np.zeros((4, 5), dtype=np.bool_))
    mask = rasterize_unknown(grid, [UnknownObstacle(x=1, y=2, width=3, height=2)])
    expected = np.zeros((4, 5), dtype=np.bool_)
    expected[2:4, 1:4] = True  # rows 2..3, columns 1..3
    assert np.array_equal(mask, expected)


def test_true_grid_is_known_or_unknown_and_keeps_placement() -> None:
    known_cells = np.zeros((3, 3), dtype=np.bool_)
    known_cells[0, 0] = True
    known = OccupancyGrid(known_cells, resolution=0.5, origin=(1.0, 2.0), source="k")
    world = true_grid(known, [UnknownObstacle(2, 2, 1, 1), UnknownObstacle(0, 0, 1, 1)])
    assert world.blocked.tolist() == [
        [True, False, False],
        [False, False, False],
        [False, False, True],
    ]
    assert (world.resolution, world.origin) == (0.5, (1.0, 2.0))
    assert not known.blocked[2, 2]  # the planners' map is untouched


def test_label_grid_prefers_known() -> None:
    known_cells = np.zeros((2, 3), dtype=np.bool_)
    known_cells[0, 1] = True
    known = OccupancyGrid(known_cells)
    labels = label_grid(known, [UnknownObstacle(0, 0, 2, 1)])
    assert labels.tolist() == [[UNKNOWN, KNOWN, 0], [0, 0, 0]]


@pytest.mark.parametrize(
    "ob",
    [UnknownObstacle(-1, 0, 1, 1), UnknownObstacle(0, 0, 4, 1), UnknownObstacle(1, 2, 1, 2)],
)
def test_rectangle_off_the_map_is_rejected(ob: UnknownObstacle) -> None:
    grid = OccupancyGrid(np.zeros((3, 3), dtype=np.bool_))
    with pytest.raises(ValueError, match="does not fit"):
        rasterize_unknown(grid, [ob])


def test_empty_rectangle_is_rejected() -> None:
    with pytest.raises(ValueError, match="at least one cell"):
        UnknownObstacle(0, 0, 0, 1)
    with pytest.raises(TypeError):
        UnknownObstacle(0, 0, 1.5, 1)  # type: ignore[arg-type]


def test_map_bounds() -> None:
    grid = OccupancyGrid(np.zeros((4, 6), dtype=np.bool_), resolution=0.5, origin=(-1.0, 2.0))
    assert map_bounds(grid) == (-1.0, 2.0, 2.0, 4.0)
    assert map_bounds(grid, 0.25) == (-0.75, 2.25, 1.75, 3.75)


# --- waypoint motion ---------------------------------------------------------------------

L_PATH = [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0)]  # legs of 4 m and 3 m


def test_waypoint_ping_pong_exact_positions() -> None:
    m = WaypointMotion(L_PATH, speed=1.0)
    assert m.period == 14.0  # 7 m out, 7 m back
    assert m.position_velocity(0.0) == ((0.0, 0.0), (1.0, 0.0))
    assert m.position_velocity(2.0) == ((2.0, 0.0), (1.0, 0.0))
    assert m.position_velocity(4.0) == ((4.0, 0.0), (0.0, 1.0))  # enters the second leg
    assert m.position_velocity(5.5) == ((4.0, 1.5), (0.0, 1.0))
    assert m.position_velocity(8.5) == ((4.0, 1.5), (0.0, -1.0))  # on the way back
    assert m.position_velocity(12.0) == ((2.0, 0.0), (-1.0, 0.0))
    assert m.position_velocity(14.0) == ((0.0, 0.0), (1.0, 0.0))  # a full period later
    assert m.position_velocity(16.0) == m.position_velocity(2.0)


def test_waypoint_ping_pong_turnaround() -> None:
    m = WaypointMotion(L_PATH, speed=0.5)
    # The far end is reached at 7 m / 0.5 m/s = 14 s; the velocity flips there (right-continuous).
    (x, y), (vx, vy) = m.position_velocity(13.0)
    assert (x, y) == (4.0, 2.5)
    assert (vx, vy) == (0.0, 0.5)
    assert m.position_velocity(14.0) == ((4.0, 3.0), (0.0, -0.5))
    assert m.position_velocity(15.0) == ((4.0, 2.5), (0.0, -0.5))
    # Symmetric about the turnaround.
    for dt in (0.25, 1.0, 3.0, 6.5):
        assert m.position_velocity(14.0 - dt)[0] == m.position_velocity(14.0 + dt)[0]


def test_waypoint_loop_closes_the_polygon() -> None:
    m = WaypointMotion(L_PATH, speed=1.0, loop=True)
    assert m.period == 12.0  # 4 + 3 + the 5 m closing leg
    assert m.position_velocity(7.0) == ((4.0, 3.0), (-0.8, -0.6))  # starts the closing leg
    assert m.position_velocity(9.5) == ((2.0, 1.5), (-0.8, -0.6))
    assert m.position_velocity(12.0) == ((0.0, 0.0), (1.0, 0.0))
    assert m.position_velocity(13.0) == ((1.0, 0.0), (1.0, 0.0))


def test_waypoint_negative_time_is_periodic() -> None:
    m = WaypointMotion(L_PATH, speed=1.0)
    assert m.position_velocity(-2.0) == m.position_velocity(12.0)


def test_waypoint_degenerate_paths_stand_still() -> None:
    assert WaypointMotion([(1.0, 2.0)], speed=1.0).position_velocity(5.0) == (
        (1.0, 2.0),
        (0.0, 0.0),
    )
    assert WaypointMotion([(1.0, 2.0), (3.0, 2.0)], speed=0.0).position_velocity(5.0) == (
        (1.0, 2.0),
        (0.0, 0.0),
    )
    assert WaypointMotion([(1.0, 2.0), (1.0, 2.0)], speed=1.0).period == float("inf")


def test_waypoint_repeated_waypoint_is_skipped() -> None:
    m = WaypointMotion([(0.0, 0.0), (2.0, 0.0), (2.0, 0.0), (2.0, 2.0)], speed=1.0)
    assert m.position_velocity(2.0) == ((2.0, 0.0), (0.0, 1.0))
    assert m.position_velocity(3.0) == ((2.0, 1.0), (0.0, 1.0))


def test_waypoint_validation() -> None:
    with pytest.raises(ValueError, match="at least one"):
        WaypointMotion([], speed=1.0)
    with pytest.raises(ValueError, match="speed"):
        WaypointMotion([(0.0, 0.0)], speed=-1.0)


# --- constant velocity with reflection --------------------------------------------------


def test_constant_velocity_triangle_wave_exact() -> None:
    m = ConstantVelocityMotion(start=(2.0, 1.0), velocity=(4.0, 2.0), bounds=(0.0, 0.0, 10.0, 5.0))
    assert m.position_velocity(0.0) == ((2.0, 1.0), (4.0, 2.0))
    assert m.position_velocity(1.0) == ((6.0, 3.0), (4.0, 2.0))
    # x reaches 10 at t = 2 and turns back; y reaches 5 at t = 2 as well.
    assert m.position_velocity(2.0) == ((10.0, 5.0), (-4.0, -2.0))
    assert m.position_velocity(3.0) == ((6.0, 3.0), (-4.0, -2.0))
    # x: u = 2 + 4*4.5 = 20 -> 0 at the far side of the fold; y: u = 1 + 9 = 10 -> 0.
    assert m.position_velocity(4.5) == ((0.0, 0.0), (4.0, 2.0))
    assert m.position_velocity(5.0) == ((2.0, 1.0), (4.0, 2.0))
    # Period in x is 2*10/4 = 5 s, in y 2*5/2 = 5 s: the motion repeats every 5 s.
    assert m.position_velocity(12.25) == m.position_velocity(2.25)


def test_constant_velocity_independent_axes() -> None:
    m = ConstantVelocityMotion(start=(1.0, 1.0), velocity=(1.0, 0.5), bounds=(0.0, 0.0, 3.0, 4.0))
    # x: 1 + 3 = 4 -> reflected to 2, moving back; y: 1 + 1.5 = 2.5, still going up.
    assert m.position_velocity(3.0) == ((2.0, 2.5), (-1.0, 0.5))
    # x: 1 + 7 = 8 = 6 + 2 -> 2, going up again; y: 1 + 3.5 = 4.5 -> 3.5, coming down.
    assert m.position_velocity(7.0) == ((2.0, 3.5), (1.0, -0.5))


def test_constant_velocity_negative_velocity_turns_at_the_low_bound() -> None:
    m = ConstantVelocityMotion(start=(2.0, 1.0), velocity=(-1.0, 0.0), bounds=(0.0, 0.0, 10.0, 5.0))
    assert m.position_velocity(1.0) == ((1.0, 1.0), (-1.0, 0.0))
    assert m.position_velocity(2.0) == ((0.0, 1.0), (1.0, 0.0))  # at the wall, already back
    assert m.position_velocity(3.0) == ((1.0, 1.0), (1.0, 0.0))
    assert m.position_velocity(12.0) == ((10.0, 1.0), (-1.0, 0.0))  # the far wall
    assert m.position_velocity(13.0) == ((9.0, 1.0), (-1.0, 0.0))


def test_constant_velocity_stays_within_bounds() -> None:
    m = ConstantVelocityMotion(start=(0.3, 0.7), velocity=(1.3, -0.9), bounds=(0.0, 0.0, 2.0, 1.5))
    for t in np.linspace(-20.0, 20.0, 4001):
        (x, y), (vx, vy) = m.position_velocity(float(t))
        assert 0.0 <= x <= 2.0
        assert 0.0 <= y <= 1.5
        assert abs(vx) == 1.3
        assert abs(vy) == 0.9


def test_constant_velocity_validation() -> None:
    with pytest.raises(ValueError, match="outside"):
        ConstantVelocityMotion((5.0, 0.0), (1.0, 0.0), (0.0, 0.0, 4.0, 4.0))
    with pytest.raises(ValueError, match="xmin < xmax"):
        ConstantVelocityMotion((0.0, 0.0), (1.0, 0.0), (0.0, 0.0, 0.0, 4.0))


# --- moving obstacles --------------------------------------------------------------------


def test_moving_obstacle_and_discs_at() -> None:
    motion: Motion = WaypointMotion([(0.0, 0.0), (2.0, 0.0)], speed=1.0)
    ob = MovingObstacle(7, 0.4, motion)
    assert ob.position_velocity(1.5) == ((1.5, 0.0), (1.0, 0.0))
    other = MovingObstacle(8, 0.2, ConstantVelocityMotion((1.0, 1.0), (0.0, 0.0), (0, 0, 2, 2)))
    assert discs_at([ob, other], 1.5).tolist() == [[1.5, 0.0, 0.4], [1.0, 1.0, 0.2]]
    assert discs_at([], 0.0).shape == (0, 3)
    with pytest.raises(ValueError, match="radius"):
        MovingObstacle(1, 0.0, motion)
