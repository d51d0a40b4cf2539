"""Moving AI grid benchmarks: ``.map`` files and their ``.map.scen`` scenario lists.

Format: https://movingai.com/benchmarks/formats.html (Sturtevant 2012). Parsing is strict:
anything the format does not define is an error, never a guess.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.grid import OccupancyGrid
from common.maps.errors import MapFormatError, show

PASSABLE = ".GS"
BLOCKED = "@OTW"  # W is water: passable only for swimmers, so blocked for a ground robot

# Byte -> 0 passable, 1 blocked, 2 not part of the format; checks a 512x512 map without a
# Python loop over cells.
_CELL_CODE = np.full(256, 2, dtype=np.uint8)
for _c in PASSABLE:
    _CELL_CODE[ord(_c)] = 0
for _c in BLOCKED:
    _CELL_CODE[ord(_c)] = 1

_UINT = re.compile(r"[0-9]+")
_UFLOAT = re.compile(r"[0-9]+(\.[0-9]*)?([eE][+-]?[0-9]+)?")

# Half a unit in the last decimal each scenario format writes optimal_length with.
_TOLERANCE = {"1": 0.0005, "1.0": 0.005}


def _read_lines(path: str | os.PathLike[str]) -> list[str]:
    """The file's lines without end-of-line whitespace (so CRLF is fine) and trailing blank lines.

    Decoded as Latin-1 so that any stray byte reaches the parser and is reported with its line
    instead of failing as a decode error without one.
    """
    try:
        data = Path(path).read_bytes()
    except OSError as e:
        raise MapFormatError(path, f"cannot read file: {e.strerror or e}") from e
    lines = [ln.rstrip(" \t\r") for ln in data.decode("latin-1").split("\n")]
    while lines and lines[-1] == "":
        lines.pop()
    return lines


def load_movingai_map(path: str | os.PathLike[str]) -> OccupancyGrid:
    """A Moving AI ``.map`` as a grid of 1 m cells with its origin at (0, 0)."""
    lines = _read_lines(path)

    def header(index: int, key: str, value_hint: str) -> str:
        expected = f"{key} {value_hint}"
        got = show(lines[index]) if index < len(lines) else "end of file"
        parts = lines[index].split() if index < len(lines) else []
        if len(parts) != 2 or parts[0] != key:
            raise MapFormatError(path, f"expected {expected!r}, got {got}", index + 1)
        return parts[1]

    def size(index: int, key: str) -> int:
        value = header(index, key, "N")
        if not _UINT.fullmatch(value) or int(value) < 1:
            raise MapFormatError(
                path, f"{key} must be a positive whole number of cells, got {value!r}", index + 1
            )
        return int(value)

    if header(0, "type", "octile") != "octile":
        raise MapFormatError(path, f"expected 'type octile', got {show(lines[0])}", 1)
    height = size(1, "height")
    width = size(2, "width")
    if len(lines) < 4 or lines[3] != "map":
        got = show(lines[3]) if len(lines) >= 4 else "end of file"
        raise MapFormatError(path, f"expected 'map', got {got}", 4)

    rows = lines[4:]
    for i in range(height):
        if i >= len(rows):
            raise MapFormatError(
                path, f"expected {height} map rows, the file ends after {i}", 4 + i + 1
            )
        if len(rows[i]) != width:
            raise MapFormatError(
                path, f"map row {i} has {len(rows[i])} cells, expected {width}", 4 + i + 1
            )
    if len(rows) > height:
        raise MapFormatError(
            path,
            f"unexpected line after the {height} map rows: {show(rows[height])}",
            4 + height + 1,
        )

    raw = np.frombuffer("".join(rows).encode("latin-1"), dtype=np.uint8).reshape(height, width)
    codes = _CELL_CODE[raw]
    bad = np.argwhere(codes == 2)
    if bad.size:
        y, x = (int(v) for v in bad[0])
        raise MapFormatError(
            path,
            f"column {x + 1}: unknown map character {chr(raw[y, x])!r} "
            f"(passable {PASSABLE!r}, blocked {BLOCKED!r})",
            4 + y + 1,
        )
    return OccupancyGrid(codes == 1, resolution=1.0, origin=(0.0, 0.0), source=os.fspath(path))


def scenario_tolerance(version: str) -> float:
    """How far a file's ``optimal_length`` may be from the true length: its rounding.

    ``version`` is the scenario file's header value, ``"1"`` or the legacy ``"1.0"``.
    """
    try:
        return _TOLERANCE[version]
    except KeyError:
        raise ValueError(f"unknown scenario format version {version!r}") from None


@dataclass(frozen=True)
class Scenario:
    """One start/goal query of a Moving AI scenario file."""

    bucket: int  # difficulty bucket: optimal_length // 4 in the generator
    map_name: str  # as written in the file; not necessarily a path that exists
    width: int  # [cells] of the map the query was made for
    height: int  # [cells]
    start: tuple[int, int]  # (x=column, y=row) cell
    goal: tuple[int, int]  # (x=column, y=row) cell
    optimal_length: float  # [cells] octile, sqrt(2) diagonals, no corner cutting; rounded
    version: str = "1"  # header of the file it came from; fixes the rounding

    @property
    def tolerance(self) -> float:
        """[cells] the rounding of ``optimal_length`` in this file's format."""
        return scenario_tolerance(self.version)


_FIELDS = (
    "bucket",
    "map",
    "width",
    "height",
    "start_x",
    "start_y",
    "goal_x",
    "goal_y",
    "optimal_length",
)


def _whole_field(path: str | os.PathLike[str], number: int, fields: list[str], k: int) -> int:
    if not _UINT.fullmatch(fields[k]):
        raise MapFormatError(
            path, f"{_FIELDS[k]} must be a non-negative whole number, got {fields[k]!r}", number
        )
    return int(fields[k])


def load_scenarios(path: str | os.PathLike[str]) -> list[Scenario]:
    """All queries of a ``.scen`` file, ``version 1`` (tab separated) or ``version 1.0``.

    The legacy ``version 1.0`` files separate fields by spaces; the map name then cannot hold
    one. Coordinates outside the declared width and height are errors.
    """
    lines = _read_lines(path)
    first = lines[0] if lines else ""
    parts = first.split()
    if len(parts) != 2 or parts[0] != "version" or parts[1] not in _TOLERANCE:
        got = show(first) if lines else "end of file"
        raise MapFormatError(path, f"expected 'version 1' or 'version 1.0', got {got}", 1)
    version = parts[1]

    scenarios: list[Scenario] = []
    for number, line in enumerate(lines[1:], start=2):
        fields = line.split("\t") if version == "1" else line.split()
        if len(fields) != len(_FIELDS):
            sep = "tab" if version == "1" else "space"
            raise MapFormatError(
                path,
                f"expected {len(_FIELDS)} {sep}-separated fields ({' '.join(_FIELDS)}), "
                f"got {len(fields)}: {show(line)}",
                number,
            )

        bucket, width, height, sx, sy, gx, gy = (
            _whole_field(path, number, fields, k) for k in (0, 2, 3, 4, 5, 6, 7)
        )
        if not fields[1]:
            raise MapFormatError(path, "map name is empty", number)
        if width < 1 or height < 1:
            raise MapFormatError(path, f"map size must be positive, got {width} x {height}", number)
        start, goal = (sx, sy), (gx, gy)
        for name, (x, y) in (("start", start), ("goal", goal)):
            if x >= width or y >= height:
                raise MapFormatError(
                    path, f"{name} ({x}, {y}) lies outside the {width} x {height} map", number
                )
        length_text = fields[8]
        if not _UFLOAT.fullmatch(length_text) or not math.isfinite(float(length_text)):
            raise MapFormatError(
                path,
                f"optimal_length must be a non-negative number, got {length_text!r}",
                number,
            )
        scenarios.append(
            Scenario(bucket, fields[1], width, height, start, goal, float(length_text), version)
        )
    return scenarios
