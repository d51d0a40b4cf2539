"""Plain ASCII grids, mainly so tests can draw a map inline.

``.`` is free, ``#`` or ``@`` blocked, ``S`` / ``G`` free cells marking start and goal (at most
one each). Lines starting with ``;`` are comments; blank lines before and after the grid are
ignored, but not inside it. Row 0 is the first grid line, as in the Moving AI format.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from common.grid import BoolGrid, OccupancyGrid
from common.maps.errors import MapFormatError

FREE = ".SG"
BLOCKED = "#@"


@dataclass(frozen=True)
class AsciiMap:
    """A parsed ASCII map and its optional markers."""

    grid: OccupancyGrid
    start: tuple[int, int] | None  # (x=column, y=row) of 'S', if drawn
    goal: tuple[int, int] | None  # (x=column, y=row) of 'G', if drawn


def parse_ascii_grid(
    text: str,
    *,
    source: str = "<string>",
    resolution: float = 1.0,  # [m/cell]
    origin: tuple[float, float] = (0.0, 0.0),  # [m] ENU position of the bottom-left corner
) -> AsciiMap:
    """Parse ``text``; errors name ``source`` and the 1-based line within ``text``."""
    rows: list[str] = []
    first_line = 0  # line number of rows[0]
    gap_line = 0  # first blank line after the grid started, if any
    for number, raw in enumerate(text.split("\n"), start=1):
        line = raw.rstrip(" \t\r")
        if line.lstrip().startswith(";"):
            continue
        if not line:
            if rows and not gap_line:
                gap_line = number
            continue
        if gap_line:
            raise MapFormatError(
                source, f"blank line inside the grid (it resumes on line {number})", gap_line
            )
        if not rows:
            first_line = number
        elif len(line) != len(rows[0]):
            raise MapFormatError(
                source,
                f"row has {len(line)} cells, expected {len(rows[0])} as on line {first_line}",
                number,
            )
        for column, char in enumerate(line, start=1):
            if char not in FREE and char not in BLOCKED:
                raise MapFormatError(
                    source,
                    f"column {column}: unknown map character {char!r} "
                    f"(free {FREE!r}, blocked {BLOCKED!r})",
                    number,
                )
        rows.append(line)
    if not rows:
        raise MapFormatError(source, "no grid rows")

    markers: dict[str, tuple[int, int]] = {}
    for y, row in enumerate(rows):
        for x, char in enumerate(row):
            if char in "SG":
                if char in markers:
                    px, py = markers[char]
                    raise MapFormatError(
                        source,
                        f"second {char!r} marker at column {x + 1} (first at column {px + 1}, "
                        f"line {first_line + py})",
                        first_line + y,
                    )
                markers[char] = (x, y)
    blocked = np.array([[c in BLOCKED for c in row] for row in rows], dtype=np.bool_)
    grid = OccupancyGrid(blocked, resolution=resolution, origin=origin, source=source)
    return AsciiMap(grid, markers.get("S"), markers.get("G"))


def load_ascii_map(path: str | os.PathLike[str]) -> AsciiMap:
    """An ASCII map file (see the module docstring)."""
    try:
        text = Path(path).read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as e:
        reason = e.strerror if isinstance(e, OSError) else str(e)
        raise MapFormatError(path, f"cannot read file: {reason or e}") from e
    return parse_ascii_grid(text, source=os.fspath(path))


def to_ascii(blocked: BoolGrid) -> list[str]:
    """Rows of ``.`` (free) and ``@`` (blocked), row 0 first: the Moving AI characters."""
    b = np.asarray(blocked, dtype=np.bool_)
    if b.ndim != 2:
        raise ValueError(f"expected a 2-D grid, got shape {b.shape}")
    return ["".join("@" if v else "." for v in row) for row in b.tolist()]
