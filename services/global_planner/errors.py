"""Typed planning failures. A node turns each into a status code on the wire, as Nav2 does."""

from __future__ import annotations


class PlanningError(Exception):
    """Base of every planning failure; ``code`` is the stable status name."""

    code = "error"


class StartBlocked(PlanningError):
    """The start cell is blocked or off the map; ``why`` says which, without the cell."""

    code = "start_blocked"

    def __init__(self, message: str, why: str = "") -> None:
        super().__init__(message)
        self.why = why or message


class GoalBlocked(PlanningError):
    """The goal cell is blocked or off the map; ``why`` says which, without the cell."""

    code = "goal_blocked"

    def __init__(self, message: str, why: str = "") -> None:
        super().__init__(message)
        self.why = why or message


class NoPath(PlanningError):
    """Start and goal are free but not connected under the chosen diagonal rule."""

    code = "no_path"


class Cancelled(PlanningError):
    """The search was cancelled before it finished."""

    code = "cancelled"
