"""One set of sample messages for the codec, JSON-form and message tests: at least one of every
wire type, with awkward values (empty arrays, optional fields left out, non-ASCII text) and
every state of the enumerated fields. Built fresh by :func:`samples` (deterministic)."""

from __future__ import annotations

import math
from typing import TypeVar

import numpy as np

from common import messages as m

H = m.Header(stamp=1234.5, seq=42)

M = TypeVar("M", bound=m.Message)


def samples() -> list[m.Message]:
    rng = np.random.default_rng(1)
    return [
        H,
        m.Header(0.0, 0),
        m.Pose2D(1.5, -2.25, math.pi),
        m.TrackedObstacle(7, 1.0, 2.0, -0.5, 0.25, 0.3),
        m.PoseStamped(H, m.Pose2D(3.0, 4.0, -0.5)),
        m.Twist(H, 0.8, -1.2),
        m.MapMsg(H, 5, 3, 0.05, (-1.0, 2.5), bytes(rng.integers(0, 2, 15, dtype=np.uint8)), 4),
        m.MapMsg(H, 1, 1, 1.0, (0.0, 0.0), b"\x01"),
        m.PathMsg(H, rng.normal(size=(50, 2)), rng.normal(size=(4, 2)), 3, 9),
        m.PathMsg(H, np.zeros((0, 2)), np.zeros((0, 2))),
        *(m.KeyPoint(H, 2, 1.0, 2.0, 0.25, 12.5, s) for s in ("following", "blocked", "arrived")),
        m.Scan(H, -math.pi, 2 * math.pi / 360, 8.0, rng.uniform(0, 8, 360).astype(np.float32)),
        m.Scan(H, 0.0, 0.0, 1.0, np.zeros(0, dtype=np.float32)),
        m.TrackedObstacles(H, (m.TrackedObstacle(1, 0, 0, 0, 0, 0.2),) * 3),
        m.TrackedObstacles(H, ()),
        m.Goal(H, 10.0, -3.0),
        m.Goal(H, 10.0, -3.0, 1.25, 77),
        m.ReplanRequest(H, "obstacle on the path: ünïcödé ✓"),
        m.PlanResult(H, "ok", "", 17.3, 1234, 5.5, rng.normal(size=(6, 2)), 77),
        m.PlanResult(H, "no_path", "goal unreachable", 0.0, 99, 0.1, np.zeros((0, 2))),
        m.Candidates(
            H,
            rng.normal(size=(6, 30, 2)).astype(np.float32),
            rng.uniform(0, 1, 6).astype(np.float32),
            np.array([1, 0, 1, 1, 0, 1], dtype=np.uint8),
            3,
        ),
        m.Candidates(
            H, np.zeros((0, 0, 2), np.float32), np.zeros(0, np.float32), np.zeros(0, np.uint8), -1
        ),
        m.LocalPlannerStatus(H, "driving", "drives", 0, 0),
        m.LocalPlannerStatus(H, "recovering", "starts_recovery", 2, 5),
        m.ServiceStatus(H, "global_planner", 4242, "host-1", "ready", 3.5, 2),
        m.ServiceStatus(H, "local_planner", 1, "h", "ready", 0.5, 0, "stopped: pose stale"),
        m.ServiceStatus(H, "map_server", 7, "host", "starting", 1.0, 3, "waiting for: map"),
        m.GoalStatus(H, 77, 10.0, -3.0, None, "aborted", "no_path: walled in"),
        m.GoalStatus(H, 7, 1.0, -2.0, None, "accepted", ""),
        m.GoalStatus(H, 9, 3.0, 4.0, 1.25, "active", ""),
        m.GoalStatus(H, 9, 3.0, 4.0, None, "succeeded", ""),
        m.SimOutcome(H, "collision", "moving:1", 3.0, 4.0, 2.5, 0.75),
        m.SimOutcome(H, "collision", "static", 3.0, 4.0, 2.5, 0.75),
        m.SimOutcome(H, "paused", "", 1.5, 1.5, 24.0, 0.0),
        m.SimOutcome(H, "running", "", 5.0, 6.0, 17.5, 0.3),
        m.SimOutcome(H, "reached", "", 18.4, 18.5, 0.1, 1.0),
        m.SimOutcome(H, "timeout", "", 8.0, 9.0, 12.0, 0.5),
        m.VehicleStatus(
            H,
            "up",
            0.4,
            "tcp:127.0.0.1:5760",
            "GUIDED",
            1,
            3,
            12.6,
            87.0,
            120,
            1,
            4,
            0,
            0.5,
            -0.25,
            "",
            "mode MANUAL -> GUIDED",
        ),
        m.VehicleStatus(
            H,
            "down",
            None,
            "udpin:0.0.0.0:14550",
            "",
            0,
            -1,
            None,
            None,
            0,
            0,
            0,
            2,
            0.0,
            0.0,
            "no heartbeat from the vehicle",
        ),
    ]


def of_type(cls: type[M]) -> list[M]:
    """The samples of one wire type, in order."""
    return [s for s in samples() if type(s) is cls]  # type: ignore[misc]


def first(cls: type[M]) -> M:
    """The first sample of ``cls`` (the largest, where a type has several)."""
    return of_type(cls)[0]
