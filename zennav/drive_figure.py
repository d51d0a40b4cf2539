"""A PNG of one drive, drawn as the experiments draw theirs (zennav/lab/draw.py's Figure 6 panel):
the known map, the unknown obstacles, the global paths with their key points, the movers'
trails and the robot's path, from what a participant of the bus heard (:class:`DriveTrace`).
`zennav up --out DIR` writes DIR/drive.png with it."""

from __future__ import annotations

import threading
from dataclasses import dataclass, field
from pathlib import Path
from typing import TypeVar

import numpy as np

from common.geometry import polyline_distance
from common.messages import PathMsg, PoseStamped, TrackedObstacles
from sim.obstacles import rasterize_unknown
from sim.scenario import Scenario
from zennav.figure import RunPanel, draw_runs

T = TypeVar("T")
MAX_POINTS = 200_000  # per trace: hours at 20 Hz; beyond, the oldest half is thinned


@dataclass
class DriveTrace:
    """The robot's poses, the planned paths and the movers' positions, as heard (callbacks
    on bus threads; guarded by ``lock``)."""

    lock: threading.Lock = field(default_factory=threading.Lock)
    poses: list[tuple[float, float]] = field(default_factory=list)
    paths: list[np.ndarray] = field(default_factory=list)
    movers: dict[int, list[tuple[float, float]]] = field(default_factory=dict)
    radii: dict[int, float] = field(default_factory=dict)
    # the cross-track error: each pose's distance [m] to the newest path's key-point polyline
    track: list[float] = field(default_factory=list)
    current: np.ndarray | None = None

    def on_pose(self, msg: PoseStamped) -> None:
        with self.lock:
            _bounded(self.poses).append((msg.pose.x, msg.pose.y))
            if self.current is not None:
                here = np.array([[msg.pose.x, msg.pose.y]])
                _bounded(self.track).append(float(polyline_distance(here, self.current)[0]))

    def on_path(self, msg: PathMsg) -> None:
        with self.lock:
            kp = np.array(msg.key_points, dtype=np.float64).reshape(-1, 2)
            self.current = kp if kp.shape[0] else None
            if len(self.paths) < 1000:
                self.paths.append(kp)

    def cross_track(self) -> dict[str, float] | None:
        """The largest, 95th-percentile and mean distance [m] of the robot from the planned
        path (the key points joined by straight lines, as it steers through them); None
        before any pose on a path."""
        with self.lock:
            d = np.array(self.track)
        if d.size == 0:
            return None
        return {
            "max_m": round(float(d.max()), 3),
            "p95_m": round(float(np.percentile(d, 95)), 3),
            "mean_m": round(float(d.mean()), 3),
        }

    def on_obstacles(self, msg: TrackedObstacles) -> None:
        with self.lock:
            for o in msg.obstacles:
                _bounded(self.movers.setdefault(o.id, [])).append((o.x, o.y))
                self.radii[o.id] = o.radius


def _bounded(points: list[T]) -> list[T]:
    if len(points) >= MAX_POINTS:
        del points[: MAX_POINTS // 2 : 2]  # thin the older half
    return points


def draw_drive(
    out: Path,
    sc: Scenario,
    trace: DriveTrace,
    title: str,
    goal: tuple[float, float] | None = None,
) -> None:
    """The drive as one Figure 6 panel, into ``out``; ``goal`` [m] the one driven to (None:
    the scenario's)."""
    with trace.lock:
        traj = np.array(trace.poses, dtype=np.float64).reshape(-1, 2)
        paths = list(trace.paths)
        ids = sorted(trace.movers)
        trails = [np.array(trace.movers[i], dtype=np.float64).reshape(-1, 2) for i in ids]
        radii = [trace.radii[i] for i in ids]
    g = sc.grid
    panel = RunPanel(
        title=title,
        blocked=g.blocked,
        unknown=rasterize_unknown(g, sc.unknown),
        resolution=g.resolution,
        origin=g.origin,
        start=sc.start,
        goal=goal if goal is not None else sc.goal,
        trajectory=traj,
        global_paths=paths,
        trails=trails,
        radii=radii,
    )
    draw_runs(out, [panel])
