"""`zennav experiment vehicle`'s analysis, on a response made by hand: exact figures."""

from __future__ import annotations

import math

import pytest

from zennav.lab.experiments.vehicle import Sample, analyse


def first_order(
    t: float, start: float, dead: float, tau: float, before: float, after: float
) -> float:
    """A step at ``start`` answered after ``dead`` with time constant ``tau``."""
    if t < start + dead:
        return before
    return after + (before - after) * math.exp(-(t - start - dead) / tau)


def test_steady_state_radius_dead_time_rise_and_overshoot() -> None:
    plan = (("rest", 2.0, 0.0, 0.0), ("speed", 4.0, 1.0, 0.0), ("turn", 4.0, 1.0, 0.5))
    samples = []
    for i in range(1000):  # 100 Hz for 10 s
        t = i / 100
        v = first_order(t, 2.0, 0.3, 0.5, 0.0, 1.0)
        w = first_order(t, 6.0, 0.2, 0.25, 0.0, 0.5)
        samples.append(Sample(t, 0.0, 0.0, 0.0, v, w, 0.0, 0.0))
    rest, speed, turn = analyse(samples, plan)
    assert (rest.v, rest.w, rest.changed, rest.radius) == (0.0, 0.0, "", None)
    assert speed.changed == "v"
    settled = [s.v for s in samples if 4.5 <= s.t < 6.0]  # the step's last SETTLE s
    assert speed.v == round(sum(settled) / len(settled), 3)
    assert speed.dead_time == pytest.approx(0.3 + 0.5 * math.log(1 / 0.9), abs=0.011)
    assert speed.rise_time == pytest.approx(0.3 + 0.5, abs=0.011)  # 63% at dead + tau
    # no overshoot but the tail still rising past the settled mean
    peak = max(s.v for s in samples if 2.0 <= s.t < 6.0)
    assert speed.overshoot == round((peak - speed.v) / speed.v * 100, 1) == 0.3
    assert turn.changed == "w"
    assert turn.w == pytest.approx(0.5, abs=1e-3)
    assert turn.radius == pytest.approx(2.0, abs=0.01)
    assert turn.rise_time == pytest.approx(0.2 + 0.25, abs=0.011)


def test_an_overshoot_is_measured_past_the_steady_state() -> None:
    plan = (("rest", 1.0, 0.0, 0.0), ("speed", 5.0, 1.0, 0.0))
    samples = []
    for i in range(600):
        t = i / 100
        v = 0.0 if t < 1.0 else 1.0 + 0.3 * math.exp(-(t - 1.0)) * math.sin(3 * (t - 1.0)) * 2
        samples.append(Sample(t, 0.0, 0.0, 0.0, v, 0.0, 0.0, 0.0))
    _, speed = analyse(samples, plan)
    peak = max(s.v for s in samples)
    assert speed.overshoot == pytest.approx((peak - speed.v) / speed.v * 100, abs=0.2)
    assert speed.overshoot > 20.0
