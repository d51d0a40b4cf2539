"""Routes: the rest of a route, the same route, flips and the planner's commitment."""

from __future__ import annotations

import numpy as np
import pytest

from services.global_planner.routes import (
    Commitment,
    CommitmentConfig,
    count_flips,
    length,
    rest_of,
    same_route,
)


def route(*pts: tuple[float, float]) -> np.ndarray:
    return np.array(pts, dtype=np.float64)


# Around a pillar centred at (5, 0): north of it or south of it.
NORTH = route((0.0, 0.0), (4.0, 4.0), (6.0, 4.0), (10.0, 0.0))
SOUTH = route((0.0, 0.0), (4.0, -4.0), (6.0, -4.0), (10.0, 0.0))


def test_length_and_rest() -> None:
    assert length(route((0.0, 0.0), (3.0, 4.0), (3.0, 5.0))) == pytest.approx(6.0)
    assert length(route((1.0, 1.0))) == 0.0
    rest = rest_of(route((0.0, 0.0), (10.0, 0.0), (10.0, 10.0)), (4.0, 1.0))
    assert rest.tolist() == [[4.0, 1.0], [4.0, 0.0], [10.0, 0.0], [10.0, 10.0]]


def test_same_route_is_judged_on_what_is_ahead() -> None:
    # A replan from halfway along the north route is the same route.
    later = route((4.0, 4.1), (6.0, 4.0), (10.0, 0.0))
    assert same_route(later, NORTH, 1.0)
    assert not same_route(SOUTH, NORTH, 1.0)
    assert not same_route(NORTH, SOUTH, 1.0)
    # Within the tolerance everywhere: the same route drawn a little differently.
    assert same_route(route((0.0, 0.0), (4.0, 4.5), (6.0, 4.5), (10.0, 0.0)), NORTH, 1.0)


def test_count_flips() -> None:
    assert count_flips([NORTH, NORTH, SOUTH], 1.0) == 0  # one change of mind is no flip
    assert count_flips([NORTH, SOUTH, NORTH], 1.0) == 1
    assert count_flips([NORTH, SOUTH, NORTH, SOUTH, NORTH], 1.0) == 3
    assert count_flips([], 1.0) == 0


def test_a_clear_route_is_kept_against_a_slightly_shorter_one() -> None:
    c = Commitment(CommitmentConfig(hysteresis=0.15, min_gain=1.0))
    assert c.decide(0.0, (0.0, 0.0), NORTH, None).adopt
    c.commit(NORTH)
    # South is 13% shorter than the rest of north: not clearly shorter, north stays.
    shorter = route((0.0, 0.0), (4.0, -2.6), (6.0, -2.6), (10.0, 0.0))
    assert length(shorter) < 0.9 * length(NORTH)
    assert length(shorter) > 0.85 * length(NORTH)
    d = c.decide(1.0, (0.5, 0.5), shorter, None)  # half a metre along north since
    assert not d.adopt
    assert d.why.startswith("kept the current route")
    # Asked again without headway since: north is not working, and the other route is taken.
    d = c.decide(2.0, (0.5, 0.5), shorter, None)
    assert d.adopt
    assert d.why.startswith("no progress along the current route")


def test_no_return_on_no_progress_to_a_route_that_stalled_too() -> None:
    """North stalls and south is taken; south stalls too: north is not taken again on that
    ground within stall_memory (the robot would turn back and forth between them), only
    after it."""
    c = Commitment(CommitmentConfig(stall_memory=60.0))
    c.commit(NORTH)
    c.decide(1.0, (0.0, 0.0), SOUTH, None)  # the first replan: north has had its chance
    d = c.decide(2.0, (0.0, 0.0), SOUTH, None)
    assert d.adopt
    assert d.why.startswith("no progress")
    c.commit(SOUTH)
    c.decide(3.0, (0.0, 0.0), NORTH, None)
    d = c.decide(4.0, (0.0, 0.0), NORTH, None)
    assert not d.adopt
    assert d.why == "kept the current route (13.3 m left): the new one stalled too"
    assert c.flips == 0
    # Once north's stall is 60 s old it may be tried again (and counts as a flip).
    d = c.decide(62.0, (0.0, 0.0), NORTH, None)
    assert d.adopt
    c.commit(NORTH)
    assert c.flips == 1
    # A route blocked on the map is still left, for whichever route.
    assert c.decide(63.0, (0.0, 0.0), SOUTH, blocked_at=(5.0, 4.0)).adopt


def test_a_clearly_shorter_route_replaces_the_current_one() -> None:
    c = Commitment(CommitmentConfig(hysteresis=0.15, min_gain=1.0))
    c.commit(NORTH)
    straight = route((0.5, 0.5), (10.0, 0.0))
    d = c.decide(1.0, (0.5, 0.5), straight, None)
    assert d.adopt
    assert "shorter" in d.why


def test_the_gain_must_also_be_enough_metres() -> None:
    c = Commitment(CommitmentConfig(hysteresis=0.15, min_gain=5.0))
    c.commit(NORTH)
    assert not c.decide(1.0, (0.5, 0.5), route((0.5, 0.5), (10.0, 0.0)), None).adopt


def test_a_blocked_route_is_replaced_and_remembered_for_a_while() -> None:
    c = Commitment(CommitmentConfig(blocked_memory=20.0))
    c.commit(NORTH)
    d = c.decide(5.0, (0.0, 0.0), SOUTH, blocked_at=(5.0, 4.0))
    assert d.adopt
    assert "blocked at 5.0,4.0" in d.why
    c.commit(SOUTH)
    assert c.remembered(24.9) == [(5.0, 4.0)]
    assert c.remembered(25.0) == []


def test_the_same_route_again_is_taken_and_no_flip() -> None:
    c = Commitment()
    c.commit(NORTH)
    later = route((4.0, 4.1), (6.0, 4.0), (10.0, 0.0))
    assert c.decide(1.0, (4.0, 4.1), later, None).adopt
    c.commit(later)
    assert c.flips == 0


def test_commit_counts_a_return_to_an_abandoned_route() -> None:
    c = Commitment()
    c.commit(NORTH)
    c.commit(SOUTH)
    c.commit(NORTH)
    assert c.flips == 1
    c.reset()
    assert c.route is None
    assert c.remembered(0.0) == []


def test_bad_config_is_one_line() -> None:
    with pytest.raises(ValueError, match=r"commitment\.hysteresis must be < 1"):
        CommitmentConfig(hysteresis=1.0)
    with pytest.raises(ValueError, match=r"commitment\.min_gain must be a number >= 0"):
        CommitmentConfig(min_gain=-1.0)
    with pytest.raises(ValueError, match=r"commitment\.stall_memory must be a number >= 0"):
        CommitmentConfig(stall_memory=float("nan"))
