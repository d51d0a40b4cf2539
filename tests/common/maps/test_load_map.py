from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from common.maps import MapFormatError, load_map


def test_dispatch_by_extension(tmp_path: Path) -> None:
    (tmp_path / "a.map").write_text("type octile\nheight 1\nwidth 2\nmap\n.@\n", encoding="ascii")
    (tmp_path / "b.txt").write_text("#.\n", encoding="ascii")
    (tmp_path / "C.TXT").write_text("..\n", encoding="ascii")
    Image.fromarray(np.array([[254, 205]], dtype=np.uint8)).save(tmp_path / "c.pgm")
    ros = "image: c.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.0]\nnegate: 0\n"
    ros += "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    (tmp_path / "c.yaml").write_text(ros, encoding="ascii")
    (tmp_path / "d.yml").write_text(ros, encoding="ascii")

    assert load_map(tmp_path / "a.map").blocked.tolist() == [[False, True]]
    assert load_map(tmp_path / "b.txt").blocked.tolist() == [[True, False]]
    assert load_map(str(tmp_path / "C.TXT")).blocked.tolist() == [[False, False]]
    for name in ("c.yaml", "d.yml"):
        grid = load_map(tmp_path / name)
        assert grid.blocked.tolist() == [[False, True]]  # unknown (205) is blocked
        assert (grid.resolution, grid.origin) == (0.5, (1.0, 2.0))
        assert grid.source == str(tmp_path / name)


@pytest.mark.parametrize(
    ("name", "kind"), [("m.png", "'.png'"), ("m.map.scen", "'.scen'"), ("m", "(no extension)")]
)
def test_unsupported_format(tmp_path: Path, name: str, kind: str) -> None:
    (tmp_path / name).write_text("x", encoding="ascii")
    with pytest.raises(MapFormatError) as info:
        load_map(tmp_path / name)
    assert (
        str(info.value)
        == f"{tmp_path / name}: unsupported map format {kind}: use .map, .yaml, .yml or .txt"
    )


@pytest.mark.parametrize("name", ["absent.map", "absent.yaml", "absent.yml", "absent.txt"])
def test_missing_file(tmp_path: Path, name: str) -> None:
    with pytest.raises(MapFormatError) as info:
        load_map(tmp_path / name)
    assert str(info.value) == f"{tmp_path / name}: no such map file"
    assert info.value.line is None


def test_directory_is_not_a_map(tmp_path: Path) -> None:
    (tmp_path / "dir.map").mkdir()
    with pytest.raises(MapFormatError) as info:
        load_map(tmp_path / "dir.map")
    assert str(info.value) == f"{tmp_path / 'dir.map'}: no such map file"


def test_errors_pass_through(tmp_path: Path) -> None:
    (tmp_path / "bad.map").write_text("type octile\nheigth 12\n", encoding="ascii")
    with pytest.raises(MapFormatError) as info:
        load_map(tmp_path / "bad.map")
    assert str(info.value) == f"{tmp_path / 'bad.map'}:2: expected 'height N', got 'heigth 12'"
