from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image

from common.grid import OccupancyGrid
from common.maps import MapFormatError, load_ros_map, save_ros_map

# image, mode, resolution, origin, negate, occupied_thresh, free_thresh: one key a line.
KEYS = {
    "image": "map.pgm",
    "mode": "trinary",
    "resolution": "0.05",
    "origin": "[-3.5, 2.25, 0.0]",
    "negate": "0",
    "occupied_thresh": "0.65",
    "free_thresh": "0.196",
}
LINE = {key: i for i, key in enumerate(KEYS, start=1)}


def write_yaml(tmp_path: Path, **changes: str | None) -> Path:
    """map.yaml with KEYS, a value replaced by ``changes`` (None drops the key)."""
    keys = {**KEYS, **changes}
    text = "".join(f"{k}: {v}\n" for k, v in keys.items() if v is not None)
    path = tmp_path / "map.yaml"
    path.write_text(text, encoding="utf-8")
    return path


def write_image(tmp_path: Path, pixels: np.ndarray, name: str = "map.pgm") -> Path:
    path = tmp_path / name
    Image.fromarray(pixels.astype(np.uint8)).save(path)
    return path


def grey_map(
    tmp_path: Path, pixels: list[list[int]], unknown_is_blocked: bool = True, **changes: str | None
) -> np.ndarray:
    write_image(tmp_path, np.array(pixels))
    return load_ros_map(
        write_yaml(tmp_path, **changes), unknown_is_blocked=unknown_is_blocked
    ).blocked


def test_trinary_placement(tmp_path: Path) -> None:
    # 2 rows x 3 columns, black (occupied) at the top-left; image row 0 is the map's top row.
    write_image(tmp_path, np.array([[0, 254, 254], [254, 254, 254]]))
    grid = load_ros_map(write_yaml(tmp_path))
    np.testing.assert_array_equal(grid.blocked, [[True, False, False], [False, False, False]])
    assert grid.resolution == 0.05
    assert grid.origin == (-3.5, 2.25)
    assert grid.source == str(tmp_path / "map.yaml")
    # origin is the lower-left pixel's corner: the bottom-left cell's centre is half a cell in.
    assert grid.cell_to_world(0, 1) == pytest.approx((-3.475, 2.275))
    assert grid.world_to_cell(-3.5 + 0.01, 2.25 + 0.09) == (0, 0)


def test_trinary_thresholds_are_strict(tmp_path: Path) -> None:
    # p = (255 - v) / 255: v=51 gives p = 0.8 exactly, v=204 gives 0.2 exactly.
    pixels = [[50, 51, 204, 205]]
    for unknown_is_blocked, expected in (
        (True, [True, True, True, False]),
        (False, [True, False, False, False]),
    ):
        blocked = grey_map(
            tmp_path, pixels, unknown_is_blocked, occupied_thresh="0.8", free_thresh="0.2"
        )
        assert blocked.tolist() == [expected]


def test_map_saver_values(tmp_path: Path) -> None:
    # map_saver writes 0 occupied, 254 free, 205 unknown.
    assert grey_map(tmp_path, [[0, 254, 205]]).tolist() == [[True, False, True]]
    assert grey_map(tmp_path, [[0, 254, 205]], False).tolist() == [[True, False, False]]


def test_negate(tmp_path: Path) -> None:
    # negate: p = v / 255, so white is occupied and black free.
    assert grey_map(tmp_path, [[0, 255, 128]], False, negate="1").tolist() == [[False, True, False]]
    assert grey_map(tmp_path, [[0, 255, 128]], True, negate="true").tolist() == [
        [False, True, True]
    ]


def test_scale_counts_in_between_as_unknown(tmp_path: Path) -> None:
    pixels = [[0, 254, 128]]
    assert grey_map(tmp_path, pixels, True, mode="scale").tolist() == [[True, False, True]]
    assert grey_map(tmp_path, pixels, False, mode="scale").tolist() == [[True, False, False]]


def test_mode_defaults_to_trinary(tmp_path: Path) -> None:
    assert grey_map(tmp_path, [[0, 254, 205]], mode=None).tolist() == [[True, False, True]]


def test_raw(tmp_path: Path) -> None:
    # The pixel is the occupancy in percent; >= occupied_thresh * 100 is occupied, > 100 unknown.
    pixels = [[0, 19, 20, 64, 65, 100, 101, 255]]
    expected_known = [False, False, False, False, True, True]
    assert grey_map(tmp_path, pixels, True, mode="raw").tolist() == [[*expected_known, True, True]]
    assert grey_map(tmp_path, pixels, False, mode="raw").tolist() == [
        [*expected_known, False, False]
    ]
    # negate flips the value first, as map_server does: 255 -> 0, 190 -> 65, 0 -> 255.
    flipped = grey_map(tmp_path, [[255, 191, 190, 0]], False, mode="raw", negate="1")
    assert flipped.tolist() == [[False, False, True, False]]
    assert grey_map(tmp_path, [[255, 191, 190, 0]], True, mode="raw", negate="1").tolist() == [
        [False, False, True, True]
    ]


def test_colour_uses_the_channel_mean(tmp_path: Path) -> None:
    # Pure green: channel mean 85 -> p = 0.667 occupied (luma 150 would give p = 0.41, unknown).
    write_image(tmp_path, np.array([[[0, 255, 0], [255, 255, 255]]]), "map.png")
    grid = load_ros_map(write_yaml(tmp_path, image="map.png"), unknown_is_blocked=False)
    assert grid.blocked.tolist() == [[True, False]]


def test_alpha_is_averaged_in_only_in_trinary(tmp_path: Path) -> None:
    # Transparent white: trinary mean (255*3 + 0) / 4 -> p = 0.25 unknown; scale ignores alpha.
    # Opaque black: trinary mean 63.75 -> p = 0.75 occupied; scale p = 1.
    write_image(tmp_path, np.array([[[255, 255, 255, 0], [0, 0, 0, 255]]]), "map.png")
    trinary = load_ros_map(write_yaml(tmp_path, image="map.png"), unknown_is_blocked=False)
    assert trinary.blocked.tolist() == [[False, True]]
    trinary_blocked = load_ros_map(write_yaml(tmp_path, image="map.png"))
    assert trinary_blocked.blocked.tolist() == [[True, True]]
    scale = load_ros_map(write_yaml(tmp_path, image="map.png", mode="scale"))
    assert scale.blocked.tolist() == [[False, True]]


def test_bilevel_and_palette_images(tmp_path: Path) -> None:
    Image.fromarray(np.array([[True, False]])).save(tmp_path / "bits.png")  # mode "1"
    grid = load_ros_map(write_yaml(tmp_path, image="bits.png"))
    assert grid.blocked.tolist() == [[False, True]]
    Image.fromarray(np.array([[0, 254]], dtype=np.uint8)).convert("P").save(tmp_path / "pal.png")
    with Image.open(tmp_path / "pal.png") as image:
        assert image.mode == "P"
    grid = load_ros_map(write_yaml(tmp_path, image="pal.png"))
    assert grid.blocked.tolist() == [[True, False]]


def test_image_is_relative_to_the_yaml(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    (tmp_path / "maps" / "img").mkdir(parents=True)
    write_image(tmp_path / "maps" / "img", np.array([[0, 254]]))
    yaml_path = write_yaml(tmp_path / "maps", image="img/map.pgm")
    monkeypatch.chdir(tmp_path)
    assert load_ros_map(yaml_path).blocked.tolist() == [[True, False]]


def test_absolute_image_path(tmp_path: Path) -> None:
    image = write_image(tmp_path, np.array([[254, 0]]), "elsewhere.pgm")
    (tmp_path / "sub").mkdir()
    yaml_path = write_yaml(tmp_path / "sub", image=str(image))
    assert load_ros_map(yaml_path).blocked.tolist() == [[False, True]]


def test_numbers_yaml_leaves_as_strings(tmp_path: Path) -> None:
    # PyYAML reads 5e-2 (no dot) as a string; map_server's yaml-cpp reads it as a number.
    write_image(tmp_path, np.array([[0]]))
    assert load_ros_map(write_yaml(tmp_path, resolution="5e-2")).resolution == 0.05
    assert load_ros_map(write_yaml(tmp_path, occupied_thresh="1", free_thresh="0")).blocked.all()


def expect_error(yaml_path: Path, line: int | None, message: str) -> None:
    with pytest.raises(MapFormatError) as info:
        load_ros_map(yaml_path)
    where = f"{yaml_path}:{line}" if line is not None else str(yaml_path)
    assert str(info.value) == f"{where}: {message}"
    assert info.value.line == line


@pytest.mark.parametrize(
    "key", ["image", "resolution", "origin", "negate", "occupied_thresh", "free_thresh"]
)
def test_missing_key(tmp_path: Path, key: str) -> None:
    write_image(tmp_path, np.array([[0]]))
    expect_error(write_yaml(tmp_path, **{key: None}), None, f"missing key {key!r}")


@pytest.mark.parametrize(
    ("key", "value", "message"),
    [
        ("resolution", "abc", "resolution must be a finite number, got 'abc'"),
        ("resolution", ".nan", "resolution must be a finite number, got 'nan'"),
        ("resolution", "true", "resolution must be a finite number, got 'True'"),
        ("resolution", "0", "resolution must be positive [m/cell], got 0.0"),
        ("resolution", "-0.05", "resolution must be positive [m/cell], got -0.05"),
        ("origin", "[1.0, 2.0]", "origin must be [x, y, yaw], got '[1.0, 2.0]'"),
        ("origin", "1.0", "origin must be [x, y, yaw], got '1.0'"),
        ("origin", "[1.0, x, 0.0]", "origin must be a finite number, got 'x'"),
        ("origin", "[1.0, 2.0, 0.5]", "rotated maps are unsupported (origin yaw 0.5 rad, need 0)"),
        ("negate", "2", "negate must be 0 or 1, got '2'"),
        ("negate", "0.0", "negate must be 0 or 1, got '0.0'"),
        ("negate", "yes please", "negate must be 0 or 1, got 'yes please'"),
        ("occupied_thresh", "high", "occupied_thresh must be a finite number, got 'high'"),
        ("occupied_thresh", "1.5", "occupied_thresh must lie in [0, 1], got 1.5"),
        ("free_thresh", "-0.1", "free_thresh must lie in [0, 1], got -0.1"),
        ("free_thresh", "0.7", "free_thresh 0.7 exceeds occupied_thresh 0.65"),
        ("mode", "fuzzy", "mode must be one of trinary, scale, raw, got 'fuzzy'"),
        ("mode", "Trinary", "mode must be one of trinary, scale, raw, got 'Trinary'"),
        ("image", "''", "image must be a file name, got ''"),
        ("image", "[a, b]", "image must be a file name, got \"['a', 'b']\""),
    ],
)
def test_bad_values_name_their_line(tmp_path: Path, key: str, value: str, message: str) -> None:
    write_image(tmp_path, np.array([[0]]))
    expect_error(write_yaml(tmp_path, **{key: value}), LINE[key], message)


def test_missing_image(tmp_path: Path) -> None:
    expect_error(
        write_yaml(tmp_path, image="nope.pgm"),
        LINE["image"],
        f"image file {str(tmp_path / 'nope.pgm')!r} not found",
    )


def test_unreadable_image(tmp_path: Path) -> None:
    (tmp_path / "map.pgm").write_text("not an image", encoding="utf-8")
    yaml_path = write_yaml(tmp_path)
    with pytest.raises(MapFormatError) as info:
        load_ros_map(yaml_path)
    prefix = f"{yaml_path}:{LINE['image']}: cannot read image {str(tmp_path / 'map.pgm')!r}: "
    assert str(info.value).startswith(prefix)
    assert "\n" not in str(info.value)


def test_truncated_image(tmp_path: Path) -> None:
    data = tmp_path / "map.pgm"
    write_image(tmp_path, np.zeros((20, 20)))
    data.write_bytes(data.read_bytes()[:-50])
    yaml_path = write_yaml(tmp_path)
    with pytest.raises(MapFormatError) as info:
        load_ros_map(yaml_path)
    assert str(info.value).startswith(f"{yaml_path}:{LINE['image']}: cannot read image ")


def test_sixteen_bit_image_is_rejected(tmp_path: Path) -> None:
    Image.fromarray(np.array([[0, 65535]], dtype=np.uint16)).save(tmp_path / "deep.png")
    with Image.open(tmp_path / "deep.png") as image:
        mode = image.mode
    expect_error(
        write_yaml(tmp_path, image="deep.png"),
        LINE["image"],
        f"cannot read image {str(tmp_path / 'deep.png')!r}: "
        f"unsupported image mode {mode!r} (use 8-bit grey or RGB)",
    )


def test_duplicate_key(tmp_path: Path) -> None:
    path = write_yaml(tmp_path)
    path.write_text(path.read_text(encoding="utf-8") + "resolution: 0.1\n", encoding="utf-8")
    expect_error(path, 8, "duplicate key 'resolution' (first on line 3)")


def test_invalid_yaml(tmp_path: Path) -> None:
    path = tmp_path / "map.yaml"
    path.write_text("image: map.pgm\norigin: [0.0, 0.0\nnegate: 0\n", encoding="utf-8")
    with pytest.raises(MapFormatError) as info:
        load_ros_map(path)
    assert str(info.value).startswith(f"{path}:3: invalid YAML: ")
    assert "\n" not in str(info.value)


@pytest.mark.parametrize(("text", "line"), [("", None), ("- a\n- b\n", 1), ("just text\n", 1)])
def test_not_a_mapping(tmp_path: Path, text: str, line: int | None) -> None:
    path = tmp_path / "map.yaml"
    path.write_text(text, encoding="utf-8")
    expect_error(path, line, "expected a mapping of map_server keys")


def test_missing_yaml(tmp_path: Path) -> None:
    expect_error(tmp_path / "absent.yaml", None, "cannot read file: No such file or directory")


def test_save_round_trip(tmp_path: Path) -> None:
    rng = np.random.default_rng(7)
    grid = OccupancyGrid(rng.random((5, 7)) < 0.3, resolution=0.1 + 0.2, origin=(1.5, -2.0))
    image_path = save_ros_map(grid, tmp_path / "out.yaml")
    assert image_path == tmp_path / "out.pgm"

    with Image.open(image_path) as image:
        assert image.format == "PPM"
        assert image.mode == "L"
        pixels = np.asarray(image)
    np.testing.assert_array_equal(pixels, np.where(grid.blocked, 0, 254))
    doc = yaml.safe_load((tmp_path / "out.yaml").read_text(encoding="utf-8"))
    assert doc == {
        "image": "out.pgm",
        "mode": "trinary",
        "resolution": 0.1 + 0.2,
        "origin": [1.5, -2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }

    loaded = load_ros_map(tmp_path / "out.yaml")
    np.testing.assert_array_equal(loaded.blocked, grid.blocked)
    assert loaded.resolution == grid.resolution
    assert loaded.origin == grid.origin


def test_unknown_and_complex_keys_are_ignored(tmp_path: Path) -> None:
    write_image(tmp_path, np.array([[0, 254]]))
    path = write_yaml(tmp_path)
    extra = "map_name: lab\n? [a, b]\n: c\n"
    path.write_text(path.read_text(encoding="utf-8") + extra, encoding="utf-8")
    with pytest.raises(MapFormatError) as info:  # PyYAML cannot build a dict with a list key
        load_ros_map(path)
    assert str(info.value).startswith(f"{path}:")
    path.write_text(
        path.read_text(encoding="utf-8").replace("? [a, b]\n: c\n", ""), encoding="utf-8"
    )
    assert load_ros_map(path).blocked.tolist() == [[True, False]]
