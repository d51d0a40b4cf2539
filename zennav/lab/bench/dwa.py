"""`zennav bench dwa`: the time of one local-planner step in a cluttered scene.

The scene: a 14 m x 14 m map of 0.1 m cells with random boxes, the robot near the middle
driving at half speed, moving obstacles around it and the scan's points of the boxes stamped
into the clearance field each step, as the running stack does. One step is
LocalPlanner.step: the clearance window, the rollouts of every (v, w) sample and the scoring.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from typing import Any

import numpy as np

from common.clearance import known_map_field
from common.grid import OccupancyGrid
from common.kinematics import RobotParams, RobotState
from common.messages import TrackedObstacle
from common.scan import beam_ends
from services.local_planner.config import DwaConfig, Evaluation
from services.local_planner.controller import LocalPlanner
from sim.sensors import RangeScanner
from zennav.stats import percentile


def scene(seed: int = 0) -> tuple[OccupancyGrid, list[TrackedObstacle]]:
    rng = np.random.default_rng(seed)
    n = 140  # cells of 0.1 m
    blocked = np.zeros((n, n), dtype=np.bool_)
    for _ in range(110):
        w, h = rng.integers(2, 9, size=2)
        x, y = rng.integers(0, n - 9, size=2)
        blocked[y : y + h, x : x + w] = True
    blocked[60:80, 60:80] = False  # room for the robot
    grid = OccupancyGrid(blocked, resolution=0.1)
    movers = []
    for k in range(6):
        a = 2 * math.pi * k / 6
        movers.append(
            TrackedObstacle(
                k,
                7 + 2.5 * math.cos(a),
                7 + 2.5 * math.sin(a),
                -0.3 * math.cos(a),
                -0.3 * math.sin(a),
                0.3,
            )
        )
    return grid, movers


def add_parser(sub: Any) -> None:
    p = sub.add_parser("dwa", help="local planner step time in a cluttered scene")
    p.add_argument("--steps", type=int, default=500, help="timed steps")
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    grid, movers = scene()
    robot = RobotParams()
    cfg = DwaConfig()
    planner = LocalPlanner(robot, known_map_field(grid), Evaluation.IMPROVED, cfg)
    scanner = RangeScanner()
    reach = robot.max_speed * cfg.horizon + cfg.reach + robot.radius
    cx, cy = 7.0, 7.0
    ys, xs = np.nonzero(grid.blocked)
    wx = grid.origin[0] + (xs + 0.5) * grid.resolution
    wy = grid.origin[1] + (grid.height - 1 - ys + 0.5) * grid.resolution
    within = int(np.count_nonzero(np.hypot(wx - cx, wy - cy) <= reach))
    times = []
    samples = 0
    for i in range(args.steps + 20):
        a = 0.01 * i
        state = RobotState(
            cx + 0.3 * math.cos(a), cy + 0.3 * math.sin(a), a + math.pi / 2, 0.5, 0.2
        )
        ranges = scanner.scan(grid, (state.x, state.y), state.yaw)
        ends, hit = beam_ends(
            state.x,
            state.y,
            state.yaw,
            scanner.angle_min,
            scanner.angle_increment,
            ranges,
            scanner.max_range,
        )
        pts = ends[hit]
        target = (state.x + 3 * math.cos(state.yaw), state.y + 3 * math.sin(state.yaw))
        t0 = time.perf_counter()
        cmd = planner.step(0.1 * i, state, target, pts, movers)
        dt = (time.perf_counter() - t0) * 1e3
        if i >= 20:  # the first steps load the compiled kernels
            times.append(dt)
        if cmd.dwa is not None:
            samples = len(cmd.dwa.candidates)
    times.sort()
    doc: dict[str, Any] = {
        "samples": samples,
        "horizon_s": cfg.horizon,
        "dt_s": cfg.dt,
        "static_obstacle_cells": within,
        "dynamic_obstacles": len(movers),
        "steps": len(times),
        "step_ms": {
            "median": round(statistics.median(times), 4),
            "p99": round(percentile(times, 0.99), 4),
        },
    }
    if args.json:
        json.dump(doc, sys.stdout)
        sys.stdout.write("\n")
    else:
        print(
            f"{samples} (v, w) samples, {cfg.horizon} s horizon at {cfg.dt} s, {within} blocked "
            f"cells within {reach:.2f} m, {len(movers)} moving obstacles: one step median "
            f"{doc['step_ms']['median']:.3f} ms, p99 {doc['step_ms']['p99']:.3f} ms "
            f"over {len(times)} steps"
        )
    return 0
