"""The shipped maps are what they say: maps/rooms.yaml, the README's example map, is what the
project's own generator makes; maps/paper_fusion.yaml, the map the demo's map_server serves,
is the paper scenario's known map as sim writes it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from common.maps import load_map
from common.maps.indoor import generate_indoor_map
from sim.scenario import load_scenario, save_known_map

ROOT = Path(__file__).resolve().parents[1]


def test_the_shipped_rooms_map_is_the_generators_and_plans() -> None:
    shipped = load_map(ROOT / "maps" / "rooms.yaml")
    made = generate_indoor_map("rooms", 7, 0.25)
    assert shipped.resolution == 0.25
    assert np.array_equal(shipped.blocked, made.grid.blocked)
    assert (made.start, made.goal) == ((29, 204), (182, 27))  # the README's example


def test_the_shipped_paper_map_is_the_paper_scenarios_known_map(tmp_path: Path) -> None:
    shipped = ROOT / "maps" / "paper_fusion.yaml"
    sc = load_scenario(ROOT / "zennav" / "scenarios" / "paper_fusion.yaml")
    grid = load_map(shipped)
    assert (grid.resolution, grid.origin) == (sc.grid.resolution, sc.grid.origin) == (1.0, (0, 0))
    assert np.array_equal(grid.blocked, sc.grid.blocked)
    image = save_known_map(sc, tmp_path / "paper_fusion.yaml")
    assert image.read_bytes() == (ROOT / "maps" / "paper_fusion.pgm").read_bytes()
    written = (tmp_path / "paper_fusion.yaml").read_text()
    assert shipped.read_text().endswith(written)  # the shipped file adds a comment only


def test_every_shipped_config_serves_the_known_map_of_the_scenario_it_simulates() -> None:
    from common.stack import load_stack

    for path in sorted((ROOT / "configs").glob("*.yaml")):
        loaded = load_stack(path)
        served = load_map(loaded.resolve(loaded.sections["map_server"]["map"]))
        sim = load_scenario(loaded.resolve(loaded.sections["world_sim"]["scenario"]))
        assert np.array_equal(served.blocked, sim.grid.blocked), path
