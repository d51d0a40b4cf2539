from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.maps import (
    MapFormatError,
    Scenario,
    load_movingai_map,
    load_scenarios,
    scenario_tolerance,
)

HEADER = "type octile\nheight 3\nwidth 4\nmap\n"
ROWS = ".GS@\nOTW.\n....\n"
EXPECTED = np.array(
    [[False, False, False, True], [True, True, True, False], [False, False, False, False]]
)


def write(tmp_path: Path, text: str, name: str = "m.map") -> Path:
    path = tmp_path / name
    path.write_bytes(text.encode("latin-1"))
    return path


def test_loads_every_cell_kind(tmp_path: Path) -> None:
    path = write(tmp_path, HEADER + ROWS)
    grid = load_movingai_map(path)
    np.testing.assert_array_equal(grid.blocked, EXPECTED)
    assert (grid.width, grid.height) == (4, 3)
    assert grid.resolution == 1.0
    assert grid.origin == (0.0, 0.0)
    assert grid.source == str(path)


@pytest.mark.parametrize(
    "text",
    [
        (HEADER + ROWS).replace("\n", "\r\n"),
        HEADER + ROWS.rstrip("\n"),  # no newline at the end
        HEADER + ROWS + "\n",  # a trailing empty line
        HEADER.replace("\n", " \n") + ROWS.replace("\n", "\t \n"),  # trailing whitespace
    ],
    ids=["crlf", "no-final-newline", "trailing-empty-line", "trailing-whitespace"],
)
def test_tolerated_line_ends(tmp_path: Path, text: str) -> None:
    np.testing.assert_array_equal(load_movingai_map(write(tmp_path, text)).blocked, EXPECTED)


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        ("", 1, "expected 'type octile', got end of file"),
        ("\n" + HEADER + ROWS, 1, "expected 'type octile', got ''"),
        ("type tile\n", 1, "expected 'type octile', got 'type tile'"),
        ("type octile\n", 2, "expected 'height N', got end of file"),
        ("type octile\nheigth 12\n", 2, "expected 'height N', got 'heigth 12'"),
        ("type octile\nheight 0\n", 2, "height must be a positive whole number of cells, got '0'"),
        (
            "type octile\nheight 3\nwidth x\n",
            3,
            "width must be a positive whole number of cells, got 'x'",
        ),
        ("type octile\nwidth 4\nheight 3\n", 2, "expected 'height N', got 'width 4'"),
        ("type octile\nheight 3\nwidth 4\nmaps\n", 4, "expected 'map', got 'maps'"),
        ("type octile\nheight 3\nwidth 4\n", 4, "expected 'map', got end of file"),
        (HEADER + ".GS@\nOTW.\n", 7, "expected 3 map rows, the file ends after 2"),
        (HEADER + ".GS@\nOT.\n....\n", 6, "map row 1 has 3 cells, expected 4"),
        (HEADER + ".GS@\n\n....\n", 6, "map row 1 has 0 cells, expected 4"),
        (HEADER + ".GS@\nOTW..\n....\n", 6, "map row 1 has 5 cells, expected 4"),
        (HEADER + ROWS + "....\n", 8, "unexpected line after the 3 map rows: '....'"),
        (HEADER + ROWS + "\n....\n", 8, "unexpected line after the 3 map rows: ''"),
        (
            HEADER + ".GS@\nOxW.\n....\n",
            6,
            "column 2: unknown map character 'x' (passable '.GS', blocked '@OTW')",
        ),
        (
            HEADER + ".GS@\nO W.\n....\n",
            6,
            "column 2: unknown map character ' ' (passable '.GS', blocked '@OTW')",
        ),
        (
            HEADER + ".GS@\nOTW.\n...g\n",
            7,
            "column 4: unknown map character 'g' (passable '.GS', blocked '@OTW')",
        ),
        (
            HEADER + ".GS@\nOTW.\n..\xe9.\n",
            7,
            "column 3: unknown map character 'é' (passable '.GS', blocked '@OTW')",
        ),
    ],
)
def test_malformed_maps(tmp_path: Path, text: str, line: int, message: str) -> None:
    path = write(tmp_path, text)
    with pytest.raises(MapFormatError) as info:
        load_movingai_map(path)
    assert str(info.value) == f"{path}:{line}: {message}"
    assert (info.value.path, info.value.line) == (str(path), line)


def test_missing_map_file(tmp_path: Path) -> None:
    path = tmp_path / "absent.map"
    with pytest.raises(MapFormatError) as info:
        load_movingai_map(path)
    assert str(info.value) == f"{path}: cannot read file: No such file or directory"
    assert info.value.line is None


# --- scenarios ---------------------------------------------------------------------------


def test_version_1_scenarios(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "version 1\n"
        "0\tmaps/dao/arena.map\t49\t49\t1\t11\t1\t12\t1\n"
        "3\tmy map.map\t49\t40\t48\t39\t0\t0\t13.65685425\n",
        "a.map.scen",
    )
    assert load_scenarios(path) == [
        Scenario(0, "maps/dao/arena.map", 49, 49, (1, 11), (1, 12), 1.0, "1"),
        Scenario(3, "my map.map", 49, 40, (48, 39), (0, 0), 13.65685425, "1"),
    ]
    assert load_scenarios(path)[0].tolerance == 0.0005


def test_legacy_version_1_0_scenarios(tmp_path: Path) -> None:
    path = write(
        tmp_path,
        "version 1.0\r\n61 maps/bgmaps/AR0011SR.map 512 512 210 395 87 201 244.95\r\n\r\n",
        "b.map.scen",
    )
    (scenario,) = load_scenarios(path)
    assert scenario == Scenario(
        61, "maps/bgmaps/AR0011SR.map", 512, 512, (210, 395), (87, 201), 244.95, "1.0"
    )
    assert scenario.tolerance == 0.005


def test_header_only_means_no_scenarios(tmp_path: Path) -> None:
    assert load_scenarios(write(tmp_path, "version 1\n", "c.scen")) == []


def test_scenario_tolerance() -> None:
    assert scenario_tolerance("1") == 0.0005
    assert scenario_tolerance("1.0") == 0.005
    with pytest.raises(ValueError, match="unknown scenario format version '2'"):
        scenario_tolerance("2")


GOOD = "0\tm.map\t10\t8\t1\t2\t3\t4\t5.5"


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        ("", 1, "expected 'version 1' or 'version 1.0', got end of file"),
        ("version 2\n", 1, "expected 'version 1' or 'version 1.0', got 'version 2'"),
        ("Version 1\n", 1, "expected 'version 1' or 'version 1.0', got 'Version 1'"),
        (
            GOOD + "\n",
            1,
            "expected 'version 1' or 'version 1.0', got '0\\tm.map\\t10\\t8\\t1\\t2\\t3\\t4\\t5.5'",
        ),
        (
            "version 1\n" + GOOD + "\n\n" + GOOD + "\n",
            3,
            "expected 9 tab-separated fields (bucket map width height start_x start_y goal_x "
            "goal_y optimal_length), got 1: ''",
        ),
        (
            "version 1\n0 m.map 10 8 1 2 3 4 5.5\n",
            2,
            "expected 9 tab-separated fields (bucket map width height start_x start_y goal_x "
            "goal_y optimal_length), got 1: '0 m.map 10 8 1 2 3 4 5.5'",
        ),
        (
            "version 1.0\n0 m.map 10 8 1 2 3 4\n",
            2,
            "expected 9 space-separated fields (bucket map width height start_x start_y goal_x "
            "goal_y optimal_length), got 8: '0 m.map 10 8 1 2 3 4'",
        ),
        (
            "version 1\n" + GOOD + "\t7\n",
            2,
            "expected 9 tab-separated fields (bucket map width height start_x start_y goal_x "
            "goal_y optimal_length), got 10: '0\\tm.map\\t10\\t8\\t1\\t2\\t3\\t4\\t5.5\\t7'",
        ),
        (
            "version 1\n" + GOOD.replace("\t1\t", "\tx\t") + "\n",
            2,
            "start_x must be a non-negative whole number, got 'x'",
        ),
        (
            "version 1\n" + GOOD + "\n" + GOOD.replace("\t4\t", "\t-4\t") + "\n",
            3,
            "goal_y must be a non-negative whole number, got '-4'",
        ),
        (
            "version 1\n-1" + GOOD[1:] + "\n",
            2,
            "bucket must be a non-negative whole number, got '-1'",
        ),
        (
            "version 1\n" + GOOD.replace("\t10\t", "\t10.0\t") + "\n",
            2,
            "width must be a non-negative whole number, got '10.0'",
        ),
        (
            "version 1\n" + GOOD.replace("\t10\t", "\t0\t") + "\n",
            2,
            "map size must be positive, got 0 x 8",
        ),
        ("version 1\n" + GOOD.replace("m.map", "") + "\n", 2, "map name is empty"),
        (
            "version 1\n" + GOOD.replace("\t2\t", "\t8\t") + "\n",
            2,
            "start (1, 8) lies outside the 10 x 8 map",
        ),
        (
            "version 1\n" + GOOD.replace("\t3\t", "\t10\t") + "\n",
            2,
            "goal (10, 4) lies outside the 10 x 8 map",
        ),
        (
            "version 1\n" + GOOD.replace("5.5", "abc") + "\n",
            2,
            "optimal_length must be a non-negative number, got 'abc'",
        ),
        (
            "version 1\n" + GOOD.replace("5.5", "nan") + "\n",
            2,
            "optimal_length must be a non-negative number, got 'nan'",
        ),
        (
            "version 1\n" + GOOD.replace("5.5", "-5.5") + "\n",
            2,
            "optimal_length must be a non-negative number, got '-5.5'",
        ),
        (
            "version 1\n" + GOOD.replace("5.5", "1e999") + "\n",
            2,
            "optimal_length must be a non-negative number, got '1e999'",
        ),
    ],
)
def test_malformed_scenarios(tmp_path: Path, text: str, line: int, message: str) -> None:
    path = write(tmp_path, text, "m.map.scen")
    with pytest.raises(MapFormatError) as info:
        load_scenarios(path)
    assert str(info.value) == f"{path}:{line}: {message}"


# --- the real benchmark files (../shared beside the checkout) -----------------------------

# From PROVENANCE.md's table; blocked counts are the files' '@', 'T' (and 'O', 'W') cells.
BENCHMARKS = [
    ("da2/ht_store.map", 37, 37, 879, 70, "1"),
    ("dao/arena.map", 49, 49, 347, 160, "1"),
    ("dao/den312d.map", 65, 81, 2820, 320, "1"),
    ("da2/lt_backalley_n.map", 130, 130, 9972, 430, "1"),
    ("dao/lak303d.map", 194, 194, 22852, 1060, "1"),
    ("cities/map/Berlin_0_256.map", 256, 256, 17389, 910, "1"),
    ("rooms/8room_000.map", 512, 512, 55502, 1940, "1"),
    ("random/random512-10-0.map", 512, 512, 26244, 1670, "1"),
    ("mazes/maze512-1-0.map", 512, 512, 131073, 11960, "1"),
    ("bg512/AR0011SR.map", 512, 512, 141686, 1280, "1.0"),
]


def test_benchmark_table_covers_every_file(movingai_dir: Path) -> None:
    maps = sorted(str(p.relative_to(movingai_dir)) for p in movingai_dir.rglob("*.map"))
    assert maps == sorted(name for name, *_ in BENCHMARKS)


@pytest.mark.parametrize(
    ("name", "width", "height", "blocked", "count", "version"),
    BENCHMARKS,
    ids=[b[0] for b in BENCHMARKS],
)
def test_benchmark_files(
    movingai_dir: Path, name: str, width: int, height: int, blocked: int, count: int, version: str
) -> None:
    grid = load_movingai_map(movingai_dir / name)
    assert (grid.width, grid.height) == (width, height)
    assert int(grid.blocked.sum()) == blocked

    scenarios = load_scenarios(movingai_dir / (name + ".scen"))
    assert len(scenarios) == count
    for s in scenarios:
        assert (s.width, s.height, s.version) == (width, height, version)
        for x, y in (s.start, s.goal):
            assert grid.in_bounds(x, y)
            assert not grid.is_blocked(x, y)


def test_benchmark_first_scenarios(movingai_dir: Path) -> None:
    assert load_scenarios(movingai_dir / "bg512/AR0011SR.map.scen")[0] == Scenario(
        61, "maps/bgmaps/AR0011SR.map", 512, 512, (210, 395), (87, 201), 244.95, "1.0"
    )
    assert load_scenarios(movingai_dir / "cities/map/Berlin_0_256.map.scen")[1] == Scenario(
        0, "Berlin_0_256.map", 256, 256, (27, 137), (28, 138), 1.41421356, "1"
    )
