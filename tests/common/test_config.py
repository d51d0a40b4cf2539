"""common.config: YAML mappings into frozen dataclasses, with one-line errors naming the key."""

from __future__ import annotations

import dataclasses
import typing
from dataclasses import dataclass, field
from enum import StrEnum
from pathlib import Path
from typing import Any, Literal

import pytest

from common.config import ConfigError, build, from_text, load, load_yaml
from common.kinematics import RobotParams


class Color(StrEnum):
    RED = "red"
    BLUE = "blue"


@dataclass(frozen=True)
class Inner:
    gain: float = 1.0
    count: int = 2

    def __post_init__(self) -> None:
        if self.gain < 0:
            raise ValueError(f"inner.gain must be >= 0, got {self.gain}")


@dataclass(frozen=True)
class Outer:
    name: str = "x"
    flag: bool = False
    ratio: float = 0.5
    pair: tuple[float, float] = (0.0, 0.0)
    many: tuple[int, ...] = ()
    items: list[int] = field(default_factory=list)
    table: dict[str, float] = field(default_factory=dict)
    mode: Literal["a", "b"] = "a"
    color: Color = Color.RED
    maybe: float | None = None
    either: typing.Union[int, str] = 0  # noqa: UP007 (typing.Union, not X | Y, on purpose)
    inner: Inner = field(default_factory=Inner)
    inners: tuple[Inner, ...] = ()
    robot: RobotParams = field(default_factory=RobotParams)
    anything: Any = None


@dataclass(frozen=True)
class WithDerived:
    a: int = 1
    b: int = field(default=0, init=False)


@dataclass(frozen=True)
class Required:
    """Fields without a default must be given: no default is invented for them."""

    name: str
    size: int
    ratio: float = 0.5
    inner: Inner = field(default_factory=Inner)


@dataclass(frozen=True)
class NestedRequired:
    part: Required
    tag: str = "t"


@dataclass(frozen=True)
class Unsupported:
    tags: set[int] = field(default_factory=set)


KNOWN = (
    "anything, color, either, flag, inner, inners, items, many, maybe, mode, name, pair, ratio, "
    "robot, table"
)


def error(cls: type[Any], data: dict[str, Any], where: str = "config") -> str:
    with pytest.raises(ConfigError) as info:
        build(cls, data, where)
    msg = str(info.value)
    assert "\n" not in msg
    return msg


# ---------------------------------------------------------------- build


def test_empty_mapping_keeps_every_default() -> None:
    assert build(Outer, {}) == Outer()


def test_overrides_applied_others_kept() -> None:
    got = build(Outer, {"name": "y", "flag": True, "ratio": 2})
    assert got == dataclasses.replace(Outer(), name="y", flag=True, ratio=2.0)
    assert type(got.ratio) is float  # an int becomes a float


def test_nested_dataclass_overrides_by_field() -> None:
    got = build(Outer, {"inner": {"count": 5}, "robot": {"max_speed": 2.5}})
    assert got.inner == Inner(gain=1.0, count=5)
    assert got.robot == RobotParams(max_speed=2.5)


def test_tuple_and_list_conversions() -> None:
    got = build(Outer, {"pair": [1, 2.5], "many": [3, 4, 5], "items": (6, 7)})
    assert got.pair == (1.0, 2.5)
    assert all(type(v) is float for v in got.pair)
    assert got.many == (3, 4, 5)
    assert got.items == [6, 7]
    assert build(Outer, {"many": []}).many == ()


def test_tuple_of_dataclasses() -> None:
    got = build(Outer, {"inners": [{"gain": 2}, {}, {"count": 9}]})
    assert got.inners == (Inner(gain=2.0), Inner(), Inner(count=9))


def test_dict_conversion() -> None:
    assert build(Outer, {"table": {"a": 1, "b": 2.5}}).table == {"a": 1.0, "b": 2.5}
    assert error(Outer, {"table": {"a": "x"}}) == "config.table.a: expected a number, got 'x'"


def test_literal() -> None:
    assert build(Outer, {"mode": "b"}).mode == "b"
    assert error(Outer, {"mode": "c"}) == "config.mode: expected one of ['a', 'b'], got 'c'"


def test_str_enum() -> None:
    assert build(Outer, {"color": "blue"}).color is Color.BLUE
    assert error(Outer, {"color": "green"}) == (
        "config.color: 'green' is not one of ['red', 'blue']"
    )


def test_optional() -> None:
    assert build(Outer, {"maybe": None}).maybe is None
    got = build(Outer, {"maybe": 3})
    assert got.maybe == 3.0
    assert type(got.maybe) is float
    assert error(Outer, {"maybe": "x"}) == "config.maybe: expected a number, got 'x'"


def test_union_of_two_types() -> None:
    assert build(Outer, {"either": 3}).either == 3
    assert build(Outer, {"either": "s"}).either == "s"
    assert error(Outer, {"either": 2.5}) == "config.either: 2.5 fits no allowed type"
    assert "fits no allowed type" in error(Outer, {"either": None})


def test_any_takes_anything() -> None:
    assert build(Outer, {"anything": {"deep": [1, "two"]}}).anything == {"deep": [1, "two"]}


# ---------------------------------------------------------------- errors


def test_unknown_key_names_it_and_lists_the_known_ones() -> None:
    msg = error(Outer, {"colour": "red"})
    assert msg == f"config: unknown key 'colour' (known: {KNOWN})"


def test_unknown_nested_key_names_the_key_path() -> None:
    assert error(Outer, {"inner": {"gian": 2}}, where="f.yaml") == (
        "f.yaml.inner: unknown key 'gian' (known: count, gain)"
    )
    assert error(Outer, {"inners": [{}, {"x": 1}]}) == (
        "config.inners[1]: unknown key 'x' (known: count, gain)"
    )


def test_a_missing_required_key_is_named() -> None:
    assert build(Required, {"name": "a", "size": 3}) == Required("a", 3)
    assert error(Required, {}) == "config: missing key 'name'"  # the first one, in field order
    assert error(Required, {"name": "a"}, where="f.yaml") == "f.yaml: missing key 'size'"
    assert error(Required, {"size": 3, "ratio": 1.0}) == "config: missing key 'name'"
    assert error(NestedRequired, {"part": {"name": "a"}}) == "config.part: missing key 'size'"
    assert error(NestedRequired, {}) == "config: missing key 'part'"
    # keys with a default (or a default factory) are never missing
    assert build(NestedRequired, {"part": {"name": "a", "size": 1}}).part.inner == Inner()


def test_an_unknown_key_is_reported_before_a_missing_one() -> None:
    assert error(Required, {"nmae": "a"}).startswith("config: unknown key 'nmae' (known: ")


def test_init_false_fields_are_not_keys() -> None:
    assert build(WithDerived, {"a": 3}).a == 3
    assert error(WithDerived, {"b": 3}) == "config: unknown key 'b' (known: a)"


@pytest.mark.parametrize(
    ("data", "message"),
    [
        ({"ratio": True}, "config.ratio: expected a number, got True"),
        ({"ratio": "0.5"}, "config.ratio: expected a number, got '0.5'"),
        ({"inner": {"count": "3"}}, "config.inner.count: expected a whole number, got '3'"),
        ({"inner": {"count": 3.0}}, "config.inner.count: expected a whole number, got 3.0"),
        ({"inner": {"count": False}}, "config.inner.count: expected a whole number, got False"),
        ({"flag": 1}, "config.flag: expected true or false, got 1"),
        ({"name": 5}, "config.name: expected text, got 5"),
        ({"inner": 3}, "config.inner: expected a mapping, got int"),
        ({"pair": "1,2"}, "config.pair: expected a list, got str"),
        ({"pair": [1, 2, 3]}, "config.pair: expected 2 items, got 3"),
        ({"pair": [1, "b"]}, "config.pair[1]: expected a number, got 'b'"),
        ({"many": [1, 2.5]}, "config.many[1]: expected a whole number, got 2.5"),
        ({"items": 3}, "config.items: expected a list, got int"),
        ({"table": [1]}, "config.table: expected a mapping, got list"),
    ],
)
def test_wrong_types_are_rejected(data: dict[str, Any], message: str) -> None:
    assert error(Outer, data) == message


def test_values_the_dataclass_rejects_name_the_section() -> None:
    assert (
        error(Outer, {"inner": {"gain": -1}}) == "config.inner: inner.gain must be >= 0, got -1.0"
    )
    assert error(Outer, {"robot": {"radius": -1}}, where="s.yaml") == (
        "s.yaml.robot: robot.radius must be a positive number, got -1.0"
    )
    assert error(RobotParams, {"min_speed": 2.0}, where="robot") == (
        "robot: robot.min_speed must be <= max_speed (1.0), got 2.0"
    )


def test_unsupported_types_are_a_config_error() -> None:
    assert error(Unsupported, {"tags": [1]}).startswith("config.tags: unsupported config type")


def test_config_error_is_a_value_error() -> None:
    assert issubclass(ConfigError, ValueError)


# ---------------------------------------------------------------- files


def write(tmp_path: Path, text: str, name: str = "cfg.yaml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_load_reads_and_builds(tmp_path: Path) -> None:
    p = write(tmp_path, "ratio: 0.25\ninner:\n  count: 4\npair: [1, 2]\ncolor: blue\n")
    got = load(Outer, p)
    assert got == dataclasses.replace(
        Outer(), ratio=0.25, inner=Inner(count=4), pair=(1.0, 2.0), color=Color.BLUE
    )


def test_load_errors_name_the_file_and_key(tmp_path: Path) -> None:
    p = write(tmp_path, "inner:\n  gian: 2\n")
    with pytest.raises(ConfigError) as info:
        load(Outer, p)
    assert str(info.value) == f"{p}.inner: unknown key 'gian' (known: count, gain)"
    p = write(tmp_path, "part:\n  name: a\n", "nested.yaml")
    with pytest.raises(ConfigError) as info:
        load(NestedRequired, p)
    assert str(info.value) == f"{p}.part: missing key 'size'"


def test_invalid_yaml_names_file_and_line(tmp_path: Path) -> None:
    p = write(tmp_path, "a: 1\n  b: 2\n")
    with pytest.raises(ConfigError) as info:
        load_yaml(p)
    assert str(info.value) == f"{p}:2: invalid YAML: mapping values are not allowed here"
    p = write(tmp_path, "a: 1\nb: [1, 2\nc: 3\n", "other.yaml")
    with pytest.raises(ConfigError, match=r"other\.yaml:3: invalid YAML: expected ',' or ']'"):
        load_yaml(p)


def test_top_level_must_be_a_mapping(tmp_path: Path) -> None:
    for text, kind in (("- 1\n- 2\n", "list"), ("42\n", "int"), ("just text\n", "str")):
        p = write(tmp_path, text)
        with pytest.raises(ConfigError) as info:
            load_yaml(p)
        assert str(info.value) == f"{p}: expected a mapping at the top level, got {kind}"


def test_empty_file_is_an_empty_mapping(tmp_path: Path) -> None:
    assert load_yaml(write(tmp_path, "")) == {}
    assert load_yaml(write(tmp_path, "# only a comment\n\n")) == {}
    assert load(Outer, write(tmp_path, "")) == Outer()


def test_unreadable_file(tmp_path: Path) -> None:
    p = tmp_path / "missing.yaml"
    with pytest.raises(ConfigError) as info:
        load_yaml(p)
    assert str(info.value).startswith(f"{p}: cannot read: ")
    assert "\n" not in str(info.value)


@dataclass(frozen=True)
class Placed:
    start: tuple[float, float, float] | None = None
    names: tuple[str, ...] = ()
    path: str | None = None
    mode: Literal["a", "b"] = "a"


def test_a_command_lines_text_is_read_as_the_fields_type() -> None:
    assert from_text(Placed, "start", "[1.5, 2, -0.5]", "x") == (1.5, 2.0, -0.5)
    assert from_text(Placed, "start", "null", "x") is None
    assert from_text(Placed, "names", "[robot1, robot2]", "x") == ("robot1", "robot2")
    assert from_text(Placed, "path", "null", "x") == "null"  # a string field takes it as is
    assert from_text(Placed, "mode", "b", "x") == "b"
    with pytest.raises(ConfigError, match=r"^w\.start: expected 3 items, got 2$"):
        from_text(Placed, "start", "[1, 2]", "w.start")
    with pytest.raises(ConfigError, match=r"^w: '\[1, 2' is not a value$"):
        from_text(Placed, "start", "[1, 2", "w")
