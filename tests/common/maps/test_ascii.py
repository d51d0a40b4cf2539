from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from common.maps import MapFormatError, load_ascii_map, parse_ascii_grid, to_ascii


def test_parse_with_markers_comments_and_blank_edges() -> None:
    text = "\n; a test map\n\nS.#.\n; between rows\n.@@G\n\n; the end\n\n"
    parsed = parse_ascii_grid(text, resolution=0.25, origin=(1.0, -1.0))
    np.testing.assert_array_equal(
        parsed.grid.blocked, [[False, False, True, False], [False, True, True, False]]
    )
    assert parsed.start == (0, 0)
    assert parsed.goal == (3, 1)
    assert parsed.grid.resolution == 0.25
    assert parsed.grid.origin == (1.0, -1.0)
    assert parsed.grid.source == "<string>"


def test_markers_are_optional_and_crlf_is_fine() -> None:
    parsed = parse_ascii_grid("..\r\n#.\r\n", source="inline")
    assert (parsed.start, parsed.goal) == (None, None)
    assert parsed.grid.blocked.tolist() == [[False, False], [True, False]]
    assert parsed.grid.source == "inline"


@pytest.mark.parametrize(
    ("text", "line", "message"),
    [
        ("...\n..\n", 2, "row has 2 cells, expected 3 as on line 1"),
        ("; c\n...\n....\n", 3, "row has 4 cells, expected 3 as on line 2"),
        ("...\n.x.\n", 2, "column 2: unknown map character 'x' (free '.SG', blocked '#@')"),
        ("  ...\n", 1, "column 1: unknown map character ' ' (free '.SG', blocked '#@')"),
        ("...\n\n...\n", 2, "blank line inside the grid (it resumes on line 3)"),
        ("S..\n..S\n", 2, "second 'S' marker at column 3 (first at column 1, line 1)"),
        ("\nG..\n.G.\n", 3, "second 'G' marker at column 2 (first at column 1, line 2)"),
    ],
)
def test_malformed(text: str, line: int, message: str) -> None:
    with pytest.raises(MapFormatError) as info:
        parse_ascii_grid(text, source="t.txt")
    assert str(info.value) == f"t.txt:{line}: {message}"


@pytest.mark.parametrize("text", ["", "\n\n", "; only a comment\n"])
def test_empty(text: str) -> None:
    with pytest.raises(MapFormatError) as info:
        parse_ascii_grid(text)
    assert str(info.value) == "<string>: no grid rows"


def test_load_ascii_map(tmp_path: Path) -> None:
    path = tmp_path / "m.txt"
    path.write_text(".S\nG#\n", encoding="utf-8")
    loaded = load_ascii_map(path)
    assert (loaded.start, loaded.goal) == ((1, 0), (0, 1))
    assert loaded.grid.source == str(path)
    path.write_text("..\n.\n", encoding="utf-8")
    with pytest.raises(MapFormatError) as info:
        load_ascii_map(path)
    assert str(info.value) == f"{path}:2: row has 1 cells, expected 2 as on line 1"


def test_load_missing_file(tmp_path: Path) -> None:
    with pytest.raises(MapFormatError) as info:
        load_ascii_map(tmp_path / "absent.txt")
    assert (
        str(info.value) == f"{tmp_path / 'absent.txt'}: cannot read file: No such file or directory"
    )


def test_to_ascii_round_trips() -> None:
    blocked = np.array([[True, False, False], [False, False, True]])
    assert to_ascii(blocked) == ["@..", "..@"]
    np.testing.assert_array_equal(
        parse_ascii_grid("\n".join(to_ascii(blocked))).grid.blocked, blocked
    )


def test_to_ascii_needs_2d() -> None:
    with pytest.raises(ValueError, match=r"expected a 2-D grid, got shape \(3,\)"):
        to_ascii(np.zeros(3, dtype=np.bool_))
