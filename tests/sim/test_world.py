from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from common.grid import OccupancyGrid
from common.kinematics import Response, RobotParams, RobotState, arc_pose, wrap_angle
from sim.obstacles import (
    ConstantVelocityMotion,
    MovingObstacle,
    UnknownObstacle,
    WaypointMotion,
    discs_at,
    map_bounds,
)
from sim.sensors import RangeScanner, Tracker
from sim.world import RunOver, World, WorldError

# Limits high enough that the commanded velocity is reached within the first step.
INSTANT = RobotParams(
    radius=0.25, max_speed=2.0, max_yaw_rate=2.0, max_accel=1e3, max_brake=1e3, max_yaw_accel=1e3
)


def free(height: int = 40, width: int = 40) -> OccupancyGrid:
    return OccupancyGrid(np.zeros((height, width), dtype=np.bool_))


def east_wall(column: int = 3) -> OccupancyGrid:
    # 5 rows x 10 columns, one column blocked: its west face is at x = column [m].
    cells = np.zeros((5, 10), dtype=np.bool_)
    cells[:, column] = True
    return OccupancyGrid(cells)


def still(ob_id: int, x: float, y: float, radius: float) -> MovingObstacle:
    return MovingObstacle(ob_id, radius, WaypointMotion([(x, y)], speed=0.0))


# --- kinematics --------------------------------------------------------------------------


@pytest.mark.parametrize(("v", "w"), [(1.0, 0.5), (0.8, -1.2), (1.5, 2.0)])
def test_constant_command_drives_the_closed_form_circle(v: float, w: float) -> None:
    x0, y0, yaw0 = 20.5, 20.5, 0.3
    world = World(free(), robot=INSTANT, start=RobotState(x0, y0, yaw0))
    r = v / w
    cx, cy = x0 - r * math.sin(yaw0), y0 + r * math.cos(yaw0)  # the circle's centre
    for k in range(1, 61):
        res = world.step(v, w)
        assert not res.collided
        assert (res.state.v, res.state.w) == (v, w)
        assert math.hypot(res.state.x - cx, res.state.y - cy) == pytest.approx(abs(r), abs=1e-9)
        ex, ey, eyaw = arc_pose(x0, y0, yaw0, v, w, k * world.dt)
        assert res.state.x == pytest.approx(ex, abs=1e-9)
        assert res.state.y == pytest.approx(ey, abs=1e-9)
        assert wrap_angle(res.state.yaw - eyaw) == pytest.approx(0.0, abs=1e-9)


def test_a_car_robot_drives_its_tightest_circle_and_never_turns_on_the_spot() -> None:
    car = dataclasses.replace(INSTANT, kinematics="car", min_turn_radius=2.0)
    world = World(free(), robot=car, start=RobotState(20.5, 20.5, 0.0))
    for _ in range(10):
        res = world.step(0.0, 2.0)  # asked to spin: it stays put, heading and all
        assert (res.state.x, res.state.y, res.state.yaw, res.state.w) == (20.5, 20.5, 0.0, 0.0)
    # asked for w = 2 at v = 1: it turns at 1 / 2 rad/s, on a circle of radius 2 m
    cx, cy = 20.5, 22.5
    for _ in range(60):
        res = world.step(1.0, 2.0)
        assert (res.state.v, res.state.w) == (1.0, 0.5)
        assert math.hypot(res.state.x - cx, res.state.y - cy) == pytest.approx(2.0, abs=1e-9)


def test_straight_line() -> None:
    world = World(free(), robot=INSTANT, start=RobotState(5.5, 5.5, math.pi / 2))
    for _ in range(50):
        world.step(1.0, 0.0)
    assert world.state.x == pytest.approx(5.5, abs=1e-12)
    assert world.state.y == pytest.approx(10.5, abs=1e-9)
    assert world.time == pytest.approx(5.0, abs=1e-12)


def test_acceleration_limits_are_respected() -> None:
    params = RobotParams()  # max_accel = max_brake = 1 m/s^2, max_yaw_accel = 3 rad/s^2
    world = World(free(), robot=params, start=RobotState(20.5, 20.5, 0.0))
    for k in range(1, 16):
        s = world.step(5.0, 5.0).state  # far beyond the limits
        assert s.v == pytest.approx(min(0.1 * k, 1.0), abs=1e-12)
        assert s.w == pytest.approx(min(0.3 * k, 1.5), abs=1e-12)
    for k in range(1, 6):
        s = world.step(0.0, 0.0).state  # braking at 1 m/s^2
        assert s.v == pytest.approx(1.0 - 0.1 * k, abs=1e-12)
        assert s.w == pytest.approx(max(1.5 - 0.3 * k, 0.0), abs=1e-12)
    rng = np.random.default_rng(0)
    prev = world.state
    for _ in range(200):
        s = world.step(float(rng.uniform(-2, 2)), float(rng.uniform(-3, 3))).state
        assert abs(s.v - prev.v) <= params.max_accel * world.dt + 1e-12
        assert abs(s.w - prev.w) <= params.max_yaw_accel * world.dt + 1e-12
        assert params.min_speed <= s.v <= params.max_speed
        assert abs(s.w) <= params.max_yaw_rate
        prev = s
        if world.collided:
            break


def test_time_is_step_count_times_dt() -> None:
    world = World(free(), dt=0.05, start=RobotState(20.5, 20.5))
    res = None
    for _ in range(7):
        res = world.step(0.0, 0.0)
    assert res is not None
    assert (res.step, world.steps) == (7, 7)
    assert res.time == world.time == 7 * 0.05
    assert res.hit is None


# --- collisions at the exact step --------------------------------------------------------


def test_static_collision_at_the_exact_step_instant_speed() -> None:
    # Centre at x = 0.5, radius 0.25, wall face at x = 3: overlap once x > 2.75.
    # At 1 m/s and dt = 0.1 s, x_k = 0.5 + 0.1 k, so the first overlapping step is k = 23
    # (x = 2.8); k = 22 ends at x = 2.7, 0.05 m clear.
    world = World(east_wall(3), robot=INSTANT, start=RobotState(0.5, 2.5, 0.0))
    results = [world.step(1.0, 0.0) for _ in range(22)]
    assert not any(r.collided for r in results)
    assert results[-1].state.x == pytest.approx(2.7, abs=1e-9)
    assert world.clearance(world.state, world.time) == pytest.approx(0.05, abs=1e-9)
    res = world.step(1.0, 0.0)
    assert (res.step, res.collided, res.hit) == (23, True, "static")
    assert res.state.x == pytest.approx(2.8, abs=1e-9)
    assert world.collided
    assert world.hit == "static"
    with pytest.raises(RunOver, match="static"):
        world.step(0.0, 0.0)


def test_static_collision_at_the_exact_step_with_acceleration() -> None:
    # Default limits: v_k = 0.1 k m/s up to 1 m/s at k = 10, so x_10 = 0.52 + 0.01 * 55 = 1.07;
    # then x_k = 1.07 + 0.1 (k - 10). Overlap needs x > 2.75: k - 10 > 16.8, so k = 27
    # (x = 2.77) collides and k = 26 (x = 2.67) does not.
    world = World(east_wall(3), start=RobotState(0.52, 2.5, 0.0))
    for k in range(1, 27):
        res = world.step(1.0, 0.0)
        assert not res.collided, k
    assert world.state.x == pytest.approx(2.67, abs=1e-9)
    res = world.step(1.0, 0.0)
    assert (res.step, res.hit) == (27, "static")
    assert res.state.x == pytest.approx(2.77, abs=1e-9)


def test_touching_is_not_a_collision() -> None:
    world = World(east_wall(3), start=RobotState(0.5, 2.5))
    assert world.collision_at(RobotState(2.75, 2.5), 0.0) is None  # 3 - 2.75 == 0.25 exactly
    assert world.collision_at(RobotState(2.75 + 1e-9, 2.5), 0.0) == "static"
    # A corner: the wall square's lower-left corner is (3, 0); off by 0.25 along the diagonal.
    d = 0.25 / math.sqrt(2)
    wall = OccupancyGrid(np.array([[False, False], [False, True]]))  # square [1, 2] x [0, 1]
    world = World(wall, start=RobotState(0.5, 1.5))
    assert world.collision_at(RobotState(1.0 - d - 1e-9, 1.0 + d + 1e-9), 0.0) is None
    assert world.collision_at(RobotState(1.0 - d + 1e-6, 1.0 + d - 1e-6), 0.0) == "static"


def test_collision_labels() -> None:
    cells = np.zeros((5, 10), dtype=np.bool_)
    cells[0, 0] = True  # known, top-left
    grid = OccupancyGrid(cells)
    unknown = [UnknownObstacle(x=5, y=2, width=2, height=1)]  # [5, 7] x [2, 3]
    world = World(grid, unknown, [still(4, 8.5, 0.5, 0.3)], start=RobotState(2.5, 2.5))
    assert world.collision_at(RobotState(0.5, 4.5), 0.0) == "static"
    assert world.collision_at(RobotState(5.9, 2.5), 0.0) == "unknown"
    assert world.collision_at(RobotState(8.5, 1.0), 0.0) == "moving:4"
    assert world.collision_at(RobotState(9.9, 2.5), 0.0) == "static"  # the map's east edge
    assert world.collision_at(RobotState(2.5, 2.5), 0.0) is None
    # The unknown rectangle is in the true grid, not in the known map.
    assert world.true_grid.blocked[2, 5]
    assert world.true_grid.blocked[2, 6]
    assert not world.known.blocked[2, 5]


def test_unknown_collision_at_the_exact_step() -> None:
    # A free known map with an unknown block whose west face is at x = 6 (column 6).
    # Start x = 4.5 at 0.5 m/s (instant): x_k = 4.5 + 0.05 k > 5.75 first at k = 26 (5.8).
    world = World(
        free(5, 10),
        [UnknownObstacle(6, 1, 1, 3)],
        robot=INSTANT,
        start=RobotState(4.5, 2.5, 0.0),
    )
    for _ in range(25):
        assert not world.step(0.5, 0.0).collided
    res = world.step(0.5, 0.0)
    assert (res.step, res.hit) == (26, "unknown")


def test_moving_collision_at_the_exact_step_robot_still() -> None:
    # Obstacle r = 0.3 from x = 8.5 west at 1 m/s; robot r = 0.25 still at x = 3.5.
    # Centre distance 5 - t < 0.55 first at t = 4.5 (step 45, 0.5 m); step 44 leaves 0.6 m.
    grid = free(20, 20)
    mover = MovingObstacle(
        7, 0.3, ConstantVelocityMotion((8.5, 10.5), (-1.0, 0.0), map_bounds(grid, 0.3))
    )
    world = World(grid, moving=[mover], start=RobotState(3.5, 10.5, 0.0))
    for k in range(1, 45):
        assert not world.step(0.0, 0.0).collided, k
    assert world.clearance(world.state, world.time) == pytest.approx(0.05, abs=1e-9)
    res = world.step(0.0, 0.0)
    assert (res.step, res.hit) == (45, "moving:7")


def test_moving_collision_at_the_exact_step_both_moving() -> None:
    # Robot east at 0.5 m/s (instant), obstacle west at 1 m/s: the gap 5 - 1.5 t < 0.55
    # first at t = 3.0 (step 30, 0.5 m); at step 29 it is 0.65 m.
    grid = free(20, 20)
    mover = MovingObstacle(
        2, 0.3, ConstantVelocityMotion((8.5, 10.5), (-1.0, 0.0), map_bounds(grid, 0.3))
    )
    world = World(grid, moving=[mover], robot=INSTANT, start=RobotState(3.5, 10.5, 0.0))
    for _ in range(29):
        assert not world.step(0.5, 0.0).collided
    res = world.step(0.5, 0.0)
    assert (res.step, res.hit) == (30, "moving:2")
    assert res.state.x == pytest.approx(5.0, abs=1e-9)


def test_bad_scenarios_are_rejected() -> None:
    with pytest.raises(WorldError, match="start state"):
        World(east_wall(3), start=RobotState(2.9, 2.5))
    with pytest.raises(WorldError, match="moving:1"):
        World(free(), moving=[still(1, 20.5, 20.5, 0.5)], start=RobotState(20.5, 20.0))
    with pytest.raises(WorldError, match="unique"):
        World(
            free(),
            moving=[still(1, 5.0, 5.0, 0.5), still(1, 9.0, 9.0, 0.5)],
            start=RobotState(1.5, 1.5),
        )
    with pytest.raises(WorldError, match="does not fit"):
        World(free(5, 5), [UnknownObstacle(4, 4, 2, 1)], start=RobotState(1.5, 1.5))
    with pytest.raises(WorldError, match="dt"):
        World(free(), dt=0.0, start=RobotState(1.5, 1.5))
    with pytest.raises(WorldError, match="static"):
        World(free(), start=RobotState(0.1, 5.0))  # overlapping the map's west edge
    world = World(free(), start=RobotState(1.5, 1.5))
    with pytest.raises(ValueError, match="finite"):
        world.step(math.nan, 0.0)


# --- clearance ---------------------------------------------------------------------------


def test_clearance_hand_cases() -> None:
    cells = np.zeros((20, 20), dtype=np.bool_)
    cells[9, 10] = True  # row 9 of 20: the square [10, 11] x [10, 11]
    grid = OccupancyGrid(cells)
    world = World(grid, start=RobotState(7.0, 6.0))
    # Nearest is the square's corner (10, 10): a 3-4-5 triangle; the map's edges are 6+ away.
    assert world.clearance(RobotState(7.0, 6.0), 0.0) == 5.0 - 0.25
    # Facing a side: the west face x = 10 from x = 8.5.
    assert world.clearance(RobotState(8.5, 10.7), 0.0) == 1.5 - 0.25
    # Near the map's edge (off-map is blocked): 0.75 to y = 0.
    assert world.clearance(RobotState(4.0, 0.75), 0.0) == 0.75 - 0.25
    # Overlapping: negative; a centre inside the square bottoms out at -radius.
    assert world.clearance(RobotState(9.9, 10.5), 0.0) == pytest.approx(0.1 - 0.25, abs=1e-12)
    assert world.clearance(RobotState(10.5, 10.5), 0.0) == -0.25


def test_clearance_counts_unknown_and_moving_at_time_t() -> None:
    grid = free(20, 20)
    mover = MovingObstacle(
        1, 0.5, ConstantVelocityMotion((10.0, 14.0), (0.0, -1.0), map_bounds(grid, 0.5))
    )
    world = World(grid, [UnknownObstacle(3, 9, 1, 1)], [mover], start=RobotState(10.0, 6.0))
    s = RobotState(10.0, 6.0)
    # The unknown square [3, 4] x [10, 11]: corner (4, 10) from (10, 6) is sqrt(52) away.
    # At t = 0 the mover is 8 m away (7.5 to its edge), at t = 4 it is 4 m away (3.5).
    assert world.clearance(s, 0.0) == pytest.approx(6.0 - 0.25, abs=1e-12)  # the floor y = 0
    assert world.clearance(s, 4.0) == 3.5 - 0.25
    assert world.clearance(s, 7.5) == 0.5 - 0.5 - 0.25  # centres 0.5 apart: edges touch
    unk = World(grid, [UnknownObstacle(3, 9, 1, 1)], start=RobotState(5.0, 11.0))
    assert unk.clearance(RobotState(5.0, 11.0), 0.0) == 1.0 - 0.25  # the unknown square's face


def test_clearance_matches_brute_force_and_collision() -> None:
    rng = np.random.default_rng(11)
    for _ in range(5):
        res = float(rng.choice([1.0, 0.5]))
        origin = (float(rng.uniform(-3, 3)), float(rng.uniform(-3, 3)))
        cells = rng.random((12, 15)) < 0.15
        grid = OccupancyGrid(cells, res, origin)
        free_rc = np.argwhere(~cells)
        r0, c0 = free_rc[0]
        world = World(
            grid,
            robot=RobotParams(radius=0.01),
            start=RobotState(*grid.cell_to_world(int(c0), int(r0))),
        )
        ox, oy = origin
        x1, y1 = ox + 15 * res, oy + 12 * res
        squares = [
            (ox + c * res, oy + (11 - r) * res) for r, c in zip(*np.nonzero(cells), strict=True)
        ]
        for _ in range(200):
            px = float(rng.uniform(ox - 0.5, x1 + 0.5))
            py = float(rng.uniform(oy - 0.5, y1 + 0.5))
            inside = ox <= px <= x1 and oy <= py <= y1
            ref = min(px - ox, x1 - px, py - oy, y1 - py) if inside else 0.0
            for sx, sy in squares:
                dx = max(sx - px, 0.0, px - sx - res)
                dy = max(sy - py, 0.0, py - sy - res)
                ref = min(ref, math.hypot(dx, dy))
            state = RobotState(px, py)
            assert world.clearance(state, 0.0) == pytest.approx(max(ref, 0.0) - 0.01, abs=1e-12)
            assert (world.clearance(state, 0.0) < 0.0) == (
                world.collision_at(state, 0.0) is not None
            )


# --- sensing and determinism -------------------------------------------------------------


def test_sense_uses_the_true_world_now() -> None:
    grid = free(10, 10)
    mover = MovingObstacle(3, 0.5, ConstantVelocityMotion((8.5, 5.5), (-1.0, 0.0), (0, 0, 10, 10)))
    world = World(
        grid,
        [UnknownObstacle(5, 0, 1, 10)],  # the unknown wall x in [5, 6] hides the east side
        [mover],
        robot=INSTANT,
        start=RobotState(1.5, 5.5, 0.0),
        scanner=RangeScanner(beams=4, max_range=8.0),
        tracker=Tracker(max_range=6.0),
    )
    ranges, tracked = world.sense()
    assert ranges.tolist() == [5.5, 3.5, 4.5, 1.5]  # right, forward (unknown wall), ...
    assert tracked == []  # 7 m away
    for _ in range(10):
        world.step(1.0, 0.0)  # the robot to x = 2.5, the mover to x = 7.5 at t = 1
    ranges, tracked = world.sense()
    assert ranges[1] == pytest.approx(2.5, abs=1e-12)
    assert [(o.id, o.vx) for o in tracked] == [(3, -1.0)]
    assert tracked[0].x == pytest.approx(7.5, abs=1e-12)
    assert world.state.x == pytest.approx(2.5, abs=1e-12)
    assert (world.state.y, world.state.yaw) == (5.5, 0.0)
    direct = world.scanner.scan(
        world.true_grid, (world.state.x, world.state.y), 0.0, discs_at([mover], world.time)
    )
    assert np.array_equal(ranges, direct)  # taken at the robot's pose now


def test_runs_are_deterministic() -> None:
    def run() -> list[tuple[float, ...]]:
        grid = free(20, 20)
        mover = MovingObstacle(
            1, 0.4, WaypointMotion([(15.0, 5.0), (15.0, 15.0)], speed=0.7, loop=False)
        )
        world = World(grid, [UnknownObstacle(8, 8, 2, 2)], [mover], start=RobotState(2.5, 2.5))
        out = []
        for k in range(150):
            s = world.step(0.6, 0.4 * math.sin(0.1 * k)).state
            ranges, _ = world.sense()
            out.append((s.x, s.y, s.yaw, s.v, s.w, *ranges.tolist()))
            if world.collided:
                break
        return out

    assert run() == run()


def test_a_world_with_a_response_answers_its_commands_late() -> None:
    instant = World(free(), start=RobotState(5.0, 5.0, 0.0), robot=INSTANT, dt=0.1)
    late = World(
        free(),
        start=RobotState(5.0, 5.0, 0.0),
        robot=INSTANT,
        dt=0.1,
        response=Response(speed_delay=0.2),
    )
    for _ in range(2):
        assert late.step(1.0, 0.0).state.v == 0.0  # the dead time: still the first command
        instant.step(1.0, 0.0)
    assert late.step(1.0, 0.0).state.v == 1.0  # sent at 0.1 s, in force at 0.3 s
    assert instant.state.v == 1.0
    assert late.state.x == pytest.approx(5.1)
