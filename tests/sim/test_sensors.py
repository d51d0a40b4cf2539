from __future__ import annotations

import math

import numpy as np
import pytest

from common.grid import OccupancyGrid
from common.scan import beam_ends
from sim.obstacles import ConstantVelocityMotion, MovingObstacle, WaypointMotion
from sim.sensors import RangeScanner, Tracker, _cast_grid, beam_angles

# Four beams: right, forward, left, back (body frame).
RIGHT, FORWARD, LEFT, BACK = range(4)


def free_grid(
    height: int, width: int, res: float = 1.0, origin: tuple[float, float] = (0.0, 0.0)
) -> OccupancyGrid:
    return OccupancyGrid(np.zeros((height, width), dtype=np.bool_), res, origin)


def wall_grid(res: float, origin: tuple[float, float]) -> OccupancyGrid:
    # 5 rows x 10 columns, column 5 blocked top to bottom.
    cells = np.zeros((5, 10), dtype=np.bool_)
    cells[:, 5] = True
    return OccupancyGrid(cells, res, origin)


# --- beam angles -------------------------------------------------------------------------


def test_full_circle_angles_are_exact() -> None:
    a = beam_angles(180, 2 * math.pi)
    assert a.shape == (180,)
    assert a[89] == 0.0  # forward
    assert a[89 + 45] == math.pi / 2  # left
    assert a[89 - 45] == -math.pi / 2  # right
    assert a[-1] == math.pi  # back, once: no duplicate at -pi
    assert a[0] > -math.pi
    assert np.allclose(np.diff(a), 2 * math.pi / 180, rtol=0, atol=1e-12)
    assert beam_angles(4, 2 * math.pi).tolist() == [-math.pi / 2, 0.0, math.pi / 2, math.pi]


def test_partial_fov_spans_both_ends() -> None:
    a = beam_angles(5, math.pi)
    assert a.tolist() == [-math.pi / 2, -math.pi / 4, 0.0, math.pi / 4, math.pi / 2]
    assert beam_angles(1, math.pi).tolist() == [0.0]
    scanner = RangeScanner(beams=5, fov=math.pi)
    assert np.array_equal(scanner.angles, a)


# --- grid casting ------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("res", "origin"), [(1.0, (0.0, 0.0)), (0.5, (-3.0, 1.0)), (0.25, (10.0, -7.5))]
)
def test_wall_ahead_reads_its_near_face(res: float, origin: tuple[float, float]) -> None:
    grid = wall_grid(res, origin)
    robot = grid.cell_to_world(1, 2)  # middle row, column 1: the wall's centre is 4 cells ahead
    ranges = RangeScanner(beams=4, max_range=100.0).scan(grid, robot, 0.0)
    assert ranges[FORWARD] == 4 * res - 0.5 * res  # the wall's near face
    assert ranges[BACK] == 1.5 * res  # the map's west edge (off-map is blocked)
    assert ranges[LEFT] == 2.5 * res  # the north edge: rows 0 and 1 are above
    assert ranges[RIGHT] == 2.5 * res


def test_wall_2m_ahead() -> None:
    # The brief's case: a wall whose cells are centred 2.0 m ahead reads 2.0 - 0.5 * res.
    for res in (1.0, 0.5, 0.25):
        cells = np.zeros((3, 20), dtype=np.bool_)
        robot_col = 1
        wall_col = robot_col + round(2.0 / res)
        cells[:, wall_col] = True
        grid = OccupancyGrid(cells, res, (0.0, 0.0))
        robot = grid.cell_to_world(robot_col, 1)
        ranges = RangeScanner(beams=4, max_range=6.0).scan(grid, robot, 0)
        assert ranges[FORWARD] == 2.0 - 0.5 * res


def test_yaw_rotates_the_beams() -> None:
    grid = wall_grid(1.0, (0.0, 0.0))
    robot = grid.cell_to_world(1, 2)
    # Facing west (yaw = pi): the forward beam reads the west edge, the back beam the wall.
    ranges = RangeScanner(beams=4, max_range=100.0).scan(grid, robot, math.pi)
    assert ranges[FORWARD] == 1.5
    assert ranges[BACK] == pytest.approx(3.5, abs=1e-12)


def test_diagonal_beam_exact_distance() -> None:
    grid = free_grid(10, 10)
    # From (0.5, 0.5) at 45 degrees: no wall until the map's north-east corner at (10, 10).
    ranges = RangeScanner(beams=1, max_range=100.0).scan(grid, (0.5, 0.5), math.pi / 4)
    assert ranges[0] == pytest.approx(9.5 * math.sqrt(2), abs=1e-12)


def test_max_range_when_nothing_is_hit() -> None:
    grid = free_grid(40, 40)
    ranges = RangeScanner(beams=180, max_range=6.0).scan(grid, (20.3, 19.9), 0.7)
    assert np.all(ranges == 6.0)


def test_off_map_or_inside_a_wall_reads_zero() -> None:
    grid = wall_grid(1.0, (0.0, 0.0))
    scanner = RangeScanner(beams=8)
    assert np.all(scanner.scan(grid, (-0.5, 2.5), 0.0) == 0.0)  # west of the map
    assert np.all(scanner.scan(grid, (3.0, 5.5), 0.0) == 0.0)  # north of the map
    assert np.all(scanner.scan(grid, (5.5, 2.5), 0.0) == 0.0)  # inside the wall


def test_corner_touch_is_a_hit() -> None:
    # Exactly through the corner of a blocked square (dx == dy): squares are closed.
    cells = np.zeros((3, 3), dtype=np.bool_)
    cells[2, 1] = True  # bottom row, column 1: the square [1, 2] x [0, 1]
    d = math.sqrt(0.5)
    t = _cast_grid(cells, 1.0, 0.0, 0.0, 0.5, 0.5, d, d, 10.0)
    assert t == pytest.approx(math.sqrt(0.5), abs=1e-12)  # at the corner (1, 1)
    cells[:] = False
    t = _cast_grid(cells, 1.0, 0.0, 0.0, 0.5, 0.5, d, d, 10.0)
    assert t == pytest.approx(2.5 * math.sqrt(2), abs=1e-12)  # to the map's corner (3, 3)


def test_diagonal_gap_does_not_leak() -> None:
    # Two squares touching at a corner: a 45-degree beam through that corner must not pass.
    cells = np.zeros((3, 3), dtype=np.bool_)
    cells[2, 1] = True  # [1, 2] x [0, 1]
    cells[1, 0] = True  # [0, 1] x [1, 2]
    scanner = RangeScanner(beams=1, max_range=10.0)
    ranges = scanner.scan(OccupancyGrid(cells), (0.5, 0.5), math.pi / 4)
    assert ranges[0] == pytest.approx(math.sqrt(0.5), abs=1e-12)


def _reference_range(grid: OccupancyGrid, p: tuple[float, float], a: float, rmax: float) -> float:
    """Slab-method ray against every blocked square and the map's outline: slow, independent."""
    px, py = p
    d = (math.cos(a), math.sin(a))
    res = grid.resolution
    ox, oy = grid.origin

    def slab(lo: tuple[float, float], hi: tuple[float, float]) -> tuple[float, float]:
        t0, t1 = -math.inf, math.inf
        for k in range(2):
            q = (px, py)[k]
            if d[k] == 0.0:
                if not lo[k] <= q <= hi[k]:
                    return math.inf, -math.inf
                continue
            ta, tb = (lo[k] - q) / d[k], (hi[k] - q) / d[k]
            t0, t1 = max(t0, min(ta, tb)), min(t1, max(ta, tb))
        return t0, t1

    best = slab((ox, oy), (ox + grid.width * res, oy + grid.height * res))[1]  # leaving the map
    for row, col in zip(*np.nonzero(grid.blocked), strict=True):
        x0 = ox + col * res
        y0 = oy + (grid.height - 1 - row) * res
        t0, t1 = slab((x0, y0), (x0 + res, y0 + res))
        if t0 <= t1 and t1 >= 0.0:
            best = min(best, max(t0, 0.0))
    return min(best, rmax)


def test_grid_cast_matches_slab_reference_on_random_maps() -> None:
    rng = np.random.default_rng(4)
    scanner = RangeScanner(beams=90, max_range=6.0)
    for _ in range(8):
        res = float(rng.choice([1.0, 0.5, 0.2]))
        origin = (float(rng.uniform(-5, 5)), float(rng.uniform(-5, 5)))
        cells = rng.random((14, 17)) < 0.25
        grid = OccupancyGrid(cells, res, origin)
        free = np.argwhere(~cells)
        row, col = free[rng.integers(len(free))]
        cx, cy = grid.cell_to_world(int(col), int(row))
        p = (cx + rng.uniform(-0.49, 0.49) * res, cy + rng.uniform(-0.49, 0.49) * res)
        yaw = float(rng.uniform(-math.pi, math.pi))
        ranges = scanner.scan(grid, p, yaw)
        for a, r in zip(scanner.angles, ranges, strict=True):
            assert r == pytest.approx(_reference_range(grid, p, yaw + a, 6.0), abs=1e-9)


# --- discs -------------------------------------------------------------------------------


def test_disc_hit_distance_is_exact() -> None:
    grid = free_grid(5, 20)
    robot = (1.5, 2.5)
    scanner = RangeScanner(beams=4, max_range=10.0)
    ranges = scanner.scan(grid, robot, 0.0, [(4.5, 2.5, 0.5)])
    assert ranges[FORWARD] == 2.5  # centre 3 m ahead, minus the radius
    assert ranges[BACK] == 1.5  # the disc does not shadow other beams
    # 0.3 m off the beam's line: the chord's near end is sqrt(0.5^2 - 0.3^2) = 0.4 before
    # the centre's foot.
    ranges = scanner.scan(grid, robot, 0.0, np.array([[4.5, 2.8, 0.5]]))
    assert ranges[FORWARD] == pytest.approx(3.0 - 0.4, abs=1e-12)
    # Tangent: the beam touches the disc at its foot (closed disc). A hair further: a miss,
    # and the map's east edge at x = 20 is beyond max_range.
    assert scanner.scan(grid, robot, 0.0, [(4.5, 3.0, 0.5)])[FORWARD] == 3.0
    assert scanner.scan(grid, robot, 0.0, [(4.5, 3.01, 0.5)])[FORWARD] == 10.0


def test_disc_is_min_with_the_grid() -> None:
    cells = np.zeros((5, 20), dtype=np.bool_)
    cells[:, 4] = True  # near face at x = 4
    grid = OccupancyGrid(cells)
    scanner = RangeScanner(beams=4, max_range=10.0)
    robot = (1.5, 2.5)
    assert scanner.scan(grid, robot, 0.0, [(3.0, 2.5, 0.25)])[FORWARD] == 1.25
    assert scanner.scan(grid, robot, 0.0, [(6.5, 2.5, 0.25)])[FORWARD] == 2.5  # hidden


def test_disc_behind_or_around_the_robot() -> None:
    grid = free_grid(5, 20)
    scanner = RangeScanner(beams=4, max_range=10.0)
    ranges = scanner.scan(grid, (5.5, 2.5), 0.0, [(3.5, 2.5, 0.5)])
    assert ranges[FORWARD] == 10.0  # the disc behind does not block the front
    assert ranges[BACK] == 1.5
    inside = scanner.scan(grid, (5.5, 2.5), 0.0, [(5.6, 2.5, 0.5)])
    assert np.all(inside == 0.0)


def test_multiple_discs_nearest_wins() -> None:
    grid = free_grid(5, 20)
    scanner = RangeScanner(beams=4, max_range=10.0)
    discs = [(8.5, 2.5, 0.5), (4.5, 2.5, 0.25), (1.5, 4.0, 0.5)]
    ranges = scanner.scan(grid, (1.5, 2.5), 0.0, discs)
    assert ranges[FORWARD] == 2.75
    assert ranges[LEFT] == 1.0  # the third disc's lower edge at y = 3.5


# --- scan helpers and noise --------------------------------------------------------------


def test_the_beam_layout_places_the_hits() -> None:
    grid = wall_grid(1.0, (0.0, 0.0))
    scanner = RangeScanner(beams=4, max_range=2.0)
    assert (scanner.angle_min, scanner.angle_increment) == (-math.pi / 2, math.pi / 2)
    assert scanner.angles.tolist() == [-math.pi / 2, 0.0, math.pi / 2, math.pi]
    ranges = scanner.scan(grid, (3.5, 2.5), 0.0)
    # Forward: wall face x = 5 at 1.5 m; back: 3.5 m to the west edge is beyond 2 m.
    ends, hit = beam_ends(3.5, 2.5, 0.0, scanner.angle_min, scanner.angle_increment, ranges, 2.0)
    assert hit.tolist() == [False, True, False, False]
    assert ends[hit].tolist() == [[5.0, 2.5]]
    scanner = RangeScanner(beams=4, max_range=3.0)
    ranges = scanner.scan(grid, (3.5, 2.5), math.pi / 2)
    a0, inc = scanner.angle_min, scanner.angle_increment
    ends, hit = beam_ends(3.5, 2.5, math.pi / 2, a0, inc, ranges, 3.0)
    # beams right (east: the wall), forward (north edge), left
    assert np.allclose(ends[hit], [[5.0, 2.5], [3.5, 5.0], [3.5, 0.0]], rtol=0, atol=1e-12)
    assert RangeScanner(beams=1).angle_increment == 0.0


def test_noise_is_seeded_and_off_by_default() -> None:
    grid = wall_grid(1.0, (0.0, 0.0))
    exact = RangeScanner(beams=16, max_range=3.0).scan(grid, (3.5, 2.5), 0.1)
    a = RangeScanner(beams=16, max_range=3.0, noise_std=0.05, seed=3)
    b = RangeScanner(beams=16, max_range=3.0, noise_std=0.05, seed=3)
    ra = a.scan(grid, (3.5, 2.5), 0.1)
    assert np.array_equal(ra, b.scan(grid, (3.5, 2.5), 0.1))
    hit = exact < 3.0
    assert not np.array_equal(ra[hit], exact[hit])
    assert np.all(ra[hit] < 3.0)
    assert np.array_equal(ra[~hit], exact[~hit])  # misses stay misses


def test_scanner_validation() -> None:
    with pytest.raises(ValueError, match="beams"):
        RangeScanner(beams=0)
    with pytest.raises(ValueError, match="max_range"):
        RangeScanner(max_range=0.0)
    with pytest.raises(ValueError, match="fov"):
        RangeScanner(fov=7.0)
    with pytest.raises(ValueError, match="finite"):
        RangeScanner().scan(free_grid(3, 3), (math.nan, 1.0), 0.0)


# --- tracker -----------------------------------------------------------------------------


def test_tracker_reports_true_state_within_range() -> None:
    still = MovingObstacle(1, 0.3, WaypointMotion([(3.0, 4.0)], speed=1.0))  # 5 m away
    walker = MovingObstacle(2, 0.2, WaypointMotion([(0.0, 1.0), (0.0, 9.0)], speed=2.0))
    bouncer = MovingObstacle(
        3, 0.5, ConstantVelocityMotion((9.0, 0.0), (1.0, 0.0), (0.0, -1.0, 10.0, 1.0))
    )
    tracker = Tracker(max_range=5.0)
    got = tracker.track((0.0, 0.0), [still, walker, bouncer], 1.0)
    assert [(o.id, o.x, o.y, o.vx, o.vy, o.radius) for o in got] == [
        (1, 3.0, 4.0, 0.0, 0.0, 0.3),  # exactly at the range: included
        (2, 0.0, 3.0, 0.0, 2.0, 0.2),
    ]
    # At t = 5 the bouncer is back at x = 6 heading west; the walker is at y = 11 -> 7.
    got = tracker.track((0.0, 0.0), [still, walker, bouncer], 5.0)
    assert [o.id for o in got] == [1]
    got = Tracker(max_range=8.0).track((0.0, 0.0), [still, walker, bouncer], 5.0)
    assert [(o.id, o.x, o.y, o.vx, o.vy) for o in got] == [
        (1, 3.0, 4.0, 0.0, 0.0),
        (2, 0.0, 7.0, 0.0, -2.0),
        (3, 6.0, 0.0, -1.0, 0.0),
    ]
