"""Typed planning failures. A node turns each into a status on the wire, as Nav2 does: the
error's ``status`` is the PlanResult's, one PlanStatus member per failure."""

from __future__ import annotations

from typing import ClassVar

from common.messages import PlanStatus


class PlanningError(Exception):
    """Base of every planning failure; ``status`` is what a PlanResult reports for it."""

    status: ClassVar[PlanStatus] = PlanStatus.ERROR


class Blocked(PlanningError):
    """The start or the goal is blocked or off the map; ``why`` says which, without the
    place (so a caller can say it at the point it was asked for)."""

    def __init__(self, message: str, why: str = "") -> None:
        super().__init__(message)
        self.why = why or message


class StartBlocked(Blocked):
    """The start cell is blocked or off the map."""

    status = PlanStatus.START_BLOCKED


class GoalBlocked(Blocked):
    """The goal cell is blocked or off the map."""

    status = PlanStatus.GOAL_BLOCKED


class NoPath(PlanningError):
    """Start and goal are free but not connected under the chosen diagonal rule."""

    status = PlanStatus.NO_PATH


class Cancelled(PlanningError):
    """The search was cancelled before it finished."""

    status = PlanStatus.CANCELLED
