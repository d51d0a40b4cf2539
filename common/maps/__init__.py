"""Map files in, ``OccupancyGrid`` out: Moving AI, ROS map_server, ASCII, and generated maps."""

from __future__ import annotations

import os
from pathlib import Path

from common.grid import GridError, OccupancyGrid
from common.maps.ascii import AsciiMap, load_ascii_map, parse_ascii_grid, to_ascii
from common.maps.errors import MapFormatError
from common.maps.generate import GeneratedMap, generate_paper_map
from common.maps.movingai import Scenario, load_movingai_map, load_scenarios, scenario_tolerance
from common.maps.rosmap import load_ros_map, save_ros_map

__all__ = [
    "AsciiMap",
    "GeneratedMap",
    "MapFormatError",
    "Scenario",
    "generate_paper_map",
    "load_ascii_map",
    "load_map",
    "load_movingai_map",
    "load_ros_map",
    "load_scenarios",
    "parse_ascii_grid",
    "save_ros_map",
    "scenario_tolerance",
    "to_ascii",
]


def load_map(path: str | os.PathLike[str]) -> OccupancyGrid:
    """Load a map by its extension: ``.map`` Moving AI, ``.yaml``/``.yml`` ROS, ``.txt`` ASCII.

    ROS maps load with unknown cells blocked; call ``load_ros_map`` to choose otherwise.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".map", ".yaml", ".yml", ".txt"):
        kind = repr(p.suffix) if p.suffix else "(no extension)"
        raise MapFormatError(p, f"unsupported map format {kind}: use .map, .yaml, .yml or .txt")
    if not p.is_file():
        raise MapFormatError(p, "no such map file")
    try:
        if suffix == ".map":
            return load_movingai_map(p)
        if suffix == ".txt":
            return load_ascii_map(p).grid
        return load_ros_map(p)
    except GridError as exc:  # well-formed, but no grid can be placed so (a far corner at inf)
        raise MapFormatError(p, str(exc)) from None
