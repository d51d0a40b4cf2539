"""ROS ``map_server`` maps: a YAML description plus a PGM/PNG image.

The pixel rules follow ROS 1 ``map_server`` (``image_loader.cpp``) so a map loads here as it
would on the robot: a pixel's value is the mean of its channels (alpha included in trinary
mode, excluded otherwise), ``negate`` flips it, then

* trinary / scale: ``p = (255 - value) / 255``; ``p > occupied_thresh`` is occupied,
  ``p < free_thresh`` free, anything between unknown. Scale mode's in-between costs have no
  meaning on a boolean grid, so they count as unknown too.
* raw: the value is the cell's occupancy percentage; ``value >= occupied_thresh * 100`` is
  occupied (as a costmap's lethal threshold reads it), below that free, and values above
  100 (255 is ``-1`` in the message) unknown.

Unknown cells are blocked unless the caller says otherwise. Keys map_server does not read are
ignored, as there. (ROS 2's nav2 map_server differs only in raw mode: it ignores ``negate``.)
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt
import yaml
from PIL import Image, UnidentifiedImageError

from common.grid import OccupancyGrid
from common.maps.errors import MapFormatError, show

MODES = ("trinary", "scale", "raw")
REQUIRED_KEYS = ("image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh")

# What map_saver writes, so exported maps read back the same in ROS.
SAVE_FREE = 254
SAVE_OCCUPIED = 0
SAVE_OCCUPIED_THRESH = 0.65
SAVE_FREE_THRESH = 0.196

# yaml-cpp reads a number from any scalar; PyYAML leaves e.g. ``5e-2`` (no dot) a string.
_NUMBER = re.compile(r"[-+]?([0-9]+(\.[0-9]*)?|\.[0-9]+)([eE][-+]?[0-9]+)?")


@dataclass(frozen=True)
class _Field:
    value: Any
    line: int  # 1-based line of the key


def _read_yaml(path: Path) -> dict[str, _Field]:
    try:
        text = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) else str(e)
        raise MapFormatError(path, f"cannot read file: {reason or e}") from e
    try:
        root = yaml.compose(text, Loader=yaml.SafeLoader)
        values = yaml.safe_load(text)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        line = None if mark is None else mark.line + 1
        problem = getattr(e, "problem", None) or "invalid YAML"
        raise MapFormatError(path, f"invalid YAML: {problem}", line) from e
    if not isinstance(root, yaml.MappingNode) or not isinstance(values, dict):
        line = None if root is None else root.start_mark.line + 1
        raise MapFormatError(path, "expected a mapping of map_server keys", line)

    fields: dict[str, _Field] = {}
    for key_node, _ in root.value:
        if not isinstance(key_node, yaml.ScalarNode):
            continue  # not a map_server key; unknown keys are ignored as map_server does
        key = str(key_node.value)
        line = key_node.start_mark.line + 1
        if key in fields:
            raise MapFormatError(
                path, f"duplicate key {key!r} (first on line {fields[key].line})", line
            )
        fields[key] = _Field(values.get(key), line)
    return fields


def _as_number(path: Path, key: str, line: int, v: Any) -> float:
    if isinstance(v, str) and _NUMBER.fullmatch(v.strip()):
        v = float(v)
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        raise MapFormatError(path, f"{key} must be a finite number, got {show(str(v))}", line)
    return float(v)


def _number(path: Path, fields: dict[str, _Field], key: str) -> float:
    return _as_number(path, key, fields[key].line, fields[key].value)


def _threshold(path: Path, fields: dict[str, _Field], key: str) -> float:
    v = _number(path, fields, key)
    if not 0.0 <= v <= 1.0:
        raise MapFormatError(path, f"{key} must lie in [0, 1], got {v}", fields[key].line)
    return v


def _pixel_values(image: Image.Image, mode: str) -> npt.NDArray[np.float64]:
    """map_server's per-pixel channel mean [0..255]; raises ValueError for modes it cannot read."""
    if image.mode in ("1", "L"):
        return np.asarray(image.convert("L"), dtype=np.float64)
    has_alpha = image.mode in ("LA", "PA", "RGBA", "La", "RGBa") or (
        image.mode == "P" and "transparency" in image.info
    )
    if image.mode not in ("LA", "PA", "RGBA", "La", "RGBa", "P", "RGB"):
        raise ValueError(f"unsupported image mode {image.mode!r} (use 8-bit grey or RGB)")
    # SDL, which map_server loads with, expands grey+alpha to RGBA; palettes resolve to colours.
    rgb = np.asarray(image.convert("RGBA" if has_alpha else "RGB"), dtype=np.float64)
    if has_alpha and mode != "trinary":
        rgb = rgb[:, :, :3]  # map_server averages alpha in only in trinary mode
    mean: npt.NDArray[np.float64] = rgb.mean(axis=2)
    return mean


def load_ros_map(
    yaml_path: str | os.PathLike[str], *, unknown_is_blocked: bool = True
) -> OccupancyGrid:
    """A map_server map as an axis-aligned grid; ``origin`` becomes the grid's origin."""
    path = Path(yaml_path)
    fields = _read_yaml(path)
    for key in REQUIRED_KEYS:
        if key not in fields:
            raise MapFormatError(path, f"missing key {key!r}")

    image_field = fields["image"]
    if not isinstance(image_field.value, str) or not image_field.value:
        raise MapFormatError(
            path, f"image must be a file name, got {show(str(image_field.value))}", image_field.line
        )
    image_path = Path(image_field.value)
    if not image_path.is_absolute():
        image_path = path.parent / image_path

    resolution = _number(path, fields, "resolution")
    if resolution <= 0:
        line = fields["resolution"].line
        raise MapFormatError(path, f"resolution must be positive [m/cell], got {resolution}", line)

    origin_field = fields["origin"]
    if not isinstance(origin_field.value, list) or len(origin_field.value) != 3:
        got = show(str(origin_field.value))
        raise MapFormatError(path, f"origin must be [x, y, yaw], got {got}", origin_field.line)
    ox, oy, yaw = (_as_number(path, "origin", origin_field.line, v) for v in origin_field.value)
    if yaw != 0.0:
        raise MapFormatError(
            path, f"rotated maps are unsupported (origin yaw {yaw} rad, need 0)", origin_field.line
        )

    negate_field = fields["negate"]
    if negate_field.value not in (0, 1) or isinstance(negate_field.value, float):
        raise MapFormatError(
            path, f"negate must be 0 or 1, got {show(str(negate_field.value))}", negate_field.line
        )
    negate = bool(negate_field.value)

    occupied_thresh = _threshold(path, fields, "occupied_thresh")
    free_thresh = _threshold(path, fields, "free_thresh")
    if free_thresh > occupied_thresh:
        raise MapFormatError(
            path,
            f"free_thresh {free_thresh} exceeds occupied_thresh {occupied_thresh}",
            fields["free_thresh"].line,
        )

    mode = "trinary"
    if "mode" in fields:
        mode_field = fields["mode"]
        if mode_field.value not in MODES:
            raise MapFormatError(
                path,
                f"mode must be one of {', '.join(MODES)}, got {show(str(mode_field.value))}",
                mode_field.line,
            )
        mode = str(mode_field.value)

    if not image_path.is_file():
        raise MapFormatError(path, f"image file {str(image_path)!r} not found", image_field.line)
    try:
        with Image.open(image_path) as image:
            image.load()
            value = _pixel_values(image, mode)
    except (OSError, UnidentifiedImageError, ValueError) as e:
        reason = " ".join(str(e).split())  # keep the message on one line
        raise MapFormatError(
            path, f"cannot read image {str(image_path)!r}: {reason}", image_field.line
        ) from e
    if negate:
        value = 255.0 - value

    if mode == "raw":
        percent = np.floor(value)  # map_server stores the mean in an unsigned char
        occupied = (percent / 100.0 >= occupied_thresh) & (percent <= 100)
        unknown = percent > 100
    else:
        p = (255.0 - value) / 255.0
        occupied = p > occupied_thresh
        unknown = ~occupied & ~(p < free_thresh)
    blocked = occupied | unknown if unknown_is_blocked else occupied
    # Image row 0 is the map's top row, as it is the grid's: no flip.
    return OccupancyGrid(blocked, resolution=resolution, origin=(ox, oy), source=str(path))


def save_ros_map(grid: OccupancyGrid, yaml_path: str | os.PathLike[str]) -> Path:
    """Write ``grid`` as a trinary map_server map: ``<stem>.pgm`` beside the YAML.

    Returns the image's path. Free cells are 254 and occupied 0, as map_saver writes them.
    """
    path = Path(yaml_path)
    image_path = path.with_suffix(".pgm")
    pixels = np.where(grid.blocked, SAVE_OCCUPIED, SAVE_FREE).astype(np.uint8)
    Image.fromarray(pixels).save(image_path, format="PPM")  # uint8 2-D is mode L: binary P5
    doc = {
        "image": image_path.name,
        "mode": "trinary",
        "resolution": float(grid.resolution),
        "origin": [float(grid.origin[0]), float(grid.origin[1]), 0.0],
        "negate": 0,
        "occupied_thresh": SAVE_OCCUPIED_THRESH,
        "free_thresh": SAVE_FREE_THRESH,
    }
    path.write_text(yaml.safe_dump(doc, sort_keys=False, default_flow_style=None), encoding="utf-8")
    return image_path
