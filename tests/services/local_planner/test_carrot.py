"""services.local_planner.carrot: the point a fixed distance along the route ahead of the
robot's place on it, searched forward only."""

from __future__ import annotations

import numpy as np
import pytest

from services.local_planner.carrot import Aim, Carrot


def xy(aim: Aim | None) -> tuple[float, float] | None:
    return None if aim is None else (aim.x, aim.y)


def line(a: tuple[float, float], b: tuple[float, float], n: int) -> np.ndarray:
    return np.linspace(a, b, n + 1)


def test_the_carrot_is_the_lookahead_along_the_route_from_the_robots_place() -> None:
    c = Carrot(line((0.0, 0.0), (10.0, 0.0), 10))
    assert xy(c.target(0.0, 0.3, 2.5)) == pytest.approx((2.5, 0.0))  # placed at pose 0, 2.5 on
    assert xy(c.target(2.2, 0.1, 2.5)) == pytest.approx((4.5, 0.0))  # placed at (2, 0)
    assert xy(c.target(4.2, -0.2, 2.5)) == pytest.approx((6.5, 0.0))  # placed at (4, 0)
    assert c.index == 4
    aim = c.target(4.2, 0.0, 2.5)
    assert aim is not None
    assert aim.remaining == pytest.approx(6.0)  # from the robot's place, (4, 0), to the end
    # The place moves on at most `search` (3 m) a call: a robot seen 7 m on is placed 3 on.
    assert xy(c.target(11.0, 0.0, 0.5)) == pytest.approx((7.5, 0.0))


def test_round_a_corner_the_distance_is_along_the_route() -> None:
    route = np.vstack((line((0.0, 0.0), (2.0, 0.0), 4), line((2.0, 0.0), (2.0, 4.0), 8)[1:]))
    assert xy(Carrot(route).target(1.0, 0.0, 2.0)) == pytest.approx((2.0, 1.0))


def test_near_the_end_the_carrot_is_the_end() -> None:
    c = Carrot(line((0.0, 0.0), (3.0, 0.0), 6))
    assert xy(c.target(2.5, 0.0, 2.0)) == (3.0, 0.0)


def test_a_route_that_doubles_back_is_not_skipped_along() -> None:
    # Out 4 m along y = 0 and back along y = 0.5: at the start the robot is nearer the way
    # back's end than anything but the first poses, and must stay on the way out.
    out = line((0.0, 0.0), (4.0, 0.0), 16)
    back = line((4.0, 0.5), (0.0, 0.5), 16)
    c = Carrot(np.vstack((out, back)), search=3.0)
    assert xy(c.target(0.0, 0.3, 1.0)) == pytest.approx((1.0, 0.0))
    assert c.index == 0


def test_the_place_never_moves_back() -> None:
    c = Carrot(line((0.0, 0.0), (10.0, 0.0), 20))
    c.target(2.5, 0.0, 1.0)
    assert xy(c.target(1.0, 0.0, 1.0)) == pytest.approx((3.5, 0.0))


def test_no_route_no_carrot_and_reset_starts_over() -> None:
    c = Carrot()
    assert c.target(0.0, 0.0, 1.0) is None
    c.reset(line((0.0, 0.0), (0.0, 5.0), 5))
    assert xy(c.target(0.0, 0.0, 1.0)) == pytest.approx((0.0, 1.0))
    c.reset(np.array([[7.0, 7.0]]))
    assert xy(c.target(0.0, 0.0, 1.0)) == (7.0, 7.0)
