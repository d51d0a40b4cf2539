"""NED <-> ENU as MAVROS converts, and the local frame placed on the map."""

from __future__ import annotations

import math

import pytest

from services.mavlink_bridge.frames import (
    MapPlacement,
    body_forward_speed,
    enu_to_ned,
    ned_to_enu,
    yaw_rate_enu,
)


@pytest.mark.parametrize(
    ("ned", "enu"),
    [
        ((1.0, 0.0, 0.0), (0.0, 1.0, math.pi / 2)),  # north, heading north
        ((0.0, 2.0, math.pi / 2), (2.0, 0.0, 0.0)),  # east, heading east
        ((-3.0, -1.0, math.pi), (-1.0, -3.0, -math.pi / 2)),  # south-west, heading south
        ((0.0, 0.0, -math.pi / 2), (0.0, 0.0, math.pi)),  # heading west
    ],
)
def test_ned_to_enu_is_mavros(
    ned: tuple[float, float, float], enu: tuple[float, float, float]
) -> None:
    assert ned_to_enu(*ned) == pytest.approx(enu, abs=1e-12)
    assert enu_to_ned(*enu) == pytest.approx(ned, abs=1e-12)


def test_yaw_rate_flips_sign() -> None:
    assert yaw_rate_enu(0.3) == -0.3  # clockwise in NED is clockwise: negative CCW
    assert yaw_rate_enu(-1.25) == 1.25


def test_forward_speed_is_the_velocity_along_the_heading() -> None:
    assert body_forward_speed(1.0, 0.0, 0.0) == pytest.approx(1.0)
    assert body_forward_speed(0.0, 2.0, math.pi / 2) == pytest.approx(2.0)
    assert body_forward_speed(0.0, 2.0, -math.pi / 2) == pytest.approx(-2.0)  # reversing
    assert body_forward_speed(3.0, 0.0, math.pi / 2) == pytest.approx(0.0, abs=1e-12)  # sliding


def test_the_placement_rotates_then_translates() -> None:
    place = MapPlacement((10.0, 5.0), math.pi / 2)
    assert place.to_map(1.0, 0.0, 0.0) == pytest.approx((10.0, 6.0, math.pi / 2))
    assert place.to_map(0.0, 2.0, math.pi / 2) == pytest.approx((8.0, 5.0, math.pi))
    assert place.from_map(*place.to_map(1.5, -2.0, 0.3)) == pytest.approx((1.5, -2.0, 0.3))
    assert MapPlacement().to_map(1.0, 2.0, 0.5) == (1.0, 2.0, 0.5)
