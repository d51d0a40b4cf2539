"""maps/rooms.yaml, the README's example map, is what the project's own generator makes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.maps import load_map
from common.maps.indoor import generate_indoor_map

ROOT = Path(__file__).resolve().parents[1]


def test_the_shipped_rooms_map_is_the_generators_and_plans() -> None:
    shipped = load_map(ROOT / "maps" / "rooms.yaml")
    made = generate_indoor_map("rooms", 7, 0.25)
    assert shipped.resolution == 0.25
    assert np.array_equal(shipped.blocked, made.grid.blocked)
    assert (made.start, made.goal) == ((29, 204), (182, 27))  # the README's example
