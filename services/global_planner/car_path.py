"""A path a car can drive: the improved A*'s key points joined by arcs it can turn.

The key points are a polyline with corners; a car (Ackermann steering, radius >= r_min)
cannot turn on a corner. This pass is a Dubins pass restricted to what the key points leave
room for, checked against the clearance:

* at the start, when the car does not face the first key point, a Dubins CS path (turn at
  the arc's radius, then straight) from its pose to that key point, on the side that is
  shorter and clear;
* at each interior key point, a fillet: the circular arc tangent to both segments. Its radius
  is the largest tried (from ``preferred_scale`` x r_min down to r_min) whose tangent points
  fit inside the segments (greedy along the route: a corner takes what the one before left
  of the leg in, and half of the leg out, all of the last one) and whose swept disc keeps
  the robot's radius + ``clearance_margin`` [m] from every obstacle of the field;
* the goal keeps no heading: the car arrives along the last segment.

Why fillets over the key points rather than a Hybrid-A* search: the paper's key points are
the plan, and the fillet is the shortest curvature-bounded path that keeps their headings
along the segments between them (the CSC Dubins word with the straight parts on the
segments), so the car's route stays the improved A*'s route wherever a car can drive it. A
corner no arc >= r_min fits (too short a segment, or an obstacle inside the bend) stays a
corner, and is counted, so the node can say so; the local planner then takes it as well as
the car can.

The route's key points, for the key-point manager to walk, are the tangent points and points
along each arc no more than ``max_arc_step`` apart, so the local planner's target runs round
the bend instead of sitting on its corner.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from common.kinematics import wrap_angle

FloatArray = npt.NDArray[np.float64]
Point = tuple[float, float]
# [m] the field's clearance at each of (n, 2) world points [m]
Clearance = Callable[[FloatArray], FloatArray]


@dataclass(frozen=True)
class CarPathConfig:
    """These defaults are the only defaults."""

    # A lagging car cannot hold its tightest turn from the first metre of a bend, so it gets
    # arcs wider than that where they fit, and its tightest only where nothing wider does.
    preferred_scale: float = 1.5  # [-] arcs of up to this many times min_turn_radius
    radius_steps: int = 4  # [-] radii tried from the preferred one down to min_turn_radius
    clearance_margin: float = 0.05  # [m] kept by the arcs beyond the robot's radius
    max_arc_step: float = math.pi / 4.0  # [rad] between the route's key points along an arc
    start_tolerance: float = 0.2  # [rad] a start heading this near the first leg needs no arc
    spacing: float = 0.1  # [m] between the sampled poses of the route

    def __post_init__(self) -> None:
        if not (self.preferred_scale >= 1.0 and self.radius_steps >= 1):
            raise ValueError("preferred_scale must be >= 1 and radius_steps >= 1")
        for name in ("max_arc_step", "spacing"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name} must be > 0, got {getattr(self, name)!r}")
        if not (self.clearance_margin >= 0 and self.start_tolerance >= 0):
            raise ValueError("clearance_margin and start_tolerance must be >= 0")


@dataclass(frozen=True)
class Arc:
    """A circular arc: centre, radius, start angle (of the radius vector) and signed sweep."""

    cx: float  # [m]
    cy: float  # [m]
    radius: float  # [m]
    start: float  # [rad] angle of (start point - centre), ENU
    sweep: float  # [rad] > 0 counter-clockwise (a left turn), < 0 clockwise

    def points(self, step: float) -> FloatArray:
        """(n, 2) points along the arc, ends included, at most ``step`` [m] apart."""
        n = max(1, math.ceil(abs(self.sweep) * self.radius / step))
        a = self.start + self.sweep * np.linspace(0.0, 1.0, n + 1)
        return np.column_stack(
            (self.cx + self.radius * np.cos(a), self.cy + self.radius * np.sin(a))
        )

    def at(self, f: float) -> Point:
        """[m] the point a share ``f`` (0..1) along the arc."""
        a = self.start + self.sweep * f
        return (self.cx + self.radius * math.cos(a), self.cy + self.radius * math.sin(a))

    @property
    def length(self) -> float:
        return abs(self.sweep) * self.radius


@dataclass(frozen=True)
class CarPath:
    key_points: FloatArray  # (k, 2) [m] the route's waypoints: tangent points and arc points
    poses: FloatArray  # (n, 2) [m] the route sampled every CarPathConfig.spacing
    arcs: tuple[Arc, ...]  # the turns, in order
    corners: tuple[Point, ...]  # [m] key points no arc >= r_min fits: kept as corners
    length: float  # [m]


def _heading(a: Point, b: Point) -> float:
    return math.atan2(b[1] - a[1], b[0] - a[0])


def _line(a: Point, b: Point, step: float) -> FloatArray:
    n = max(1, math.ceil(math.dist(a, b) / step))
    f = np.linspace(0.0, 1.0, n + 1)[:, None]
    start, end = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    return np.asarray(start + f * (end - start), dtype=np.float64)


def fillet(
    prev: Point, corner: Point, nxt: Point, radius: float, room_in: float, room_out: float
) -> Arc | None:
    """The arc of ``radius`` [m] tangent to prev-corner and corner-nxt, or None when its
    tangent points lie more than ``room_in`` / ``room_out`` [m] from the corner (or the legs
    are straight on)."""
    h_in, h_out = _heading(prev, corner), _heading(corner, nxt)
    turn = wrap_angle(h_out - h_in)
    if abs(turn) < 1e-6 or abs(turn) > math.pi - 1e-6:
        return None
    t = radius * math.tan(abs(turn) / 2.0)
    if t > room_in + 1e-9 or t > room_out + 1e-9:
        return None
    side = 1.0 if turn > 0 else -1.0  # left turn: the centre is to the left of the legs
    tx, ty = corner[0] - t * math.cos(h_in), corner[1] - t * math.sin(h_in)
    cx = tx - side * radius * math.sin(h_in)
    cy = ty + side * radius * math.cos(h_in)
    return Arc(cx, cy, radius, math.atan2(ty - cy, tx - cx), turn)


def turn_to(pose: Point, yaw: float, target: Point, radius: float, side: float) -> Arc | None:
    """The arc of a Dubins CS path from ``pose`` heading ``yaw`` [rad] turning to ``side``
    (+1 left) until it faces ``target``, or None when the target lies inside its circle."""
    cx = pose[0] - side * radius * math.sin(yaw)
    cy = pose[1] + side * radius * math.cos(yaw)
    d = math.dist((cx, cy), target)
    if d <= radius + 1e-9:
        return None
    # The tangent point T on the circle whose direction of travel points at the target.
    phi = math.atan2(target[1] - cy, target[0] - cx) - side * math.acos(radius / d)
    start = math.atan2(pose[1] - cy, pose[0] - cx)
    sweep = (side * (phi - start)) % (2.0 * math.pi)
    return Arc(cx, cy, radius, start, side * sweep)


def _clear(points: FloatArray, clearance: Clearance, need: float) -> bool:
    return bool((clearance(points) >= need).all())


@dataclass(frozen=True)
class Leg:
    """A straight part of the route."""

    a: Point  # [m]
    b: Point  # [m]


Piece = Arc | Leg


def car_path(
    key_points: Sequence[Point],
    start_yaw: float,
    min_turn_radius: float,
    robot_radius: float,
    clearance: Clearance,
    check_step: float,
    cfg: CarPathConfig | None = None,
) -> CarPath:
    """The car's route along ``key_points`` [m] (start first) from heading ``start_yaw``
    [rad]; ``clearance`` gives the obstacle distance [m] at points, ``check_step`` [m] is how
    finely arcs are checked (half the field's cell)."""
    cfg = cfg or CarPathConfig()
    pts = [(float(x), float(y)) for x, y in key_points]
    need = robot_radius + cfg.clearance_margin
    top = min_turn_radius * cfg.preferred_scale
    steps = max(cfg.radius_steps - 1, 1)
    radii = [top - (top - min_turn_radius) * i / steps for i in range(cfg.radius_steps)]

    pieces: list[Piece] = []
    corners: list[Point] = []
    cursor = pts[0]
    turn = wrap_angle(_heading(pts[0], pts[1]) - start_yaw) if len(pts) >= 2 else 0.0
    if abs(turn) > cfg.start_tolerance:
        start_arc = _start_turn(
            pts[0], start_yaw, pts[1], radii, clearance, need, cfg.clearance_margin, check_step
        )
        if start_arc is not None:
            pieces.append(start_arc)
            cursor = start_arc.at(1.0)
    for i in range(1, len(pts) - 1):
        corner, nxt = pts[i], pts[i + 1]
        # Greedy along the route: a corner may take what its predecessor left of the leg in,
        # and half of the leg out (all of it when that leg ends at the goal), so the next
        # corner keeps at least half.
        room_in = math.dist(cursor, corner)
        room_out = math.dist(corner, nxt) * (1.0 if i == len(pts) - 2 else 0.5)
        chosen = None
        for radius in radii:
            arc = fillet(cursor, corner, nxt, radius, room_in, room_out)
            if arc is not None and _clear(arc.points(check_step), clearance, need):
                chosen = arc
                break
        if chosen is None:
            if abs(wrap_angle(_heading(corner, nxt) - _heading(cursor, corner))) > 1e-6:
                corners.append(corner)
            pieces.append(Leg(cursor, corner))
            cursor = corner
            continue
        pieces.append(Leg(cursor, chosen.at(0.0)))
        pieces.append(chosen)
        cursor = chosen.at(1.0)
    pieces.append(Leg(cursor, pts[-1]))
    return _assemble(pts[0], pieces, tuple(corners), cfg)


def _start_turn(
    pose: Point,
    yaw: float,
    target: Point,
    radii: list[float],
    clearance: Clearance,
    need: float,
    margin: float,
    check_step: float,
) -> Arc | None:
    """The widest radius whose shorter clear side turns the car to face ``target``."""
    for radius in radii:
        best: tuple[float, Arc] | None = None
        for side in (1.0, -1.0):
            arc = turn_to(pose, yaw, target, radius, side)
            if arc is None or not _clear(arc.points(check_step), clearance, need):
                continue
            # The leg on to the target is new too (the A*'s legs are clear already).
            if not _clear(_line(arc.at(1.0), target, check_step), clearance, need - margin):
                continue
            total = arc.length + math.dist(arc.at(1.0), target)
            if best is None or total < best[0]:
                best = (total, arc)
        if best is not None:
            return best[1]
    return None


def _assemble(
    start: Point, pieces: list[Piece], corners: tuple[Point, ...], cfg: CarPathConfig
) -> CarPath:
    key: list[Point] = [start]
    poses: list[FloatArray] = [np.array([start], dtype=np.float64)]
    length = 0.0
    for piece in pieces:
        if isinstance(piece, Arc):
            n = max(1, math.ceil(abs(piece.sweep) / cfg.max_arc_step))
            key.extend(piece.at(j / n) for j in range(1, n + 1))
            poses.append(piece.points(cfg.spacing)[1:])
            length += piece.length
        else:
            if math.dist(piece.a, piece.b) > 1e-6:
                key.append(piece.b)
                poses.append(_line(piece.a, piece.b, cfg.spacing)[1:])
                length += math.dist(piece.a, piece.b)
    arcs = tuple(p for p in pieces if isinstance(p, Arc))
    return CarPath(np.array(key, dtype=np.float64), np.concatenate(poses), arcs, corners, length)
