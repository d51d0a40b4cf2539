"""Typed planning failures. A node turns each into a status code on the wire, as Nav2 does."""

from __future__ import annotations


class PlanningError(Exception):
    """Base of every planning failure; ``code`` is the stable status name."""

    code = "error"


class Blocked(PlanningError):
    """The start or the goal is blocked or off the map; ``why`` says which, without the
    place (so a caller can say it at the point it was asked for)."""

    def __init__(self, message: str, why: str = "") -> None:
        super().__init__(message)
        self.why = why or message


class StartBlocked(Blocked):
    """The start cell is blocked or off the map."""

    code = "start_blocked"


class GoalBlocked(Blocked):
    """The goal cell is blocked or off the map."""

    code = "goal_blocked"


class NoPath(PlanningError):
    """Start and goal are free but not connected under the chosen diagonal rule."""

    code = "no_path"


class Cancelled(PlanningError):
    """The search was cancelled before it finished."""

    code = "cancelled"
