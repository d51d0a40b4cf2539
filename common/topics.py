"""Every key expression on the bus, in one place, under the robot's namespace ``zennav/<robot>``.

Message types per key (common.messages): map MapMsg (also served for late joiners), pose
PoseStamped, cmd_vel Twist, scan Scan, obstacles TrackedObstacles, goal Goal, replan
ReplanRequest, path Path, keypoint KeyPoint, plan_result PlanResult, status/<service>
ServiceStatus. Liveliness tokens live at alive/<service>.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

NAMESPACE = "zennav"
NAME_PATTERN = r"[A-Za-z0-9_-]+"  # one key-expression chunk with no wildcard or special character


class TopicError(ValueError):
    """A robot or service name cannot be part of a key expression."""


def check_name(kind: str, name: str) -> str:
    """``name`` if it is a safe key-expression chunk ([A-Za-z0-9_-]+), else a TopicError."""
    if not isinstance(name, str) or re.fullmatch(NAME_PATTERN, name) is None:
        raise TopicError(f"{kind} name must match {NAME_PATTERN}, got {name!r}")
    return name


@dataclass(frozen=True)
class Topics:
    """The key expressions of one robot."""

    robot: str = "robot0"

    def __post_init__(self) -> None:
        check_name("robot", self.robot)

    @property
    def root(self) -> str:
        """``zennav/<robot>``: every key of this robot is below it."""
        return f"{NAMESPACE}/{self.robot}"

    @property
    def everything(self) -> str:
        """A key expression matching every key of this robot (for recorders and debugging)."""
        return f"{self.root}/**"

    @property
    def map(self) -> str:
        return f"{self.root}/map"

    @property
    def pose(self) -> str:
        return f"{self.root}/pose"

    @property
    def cmd_vel(self) -> str:
        return f"{self.root}/cmd_vel"

    @property
    def scan(self) -> str:
        return f"{self.root}/scan"

    @property
    def obstacles(self) -> str:
        return f"{self.root}/obstacles"

    @property
    def goal(self) -> str:
        return f"{self.root}/goal"

    @property
    def replan(self) -> str:
        return f"{self.root}/replan"

    @property
    def path(self) -> str:
        return f"{self.root}/path"

    @property
    def keypoint(self) -> str:
        return f"{self.root}/keypoint"

    @property
    def plan_result(self) -> str:
        return f"{self.root}/plan_result"

    @property
    def candidates(self) -> str:
        return f"{self.root}/candidates"

    @property
    def odom(self) -> str:
        """Twist: the robot's measured body velocity (the DWA starts its window from it)."""
        return f"{self.root}/odom"

    @property
    def sim_outcome(self) -> str:
        """KeyPoint: the world sim's verdict: paused, running, reached, timeout, collision:*."""
        return f"{self.root}/sim/outcome"

    @property
    def plan_map(self) -> str:
        """MapMsg: the grid the latest plan was made on (header paired with its Path)."""
        return f"{self.root}/plan_map"

    @property
    def clock(self) -> str:
        return f"{self.root}/clock"

    def status(self, service: str) -> str:
        """``zennav/<robot>/status/<service>``: that service's ServiceStatus."""
        return f"{self.root}/status/{check_name('service', service)}"

    @property
    def status_all(self) -> str:
        """A key expression matching every service's status."""
        return f"{self.root}/status/*"

    def alive(self, service: str) -> str:
        """``zennav/<robot>/alive/<service>``: that service's liveliness token."""
        return f"{self.alive_prefix}/{check_name('service', service)}"

    @property
    def alive_prefix(self) -> str:
        """The prefix of every liveliness token (``Bus.alive(prefix)`` lists them)."""
        return f"{self.root}/alive"

    def service_of(self, alive_key: str) -> str:
        """The service name in a liveliness key of this robot; TopicError for another key."""
        head = f"{self.alive_prefix}/"
        if not alive_key.startswith(head):
            raise TopicError(f"{alive_key!r} is not a liveliness key under {self.alive_prefix}")
        return check_name("service", alive_key[len(head) :])
