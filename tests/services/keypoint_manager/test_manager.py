"""The key-point manager on hand-made paths; every KeypointConfig field given explicitly."""

from __future__ import annotations

import numpy as np
import pytest

from common.messages import FollowState
from services.keypoint_manager.manager import (
    KeypointConfig,
    KeypointManager,
    Visible,
)


def config(**kw: float) -> KeypointConfig:
    base: dict[str, float] = {
        "switch_radius": 0.5,
        "blind_radius": 0.15,
        "goal_tolerance": 0.25,
        "pass_tolerance": 1.0,
        "lookahead": 2,
        "blocked_clearance": 0.25,
        "no_progress_time": 10.0,
        "min_progress": 0.25,
    }
    base.update(kw)
    return KeypointConfig(**base)  # type: ignore[arg-type]


# An L: 4 m east, then 3 m north (7 m in all), then 2 m east (9 m).
L_PATH = [(0.0, 0.0), (4.0, 0.0), (4.0, 3.0), (6.0, 3.0)]


def manager(path: list[tuple[float, float]] | None = None, **kw: float) -> KeypointManager:
    return KeypointManager(list(L_PATH if path is None else path), config(**kw))


# ---------------------------------------------------------------- switching


def test_starts_at_the_first_key_point_after_the_start() -> None:
    m = manager()
    s = m.update(0.0, (0.0, 0.0))
    assert (s.state, s.index, s.target) == (FollowState.FOLLOWING, 1, (4.0, 0.0))
    assert s.reason == ""


def test_switches_within_switch_radius() -> None:
    m = manager()
    assert m.update(0.0, (3.4, 0.0)).index == 1  # 0.6 m short
    s = m.update(1.0, (3.6, 0.2))  # 0.447 m from (4, 0)
    assert (s.index, s.target) == (2, (4.0, 3.0))


def test_switches_several_at_once() -> None:
    m = manager(switch_radius=1.5)
    # within 1.5 m of (4, 0) and then of (4, 3)? no: 1.58 m from (4, 3); only one switch
    assert m.update(0.0, (4.0, 1.42)).index == 2
    m = manager(switch_radius=3.5)
    assert m.update(0.0, (4.0, 0.5)).index == 3  # both (4, 0) and (4, 3) within 3.5 m


def test_switches_when_passed() -> None:
    m = manager(switch_radius=0.5, pass_tolerance=1.2)
    # swung wide past (4, 0): beyond it along the first segment, 1 m from the next one
    s = m.update(0.0, (5.0, 0.5))
    assert s.index == 2


def test_no_switch_beside_a_point_not_yet_reached() -> None:
    m = manager(switch_radius=0.5, pass_tolerance=1.2)
    # beside the next segment but not yet beyond (4, 0) along the first one
    assert m.update(0.0, (3.0, 1.0)).index == 1
    # beyond (4, 0) but far from the outgoing segment
    assert m.update(1.0, (4.5, -2.0)).index == 1
    # beyond and just outside pass_tolerance of it
    assert m.update(2.0, (5.3, 0.5)).index == 1
    # and then within it
    assert m.update(3.0, (5.1, 0.5)).index == 2


def test_never_switches_past_the_goal() -> None:
    m = manager(switch_radius=50.0)
    s = m.update(0.0, (0.0, 0.0))
    assert s.index == 3
    assert s.target == (6.0, 3.0)
    assert s.state is FollowState.FOLLOWING  # switch_radius does not make it ARRIVED


# ---------------------------------------------------------------- arrival


def test_arrived_within_goal_tolerance() -> None:
    m = manager(switch_radius=0.5, goal_tolerance=0.25)
    m.update(0.0, (4.0, 0.0))
    m.update(1.0, (4.0, 3.0))
    s = m.update(2.0, (5.7, 3.0))  # 0.3 m short
    assert s.state is FollowState.FOLLOWING
    assert s.index == 3
    s = m.update(3.0, (5.8, 3.1))  # 0.224 m
    assert s.state is FollowState.ARRIVED
    assert (s.index, s.target, s.progress, s.remaining) == (3, (6.0, 3.0), 1.0, 0.0)


def test_arrival_needs_the_goal_to_be_the_current_key_point() -> None:
    # a path that passes back by its goal: near the goal early on is not arrival
    path = [(0.0, 0.0), (4.0, 0.0), (4.0, 2.0), (1.0, 0.1)]
    m = manager(path)
    s = m.update(0.0, (1.0, 0.0))
    assert s.state is FollowState.FOLLOWING
    assert s.index == 1


def test_single_point_path_is_the_goal() -> None:
    m = KeypointManager([(2.0, 1.0)], config())
    s = m.update(0.0, (0.0, 1.0))
    assert (s.state, s.index, s.target) == (FollowState.FOLLOWING, 0, (2.0, 1.0))
    assert s.remaining == 2.0
    assert s.progress == 1.0  # a zero-length path counts as all covered
    assert m.update(1.0, (1.9, 1.0)).state is FollowState.ARRIVED


def test_empty_path_is_rejected() -> None:
    with pytest.raises(ValueError, match="at least the goal"):
        KeypointManager([], config())


# ---------------------------------------------------------------- progress


def test_progress_and_remaining_on_a_hand_path() -> None:
    m = manager()  # total 9 m
    s = m.update(0.0, (0.0, 0.0))
    assert (s.progress, s.remaining) == (0.0, 9.0)
    s = m.update(1.0, (1.0, 0.0))  # 3 to (4, 0) + 3 + 2
    assert s.remaining == 8.0
    assert s.progress == pytest.approx(1.0 / 9.0, abs=1e-15)
    s = m.update(2.0, (4.0, 1.5))  # on the next segment, but not beyond (4, 0): not passed
    assert (s.index, s.remaining) == (1, 1.5 + 5.0)
    s = m.update(3.0, (4.25, 1.75))  # beyond it, 0.25 m from the next segment: passed
    assert s.index == 2
    assert s.remaining == pytest.approx((0.25**2 + 1.25**2) ** 0.5 + 2.0, abs=1e-15)
    assert s.progress == pytest.approx(1.0 - s.remaining / 9.0, abs=1e-15)
    s = m.update(4.0, (5.0, 3.25))
    assert s.index == 3
    assert s.remaining == pytest.approx((1.0 + 0.25**2) ** 0.5, abs=1e-15)


def test_progress_is_clipped_at_zero_off_the_path() -> None:
    m = manager()
    s = m.update(0.0, (-3.0, -4.0))  # 8.06 m from (4, 0): more than the whole path
    assert s.remaining == pytest.approx(65**0.5 + 5.0)
    assert s.progress == 0.0


def test_remaining_via_the_current_key_point() -> None:
    m = manager()
    assert m.remaining((4.0, 4.0)) == 4.0 + 5.0  # straight-line to (4, 0), then 3 + 2
    m.update(0.0, (3.9, 0.0))
    assert m.remaining((4.0, 4.0)) == 1.0 + 2.0


# ---------------------------------------------------------------- blocked


def test_blocked_by_a_new_obstacle_near_the_path_ahead() -> None:
    m = manager(blocked_clearance=0.25, lookahead=2)
    pose = (1.0, 0.0)
    # on the segment robot -> (4, 0): 0.2 m off it
    s = m.update(0.0, pose, np.array([[2.0, 0.2]]))
    assert s.state is FollowState.BLOCKED
    assert "new obstacle 0.20 m" in s.reason
    assert "4.0,0.0" in s.reason
    # 0.3 m off: clear
    s = m.update(0.1, pose, np.array([[2.0, 0.3], [2.0, -0.3]]))
    assert s.state is FollowState.FOLLOWING
    assert s.reason == ""


def test_blocked_on_the_second_segment_ahead() -> None:
    m = manager(lookahead=2)
    s = m.update(0.0, (1.0, 0.0), np.array([[4.1, 2.0]]))  # beside (4, 0) -> (4, 3)
    assert s.state is FollowState.BLOCKED
    assert "toward 4.0,3.0" in s.reason


def test_only_lookahead_segments_are_checked() -> None:
    beside_third = np.array([[5.0, 3.1]])  # beside (4, 3) -> (6, 3), the third segment ahead
    assert manager(lookahead=2).update(0.0, (1.0, 0.0), beside_third).state is (
        FollowState.FOLLOWING
    )
    assert manager(lookahead=3).update(0.0, (1.0, 0.0), beside_third).state is (FollowState.BLOCKED)
    # lookahead 1: only robot -> current key point
    beside_second = np.array([[4.1, 2.0]])
    assert manager(lookahead=1).update(0.0, (1.0, 0.0), beside_second).state is (
        FollowState.FOLLOWING
    )


def test_segments_behind_the_robot_are_not_checked() -> None:
    m = manager()
    s = m.update(0.0, (2.0, 0.0), np.array([[0.5, 0.1]]))  # beside the path already driven
    assert s.state is FollowState.FOLLOWING


def test_no_obstacles_given_is_not_blocked() -> None:
    m = manager()
    assert m.update(0.0, (1.0, 0.0), None).state is FollowState.FOLLOWING
    assert m.update(0.1, (1.0, 0.0), np.zeros((0, 2))).state is FollowState.FOLLOWING


def test_blocked_after_no_progress_time() -> None:
    m = manager(no_progress_time=10.0, min_progress=0.25)
    assert m.update(0.0, (1.0, 0.0)).state is FollowState.FOLLOWING
    assert m.update(5.0, (1.2, 0.0)).state is FollowState.FOLLOWING  # only 0.2 m closer
    assert m.update(9.5, (1.2, 0.0)).state is FollowState.FOLLOWING
    s = m.update(10.0, (1.2, 0.0))
    assert s.state is FollowState.BLOCKED
    assert s.reason == "no progress for 10.0 s"


def test_progress_restarts_the_no_progress_clock() -> None:
    m = manager(no_progress_time=10.0, min_progress=0.25)
    m.update(0.0, (1.0, 0.0))
    m.update(8.0, (1.3, 0.0))  # 0.3 m closer: clock restarts at 8
    assert m.update(17.5, (1.3, 0.0)).state is FollowState.FOLLOWING
    assert m.update(18.0, (1.3, 0.0)).state is FollowState.BLOCKED


def test_replace_path_restarts() -> None:
    m = manager(no_progress_time=10.0)
    m.update(0.0, (3.9, 0.0))
    m.update(1.0, (4.0, 2.9))
    assert m.index == 3
    assert m.update(12.0, (4.0, 2.9)).state is FollowState.BLOCKED  # no progress since 1.0
    new = [(4.0, 2.9), (4.0, 6.0), (8.0, 6.0)]
    m.replace_path(new, 12.0)
    assert m.key_points == new
    assert m.goal == (8.0, 6.0)
    s = m.update(12.0, (4.0, 2.9))
    assert (s.state, s.index, s.target) == (FollowState.FOLLOWING, 1, (4.0, 6.0))
    assert s.remaining == pytest.approx(3.1 + 4.0)
    assert s.progress == pytest.approx(0.0, abs=1e-12)
    # the no-progress clock restarted at 12
    assert m.update(21.5, (4.0, 2.9)).state is FollowState.FOLLOWING
    assert m.update(22.0, (4.0, 2.9)).state is FollowState.BLOCKED


def test_replace_path_with_the_goal_alone() -> None:
    m = manager()
    m.replace_path([(6.0, 3.0)], 0.0)
    s = m.update(0.0, (5.0, 3.0))
    assert (s.index, s.target, s.remaining) == (0, (6.0, 3.0), 1.0)


def test_key_points_are_stored_as_floats() -> None:
    m = KeypointManager([(0, 0), (3, 4)], config())
    assert m.key_points == [(0.0, 0.0), (3.0, 4.0)]
    assert all(isinstance(c, float) for p in m.key_points for c in p)
    assert m.update(0.0, (0.0, 0.0)).remaining == 5.0


# ---------------------------------------------------------------- the next key point in sight


def _sight(blocked_from: float) -> Visible:
    """A 'visible' predicate for L_PATH: from (4, 3) it sees everything; elsewhere only where
    the robot stands at y <= blocked_from (a corridor mouth it must square up to)."""

    def visible(a: tuple[float, float], b: tuple[float, float]) -> bool:
        return b == (6.0, 3.0) or a[1] <= blocked_from

    return visible


def test_no_early_switch_when_the_next_key_point_is_out_of_sight() -> None:
    # 0.447 m from (4, 0): within the 0.5 m switch radius, but the robot cannot drive straight
    # to (4, 3) from there; within the 0.15 m blind radius it switches all the same
    m = KeypointManager(list(L_PATH), config(), _sight(blocked_from=0.1))
    assert m.update(0.0, (3.6, 0.2)).index == 1
    assert m.update(1.0, (3.8, 0.05)).index == 2  # in sight: 0.206 m away
    m = KeypointManager(list(L_PATH), config(), _sight(blocked_from=-1.0))
    assert m.update(0.0, (3.6, 0.2)).index == 1
    assert m.update(1.0, (3.8, 0.2)).index == 1  # 0.283 m: still out of sight
    assert m.update(2.0, (3.85, 0.15)).index == 1  # 0.212 m: still out of sight
    assert m.update(3.0, (3.9, 0.1)).index == 2  # 0.141 m < 0.15 m: close enough


def test_passing_a_key_point_needs_the_next_in_sight_too() -> None:
    # beyond (4, 0) and 0.8 m from the outgoing segment, but not in sight of (4, 3)
    m = KeypointManager(list(L_PATH), config(), _sight(blocked_from=-1.0))
    assert m.update(0.0, (4.8, 0.6)).index == 1
    m = KeypointManager(list(L_PATH), config())
    assert m.update(0.0, (4.8, 0.6)).index == 2


def test_a_new_path_keeps_the_sight_test() -> None:
    m = KeypointManager(list(L_PATH), config(), _sight(blocked_from=-1.0))
    m.replace_path(list(L_PATH), 1.0)
    assert m.update(1.0, (3.6, 0.2)).index == 1


def test_a_blind_radius_beyond_the_switch_radius_is_refused() -> None:
    with pytest.raises(ValueError, match=r"blind_radius must be 0\.\.switch_radius"):
        config(blind_radius=0.6)
    with pytest.raises(ValueError, match=r"blind_radius must be 0\.\.switch_radius"):
        config(blind_radius=-0.1)


# ---------------------------------------------------------------- skip_ahead

# An S of small bends, as a car's route has them: key points 1 m apart, zigzagging 0.2 m.
S_PATH = [(0.0, 0.0), (1.0, 0.2), (2.0, 0.0), (3.0, 0.2), (4.0, 0.0), (8.0, 0.0)]


def test_a_robot_that_cut_the_bends_is_held_back_without_skip_ahead() -> None:
    # On the last segment, 0.3 m off the key points it never came near: they stay due.
    m = manager(S_PATH, switch_radius=0.1, blind_radius=0.1, pass_tolerance=0.4)
    assert m.update(0.0, (0.0, 0.0)).index == 1
    assert m.update(1.0, (4.5, 0.3)).index == 1


def test_skip_ahead_moves_on_to_the_segment_the_robot_is_on() -> None:
    m = manager(S_PATH, switch_radius=0.1, blind_radius=0.1, pass_tolerance=0.4, skip_ahead=5.0)
    assert m.update(0.0, (0.0, 0.0)).index == 1
    s = m.update(1.0, (4.5, 0.3))
    assert (s.index, s.target) == (5, (8.0, 0.0))


def test_skip_ahead_looks_only_that_far_along_the_path() -> None:
    # The last segment starts 4.08 m along from key point 0: out of reach of 3 m.
    m = manager(S_PATH, switch_radius=0.1, blind_radius=0.1, pass_tolerance=0.4, skip_ahead=3.0)
    m.update(0.0, (0.0, 0.0))
    assert m.update(1.0, (4.5, 0.3)).index == 1


def test_skip_ahead_keeps_a_key_point_of_a_segment_the_robot_is_still_on() -> None:
    m = manager(S_PATH, switch_radius=0.1, blind_radius=0.1, pass_tolerance=0.4, skip_ahead=5.0)
    m.update(0.0, (0.0, 0.0))
    assert m.update(1.0, (0.5, 0.05)).index == 1  # on the first segment: (1, 0.2) is due
