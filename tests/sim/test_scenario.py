"""The scenario file: loading, writing back, and one-line errors naming the file."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
import yaml

from common.config import ConfigError
from common.kinematics import RobotParams
from common.maps.errors import MapFormatError
from sim.obstacles import ConstantVelocityMotion, UnknownObstacle, WaypointMotion
from sim.scenario import (
    MOVED,
    MovingSpec,
    ScannerSpec,
    Scenario,
    UnknownSpec,
    build_world,
    default_timeout,
    load_scenario,
    save_scenario,
    to_yaml,
)

PAPER = Path(__file__).resolve().parents[2] / "zennav" / "scenarios" / "paper_fusion.yaml"

INLINE = """\
name: inline
grid: |
  ........
  ..@@....
  ..@@..#.
  ........
resolution: 0.5
origin: [1.0, -1.0]
start: [1.25, -0.75]
start_yaw: 0.5
goal: [4.75, 0.75]
unknown_obstacles:
  - {x: 5, y: 0, width: 2, height: 1}
moving_obstacles:
  - {id: 3, radius: 0.2, waypoints: [[2.0, -0.5], [4.0, -0.5]], speed: 0.3, loop: true}
  - {id: 4, radius: 0.1, start: [3.0, 0.5], velocity: [0.2, -0.1]}
timeout: 40.0
goal_tolerance: 0.5
dt: 0.05
scanner: {beams: 90, max_range: 4.0}
"""

ROBOT = RobotParams(radius=0.2, max_speed=0.5)


def write(tmp_path: Path, text: str, name: str = "scenario.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def config_error(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_scenario(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path)), msg
    return msg


# ---------------------------------------------------------------- loading


def test_paper_scenario() -> None:
    sc = load_scenario(PAPER)
    assert sc.name == "paper_fusion"
    assert (sc.grid.width, sc.grid.height) == (20, 20)
    assert sc.grid.resolution == 1.0
    assert sc.grid.origin == (0.0, 0.0)
    assert (sc.start, sc.goal, sc.start_yaw) == ((1.5, 1.5), (18.5, 18.5), 0.785)
    assert len(sc.unknown) == 2
    assert sc.unknown == (UnknownObstacle(8, 14, 1, 2), UnknownObstacle(15, 9, 1, 2))
    assert len(sc.moving) == 1
    (mover,) = sc.moving
    assert (mover.id, mover.radius) == (0, 0.35)
    assert isinstance(mover.motion, WaypointMotion)
    assert not sc.grid.is_blocked(*sc.grid.world_to_cell(*sc.start))
    assert not sc.grid.is_blocked(*sc.grid.world_to_cell(*sc.goal))


def test_inline_grid_scenario(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, INLINE))
    assert sc.name == "inline"
    g = sc.grid
    assert (g.width, g.height, g.resolution, g.origin) == (8, 4, 0.5, (1.0, -1.0))
    expected = np.zeros((4, 8), dtype=np.bool_)
    expected[1:3, 2:4] = True
    expected[2, 6] = True
    np.testing.assert_array_equal(g.blocked, expected)
    assert sc.start == (1.25, -0.75)
    assert sc.goal == (4.75, 0.75)
    assert sc.start_yaw == 0.5
    assert sc.unknown == (UnknownObstacle(5, 0, 2, 1),)
    a, b = sc.moving
    assert (a.id, a.radius, b.id, b.radius) == (3, 0.2, 4, 0.1)
    assert isinstance(a.motion, WaypointMotion)
    assert a.motion.loop
    assert isinstance(b.motion, ConstantVelocityMotion)
    (x, y), v = b.position_velocity(0.0)
    assert (x, y) == pytest.approx((3.0, 0.5), abs=1e-12)
    assert v == (0.2, -0.1)
    assert sc.timeout(ROBOT) == 40.0  # the file's, whatever the robot
    assert sc.timeout(RobotParams()) == 40.0
    spec = sc.spec
    assert spec.dt == 0.05
    assert spec.goal_tolerance == 0.5
    assert spec.scanner == ScannerSpec(beams=90, max_range=4.0)


def test_map_file_scenario(tmp_path: Path) -> None:
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "tiny.map").write_text(
        "type octile\nheight 3\nwidth 4\nmap\n....\n.@..\n...@\n"
    )
    p = write(tmp_path, "map: maps/tiny.map\nstart: [0.5, 0.5]\ngoal: [3.5, 2.5]\n")
    sc = load_scenario(p)
    assert sc.name == "scenario"  # the file's stem when the file has no name
    expected = np.array([[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 1]], dtype=np.bool_)
    np.testing.assert_array_equal(sc.grid.blocked, expected)
    assert (sc.grid.resolution, sc.grid.origin) == (1.0, (0.0, 0.0))
    assert (sc.unknown, sc.moving) == ((), ())
    assert sc.spec.timeout is None
    assert sc.spec.goal_tolerance == 0.3
    # the default timeout is the robot's: a slower robot gets longer
    assert sc.timeout(ROBOT) == default_timeout(sc, ROBOT)
    assert sc.timeout(ROBOT) == pytest.approx(30.0 + 4.0 * np.hypot(3.0, 2.0) / 0.5)
    assert sc.timeout(RobotParams()) == pytest.approx(30.0 + 4.0 * np.hypot(3.0, 2.0) / 1.0)


# ---------------------------------------------------------------- writing back


def assert_same_scenario(a: Scenario, b: Scenario) -> None:
    np.testing.assert_array_equal(a.grid.blocked, b.grid.blocked)
    assert (a.grid.resolution, a.grid.origin) == (b.grid.resolution, b.grid.origin)
    assert (a.name, a.start, a.start_yaw, a.goal) == (b.name, b.start, b.start_yaw, b.goal)
    assert a.unknown == b.unknown
    assert [(m.id, m.radius, m.motion) for m in a.moving] == [
        (m.id, m.radius, m.motion) for m in b.moving
    ]
    assert a.timeout(ROBOT) == b.timeout(ROBOT)
    for key in (
        "unknown_obstacles",
        "moving_obstacles",
        "dt",
        "timeout",
        "goal_tolerance",
        "scanner",
    ):
        assert getattr(a.spec, key) == getattr(b.spec, key), key


def test_round_trip_inline(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, INLINE))
    out = save_scenario(sc, tmp_path / "out" / "again.yaml")
    assert out == tmp_path / "out" / "again.yaml"
    again = load_scenario(out)
    assert_same_scenario(sc, again)
    # the same file contents, key for key, but the grid drawn with '@' only
    assert dataclasses.replace(again.spec, grid=None) == dataclasses.replace(sc.spec, grid=None)
    assert again.spec.grid == sc.spec.grid.replace("#", "@")  # type: ignore[union-attr]
    # and once more: a fixed point
    assert to_yaml(again) == to_yaml(sc)


def test_round_trip_keeps_overrides_and_omits_defaults(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, INLINE))
    doc = yaml.safe_load(to_yaml(sc))
    assert doc["scanner"] == {"beams": 90, "max_range": 4.0}
    assert doc["timeout"] == 40.0
    assert doc["goal_tolerance"] == 0.5
    plain = load_scenario(write(tmp_path, "grid: |\n  ...\nstart: [0.5, 0.5]\ngoal: [2.5, 0.5]\n"))
    doc = yaml.safe_load(to_yaml(plain))
    for key in ("scanner", "timeout", "map", *MOVED):
        assert key not in doc, key
    assert doc["grid"] == "...\n"
    assert doc["goal_tolerance"] == 0.3


def test_round_trip_of_a_map_file_scenario_inlines_the_grid(tmp_path: Path) -> None:
    (tmp_path / "tiny.map").write_text("type octile\nheight 2\nwidth 3\nmap\n.@.\n...\n")
    sc = load_scenario(
        write(tmp_path, "map: tiny.map\nstart: [0.5, 0.5]\ngoal: [2.5, 1.5]\nname: t\n")
    )
    text = to_yaml(sc)
    assert "map:" not in text
    again = load_scenario(write(tmp_path, text, "t2.yaml"))
    assert_same_scenario(sc, again)


def test_round_trip_paper(tmp_path: Path) -> None:
    sc = load_scenario(PAPER)
    again = load_scenario(save_scenario(sc, tmp_path / "paper.yaml"))
    assert_same_scenario(sc, again)


def test_grid_is_written_as_a_literal_block() -> None:
    text = to_yaml(load_scenario(PAPER))
    assert "grid: |\n  ....................\n" in text


# ---------------------------------------------------------------- errors


BASE = "start: [0.5, 0.5]\ngoal: [2.5, 0.5]\n"


def test_both_map_and_grid(tmp_path: Path) -> None:
    (tmp_path / "m.map").write_text("type octile\nheight 1\nwidth 3\nmap\n...\n")
    msg = config_error(write(tmp_path, BASE + "map: m.map\ngrid: |\n  ...\n"))
    assert "exactly one of 'map' and 'grid'" in msg


def test_neither_map_nor_grid(tmp_path: Path) -> None:
    assert "exactly one of 'map' and 'grid'" in config_error(write(tmp_path, BASE))


def test_start_in_a_blocked_cell(tmp_path: Path) -> None:
    p = write(tmp_path, "grid: |\n  @..\nstart: [0.5, 0.5]\ngoal: [2.5, 0.5]\n")
    assert config_error(p) == f"{p}: start (0.5, 0.5) is in a blocked cell or off the map"


def test_goal_off_the_map(tmp_path: Path) -> None:
    p = write(tmp_path, "grid: |\n  ...\nstart: [0.5, 0.5]\ngoal: [3.5, 0.5]\n")
    assert config_error(p) == f"{p}: goal (3.5, 0.5) is in a blocked cell or off the map"


@pytest.mark.parametrize("key", ["robot", "dwa", "controller", "keypoints"])
def test_a_section_that_moved_to_the_stack_config(tmp_path: Path, key: str) -> None:
    p = write(tmp_path, "grid: |\n  ...\n" + BASE + f"{key}: {{}}\n")
    assert config_error(p) == (
        f"{p}: {key!r} is not part of a scenario: the robot profile and the planners' "
        "settings are in the stack config (see common/stack.py)"
    )


def test_moved_names_the_old_sections() -> None:
    assert set(MOVED) == {"robot", "dwa", "controller", "keypoints"}


def test_unknown_key_in_scanner(tmp_path: Path) -> None:
    p = write(tmp_path, "grid: |\n  ...\n" + BASE + "scanner: {beems: 10}\n")
    msg = config_error(p)
    assert msg.startswith(f"{p}.scanner: unknown key 'beems' (known: ")
    assert "beams" in msg


def test_unknown_top_level_key(tmp_path: Path) -> None:
    p = write(tmp_path, "grid: |\n  ...\n" + BASE + "goals: [1, 2]\n")
    assert config_error(p).startswith(f"{p}: unknown key 'goals' (known: ")


def test_bad_values(tmp_path: Path) -> None:
    for text in ("goal_tolerance: 0\n", "goal_tolerance: -0.1\n", "dt: 0\n", "dt: 1.5\n"):
        p = write(tmp_path, "grid: |\n  ...\n" + BASE + text)
        assert config_error(p) == f"{p}: goal_tolerance must be > 0 and dt 0..1.0 s"
    for text, what in (
        (BASE + "dt: .nan\n", "dt"),
        ("start: [.inf, 0.5]\ngoal: [2.5, 0.5]\n", "start"),
    ):
        p = write(tmp_path, "grid: |\n  ...\n" + text)
        assert config_error(p).startswith(f"{p}: {what} must be finite, got "), config_error(p)
    p = write(tmp_path, "grid: |\n  ...\n" + BASE + "scanner: {beams: 1.5}\n")
    assert config_error(p) == f"{p}.scanner.beams: expected a whole number, got 1.5"


def test_moving_obstacle_with_both_waypoints_and_start(tmp_path: Path) -> None:
    p = write(
        tmp_path,
        "grid: |\n  ...\n"
        + BASE
        + "moving_obstacles:\n"
        + "  - {id: 7, radius: 0.2, waypoints: [[0.5, 0.5], [1.5, 0.5]], speed: 0.1,"
        + " start: [1.0, 0.5]}\n",
    )
    assert config_error(p) == (
        f"{p}.moving_obstacles[0]: moving obstacle 7: give either waypoints or start"
    )


def test_moving_obstacle_with_neither(tmp_path: Path) -> None:
    p = write(tmp_path, "grid: |\n  ...\n" + BASE + "moving_obstacles:\n  - {id: 1, radius: 0.2}\n")
    assert "give either waypoints or start" in config_error(p)
    with pytest.raises(ValueError, match="give either waypoints or start"):
        MovingSpec(id=1, radius=0.2)


def test_bad_moving_obstacle_radius(tmp_path: Path) -> None:
    p = write(
        tmp_path,
        "grid: |\n  ...\n"
        + BASE
        + "moving_obstacles:\n  - {id: 1, radius: 0.0, start: [1.0, 0.5]}\n",
    )
    assert "radius must be > 0 m" in config_error(p)


def test_missing_start(tmp_path: Path) -> None:
    assert "start" in config_error(write(tmp_path, "grid: |\n  ...\ngoal: [2.5, 0.5]\n"))


def test_bad_unknown_obstacle_type(tmp_path: Path) -> None:
    p = write(tmp_path, "grid: |\n  ...\n" + BASE + "unknown_obstacles:\n  - {x: 1.5, y: 0}\n")
    assert config_error(p) == f"{p}.unknown_obstacles[0].x: expected a whole number, got 1.5"


def test_unknown_obstacle_off_the_map(tmp_path: Path) -> None:
    p = write(
        tmp_path,
        "grid: |\n  ...\n" + BASE + "unknown_obstacles:\n  - {x: 2, y: 0, width: 2}\n",
    )
    config_error(p)


def test_bad_inline_grid_names_the_file(tmp_path: Path) -> None:
    p = write(tmp_path, "grid: |\n  ..x\n" + BASE)
    with pytest.raises(MapFormatError) as info:
        load_scenario(p)
    assert str(p) in str(info.value)
    assert "\n" not in str(info.value)


def test_invalid_yaml(tmp_path: Path) -> None:
    p = write(tmp_path, "grid: |\n  ...\nstart: [0.5, 0.5\ngoal: [2.5, 0.5]\n")
    msg = config_error(p)
    assert msg.startswith(f"{p}:")
    assert "invalid YAML" in msg


def test_unknown_spec_fields() -> None:
    assert UnknownSpec(1, 2) == UnknownSpec(x=1, y=2, width=1, height=1)


# ---------------------------------------------------------------- the world it builds


def test_build_world_puts_the_given_robot_at_the_start(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, INLINE))
    w = build_world(sc, ROBOT)
    assert w.robot == ROBOT
    assert w.time == 0.0
    assert w.dt == 0.05
    st = w.state
    assert (st.x, st.y, st.yaw, st.v, st.w) == (1.25, -0.75, 0.5, 0.0, 0.0)
    assert w.scanner.beams == 90
    assert w.scanner.max_range == 4.0
    assert len(w.unknown) == 1
    assert [m.id for m in w.moving] == [3, 4]
    assert w.true_grid.blocked[0, 5:7].all()  # the unknown obstacle is in the truth
    assert not sc.grid.blocked[0, 5:7].any()  # but not in the known map
    ranges, _ = w.sense()
    assert ranges.shape == (90,)
    assert ranges.max() <= 4.0
    # another robot, the same scenario
    other = build_world(sc, RobotParams())
    assert other.robot == RobotParams()
    other.step(1.0, 0.0)
    w.step(1.0, 0.0)
    assert other.state.v == w.state.v  # the same acceleration limit (1 m/s^2 by default)...
    for _ in range(20):
        other.step(1.0, 0.0)
        w.step(1.0, 0.0)
    assert w.state.v == 0.5  # ... but each robot its own top speed
    assert other.state.v == 1.0


def test_build_world_is_fresh_each_time(tmp_path: Path) -> None:
    sc = load_scenario(write(tmp_path, INLINE))
    a = build_world(sc, ROBOT)
    a.step(0.5, 0.0)
    b = build_world(sc, ROBOT)
    assert b.time == 0.0
    assert (b.state.x, b.state.y) == sc.start


@pytest.mark.parametrize("scanner", ["{beams: 0}", "{max_range: 0.0}", "{noise_std: -1.0}"])
def test_a_bad_scanner_is_a_config_error(tmp_path: Path, scanner: str) -> None:
    p = write(tmp_path, "grid: |\n  ...\n" + BASE + f"scanner: {scanner}\n")
    assert config_error(p).startswith(f"{p}.scanner: ")
