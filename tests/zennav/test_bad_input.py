"""Bad files and bad command-line values, for every command that reads one: one line on stderr
that names the file or the flag, exit 2, no traceback, nothing started.

The commands run in-process (``zennav.cli.main``); starting a process or opening a Zenoh
session fails the test, so a check that comes after the start is caught too. A few cases run
as ``python -m zennav`` as well, the way a user meets them.
"""

from __future__ import annotations

import random
import re
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from common.bus import ZenohBus
from zennav import cli

REPO_ROOT = Path(__file__).resolve().parents[2]
SCENARIO = REPO_ROOT / "zennav" / "scenarios" / "paper_fusion.yaml"
MAP_YAML = REPO_ROOT / "maps" / "paper_fusion.yaml"
STACK = REPO_ROOT / "configs" / "stack.yaml"


class Started(AssertionError):
    """A command started something before it refused its input."""


@pytest.fixture
def nothing_starts(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: Any, **kwargs: Any) -> Any:
        raise Started(f"started something: {args!r:.200}")

    monkeypatch.setattr(subprocess, "Popen", refuse)
    monkeypatch.setattr(ZenohBus, "open", classmethod(refuse))
    import zenoh

    monkeypatch.setattr(zenoh, "open", refuse)


def garbage_bytes() -> bytes:
    return random.Random(5).randbytes(4096)


# Files: name -> contents written into tmp_path ("<<name>>" in a text: that file's path), a
# directory ("/"), or nothing (None: missing).
Files = dict[str, "bytes | str | None"]


def valid_mcap(path: Path) -> bytes:
    from common import messages as m
    from common.topics import Topics
    from services.recorder.mcap_file import RecordingWriter

    t = Topics("robot0")
    with RecordingWriter(path) as w:
        for seq in range(1, 50):
            pose = m.PoseStamped(m.Header(0.1 * seq, seq), m.Pose2D(1.0, 2.0, 0.0))
            w.write("pose", t.pose, pose, received=10.0 + 0.1 * seq)
    data = path.read_bytes()
    path.unlink()
    return data


def scenario_text(**edits: str) -> str:
    """The shipped scenario with some top-level lines replaced (``key: value``)."""
    lines = SCENARIO.read_text().splitlines()
    out = []
    for line in lines:
        key = line.split(":", 1)[0]
        if key in edits:
            out.append(f"{key}: {edits.pop(key)}")
        else:
            out.append(line)
    out += [f"{k}: {v}" for k, v in edits.items()]
    return "\n".join(out) + "\n"


def ros_map(**edits: str) -> str:
    lines = []
    fields = {
        "image": str(MAP_YAML.with_suffix(".pgm")),
        "mode": "trinary",
        "resolution": "1.0",
        "origin": "[0.0, 0.0, 0.0]",
        "negate": "0",
        "occupied_thresh": "0.65",
        "free_thresh": "0.196",
    }
    fields.update(edits)
    for key, value in fields.items():
        lines.append(f"{key}: {value}")
    return "\n".join(lines) + "\n"


def stack_text(**edits: str) -> str:
    text = STACK.read_text()
    text = text.replace("../maps/", f"{REPO_ROOT}/maps/").replace(
        "../zennav/", f"{REPO_ROOT}/zennav/"
    )
    lines = [ln for ln in text.splitlines() if ln.split(":", 1)[0] not in edits]
    return "\n".join(lines + [f"{k}: {v}" for k, v in edits.items()]) + "\n"


def label(argv: list[str]) -> str:
    """A test id's command part: the command and its flags, no paths."""
    return " ".join(a for a in argv if a == argv[0] or a.startswith("--"))


# (id, the files to write, argv with {name} for the path of a file of the case)
Case = tuple[str, Files, list[str]]

MAP_FILES: list[tuple[str, str, bytes | str | None]] = [
    ("missing", "m.yaml", None),
    ("a directory", "m.yaml", "/"),
    ("empty .yaml", "m.yaml", ""),
    ("empty .map", "m.map", ""),
    ("empty .txt", "m.txt", ""),
    ("garbage .yaml", "m.yaml", garbage_bytes()),
    ("garbage .map", "m.map", garbage_bytes()),
    ("garbage .txt", "m.txt", garbage_bytes()),
    ("unknown suffix", "m.png", "P5\n"),
    ("a list, not a mapping", "m.yaml", "- 1\n- 2\n"),
    ("truncated YAML", "m.yaml", ros_map()[:60]),
    ("negative resolution", "m.yaml", ros_map(resolution="-0.05")),
    ("zero resolution", "m.yaml", ros_map(resolution="0")),
    ("NaN resolution", "m.yaml", ros_map(resolution=".nan")),
    ("inf resolution", "m.yaml", ros_map(resolution=".inf")),
    ("huge resolution", "m.yaml", ros_map(resolution="1.0e+308")),
    ("resolution a string", "m.yaml", ros_map(resolution="fine")),
    ("NaN origin", "m.yaml", ros_map(origin="[.nan, 0, 0]")),
    ("origin of two", "m.yaml", ros_map(origin="[0, 0]")),
    ("a missing image", "m.yaml", ros_map(image="nope.pgm")),
    ("an image of garbage", "m.yaml", ros_map(image="<<g.pgm>>")),
    ("thresholds swapped", "m.yaml", ros_map(occupied_thresh="0.1", free_thresh="0.9")),
    ("threshold NaN", "m.yaml", ros_map(occupied_thresh=".nan")),
    ("unknown mode", "m.yaml", ros_map(mode="fancy")),
    ("movingai truncated", "m.map", "type octile\nheight 4\nwidth 4\nmap\n....\n.."),
    ("movingai huge", "m.map", "type octile\nheight 100000000\nwidth 100000000\nmap\n....\n"),
    ("movingai negative", "m.map", "type octile\nheight -4\nwidth 4\nmap\n"),
    ("ascii ragged", "m.txt", "....\n..\n....\n"),
]


def map_cases() -> list[Case]:
    out: list[Case] = []
    for name, file, content in MAP_FILES:
        files: Files = {file: content}
        if name == "an image of garbage":
            files["g.pgm"] = garbage_bytes()
        out.append(
            (
                f"plan: map {name}",
                files,
                ["plan", "{" + file + "}", "--start", "0,0", "--goal", "1,1"],
            )
        )
        yaml_map = file.endswith(".yaml") or content is None
        if yaml_map:  # map_server's map in a stack config: up --check
            stack = stack_text(map_server="{map: <<" + file + ">>}")
            out.append(
                (
                    f"up: map {name}",
                    {**files, "s.yaml": stack},
                    ["up", "--check", "--config", "{s.yaml}"],
                )
            )
    return out


SCENARIO_FILES: list[tuple[str, bytes | str | None]] = [
    ("missing", None),
    ("a directory", "/"),
    ("empty", ""),
    ("garbage", garbage_bytes()),
    ("a list", "- 1\n"),
    ("truncated", SCENARIO.read_text()[:300]),
    ("negative dt", scenario_text(dt="-0.1")),
    ("zero dt", scenario_text(dt="0")),
    ("NaN dt", scenario_text(dt=".nan")),
    ("huge dt", scenario_text(dt="1.0e+308")),
    ("negative resolution", scenario_text(resolution="-1.0")),
    ("NaN resolution", scenario_text(resolution=".nan")),
    ("huge resolution", scenario_text(resolution="1.0e+308")),
    ("start a string", scenario_text(start="here")),
    ("start NaN", scenario_text(start="[.nan, 1.5]")),
    ("start outside", scenario_text(start="[1.0e+9, 1.5]")),
    ("goal of three", scenario_text(goal="[1, 2, 3]")),
    ("unknown key", scenario_text(speedup="3")),
    ("huge beam count", scenario_text(scanner="{beams: 1000000000000, max_range: 6.0}")),
    ("negative range", scenario_text(scanner="{beams: 36, max_range: -6.0}")),
    ("grid not text", scenario_text(grid="[1, 2]")),
]


def scenario_cases() -> list[Case]:
    out: list[Case] = []
    for name, content in SCENARIO_FILES:
        files: Files = {"sc.yaml": content}
        out.append((f"simulate: scenario {name}", files, ["simulate", "{sc.yaml}"]))
        stack = stack_text(world_sim="{scenario: <<sc.yaml>>}")
        out.append(
            (
                f"up: scenario {name}",
                {**files, "s.yaml": stack},
                ["up", "--check", "--config", "{s.yaml}"],
            )
        )
    return out


CONFIG_FILES: list[tuple[str, bytes | str | None]] = [
    ("missing", None),
    ("a directory", "/"),
    ("empty", ""),
    ("garbage", garbage_bytes()),
    ("a list", "- 1\n"),
    ("a string", "hello\n"),
    ("truncated", stack_text()[:200]),
    ("bad YAML", "namespace: [robot0\n"),
    ("negative timeout", stack_text(timeout="-1")),
    ("NaN timeout", stack_text(timeout=".nan")),
    ("inf timeout", stack_text(timeout=".inf")),
    ("inf ready_timeout", stack_text(ready_timeout=".inf")),
    ("negative ready_timeout", stack_text(ready_timeout="-5")),
    ("bad time base", stack_text(time_base="now")),
    ("bad namespace", stack_text(namespace="'a/b'")),
    ("goal NaN", stack_text(goal="[.nan, 1]")),
    ("goal a string", stack_text(goal="far")),
    ("robot radius negative", stack_text(robot="{radius: -0.3}")),
    ("robot speed NaN", stack_text(robot="{max_speed: .nan}")),
    ("robot speed huge", stack_text(robot="{max_speed: 1.0e+308}")),
    ("bad endpoint", stack_text(endpoints="{up: 'nowhere'}")),
    ("zenoh_config missing", stack_text(zenoh_config="nope.json5")),
    ("zenoh_config garbage", stack_text(zenoh_config="<<z.json5>>")),
]


def config_cases() -> list[Case]:
    out: list[Case] = []
    for name, content in CONFIG_FILES:
        files: Files = {"s.yaml": content, "r.mcap": VALID_MCAP}
        if name == "zenoh_config garbage":
            files["z.json5"] = garbage_bytes()
        runs = [
            ["up", "--check", "--config", "{s.yaml}"],
            ["up", "--config", "{s.yaml}", "--until-goal"],
        ]
        if not name.startswith("zenoh_config"):  # the lockstep runs never open a session
            runs += [
                ["simulate", str(SCENARIO), "--config", "{s.yaml}"],
                ["replay", "{r.mcap}", "--through", "local_planner", "--config", "{s.yaml}"],
            ]
        for argv in runs:
            out.append((f"{label(argv)}: config {name}", files, argv))
    return out


VALID_MCAP = b"<a valid recording>"  # write_files makes these two
TRUNCATED_MCAP = b"<a recording cut in half>"

RECORDING_FILES: list[tuple[str, bytes | str | None]] = [
    ("missing", None),
    ("a directory", "/"),
    ("empty", b""),
    ("garbage", garbage_bytes()),
    ("text", "not a recording\n"),
    ("truncated", TRUNCATED_MCAP),
    ("magic only", b"\x89MCAP0\r\n"),
]


def recording_cases() -> list[Case]:
    out: list[Case] = []
    for name, content in RECORDING_FILES:
        files: Files = {"r.mcap": content}
        for argv in (
            ["info", "{r.mcap}"],
            ["info", "{r.mcap}", "--json"],
            ["view", "{r.mcap}", "--rrd", "{out.rrd}"],
            ["replay", "{r.mcap}"],
            ["replay", "{r.mcap}", "--through", "global_planner"],
        ):
            out.append((f"{label(argv)}: recording {name}", files, argv))
        if name in ("missing", "a directory", "empty", "text"):
            out.append((f"recover: recording {name}", files, ["recover", "{r.mcap}"]))
    return out


# Bad values: (id, argv, the flag the line must name)
BAD_VALUES: list[tuple[str, list[str], str]] = [
    *[
        (f"up --timeout {v}", ["up", "--config", str(STACK), "--timeout", v], "--timeout")
        for v in ("-1", "0", "nan", "inf", "-inf", "soon")
    ],
    *[
        (f"status --timeout {v}", ["status", "--timeout", v], "--timeout")
        for v in ("-1", "nan", "inf", "x")
    ],
    *[
        (f"vehicle --timeout {v}", ["vehicle", "--timeout", v], "--timeout")
        for v in ("-1", "nan", "inf")
    ],
    *[
        (f"goal --timeout {v}", ["goal", "1", "2", "--timeout", v], "--timeout")
        for v in ("-1", "nan", "inf")
    ],
    *[(f"goal x {v}", ["goal", "--", v, "2"], "x") for v in ("nan", "inf", "-inf", "east")],
    *[(f"goal y {v}", ["goal", "1", v], "y") for v in ("nan", "inf")],
    *[(f"goal --yaw {v}", ["goal", "1", "2", "--yaw", v], "--yaw") for v in ("nan", "inf")],
    *[
        (f"record --duration {v}", ["record", "--duration", v], "--duration")
        for v in ("-1", "0", "nan", "inf")
    ],
    *[
        (f"replay --rate {v}", ["replay", "{r.mcap}", "--rate", v], "--rate")
        for v in ("0", "-1", "nan", "inf")
    ],
    *[
        (f"replay --wait {v}", ["replay", "{r.mcap}", "--wait", v], "--wait")
        for v in ("-1", "nan", "inf")
    ],
    ("replay --through unknown", ["replay", "{r.mcap}", "--through", "world_sim"], "--through"),
    (
        "replay --set bad",
        ["replay", "{r.mcap}", "--through", "local_planner", "--set", "nokey"],
        "--set",
    ),
    (
        "replay --set unknown key",
        ["replay", "{r.mcap}", "--through", "local_planner", "--set", "local_planner.nope=1"],
        "local_planner",
    ),
    (
        "replay --set NaN",
        [
            "replay",
            "{r.mcap}",
            "--through",
            "local_planner",
            "--set",
            "local_planner.pose_max_age=nan",
        ],
        "pose_max_age",
    ),
    ("status --robot bad", ["status", "--robot", "a/b"], "robot"),
    ("status --connect bad", ["status", "--connect", "nowhere"], "nowhere"),
    ("experiment unknown", ["experiment", "table9"], "table9"),
    ("bench unknown", ["bench", "everything"], "everything"),
    (
        "plan --algorithm unknown",
        ["plan", str(MAP_YAML), "--start", "0,0", "--algorithm", "dijkstra"],
        "--algorithm",
    ),
    ("plan --start bad", ["plan", str(MAP_YAML), "--start", "here"], "--start"),
    ("plan --start NaN", ["plan", str(MAP_YAML), "--start", "nan,0"], "--start"),
    (
        "plan --weight NaN",
        ["plan", str(MAP_YAML), "--start", "0,0", "--goal", "5,5", "--weight", "nan"],
        "--weight",
    ),
    (
        "plan --weight negative",
        ["plan", str(MAP_YAML), "--start", "0,0", "--goal", "5,5", "--weight", "-1"],
        "--weight",
    ),
    (
        "plan --repeat 0",
        ["plan", str(MAP_YAML), "--start", "0,0", "--goal", "5,5", "--repeat", "0"],
        "--repeat",
    ),
    (
        "simulate --planner unknown",
        ["simulate", str(SCENARIO), "--planner", "teleport"],
        "--planner",
    ),
    ("simulate --seed -1", ["simulate", str(SCENARIO), "--seed", "-1"], "--seed"),
    ("unknown command", ["fly"], "fly"),
    ("unknown flag", ["up", "--speed", "3"], "--speed"),
    *[
        (f"up --robots {v}", ["up", "--config", str(STACK), "--robots", v], "--robots")
        for v in ("0", "-2", "65", "two")
    ],
    *[
        (f"up --ready-timeout {v}", ["up", "--check", "--ready-timeout", v], "ready_timeout")
        for v in ("0", "nan", "-5")
    ],
    ("up --robots with --goal", ["up", "--robots", "2", "--goal", "5", "5"], "--robots"),
    ("up --router not an endpoint", ["up", "--check", "--router", "here"], "router"),
    ("router --listen not an endpoint", ["router", "--listen", "7447"], "--listen"),
    ("up --start of two numbers", ["up", "--start", "1", "2"], "--start"),
]


def write_files(tmp_path: Path, files: Files) -> None:
    for name, content in files.items():
        path = tmp_path / name
        if content is None:
            continue
        if content == "/":
            path.mkdir()
        elif content in (VALID_MCAP, TRUNCATED_MCAP):
            data = valid_mcap(tmp_path / f"_{name}")
            path.write_bytes(data if content == VALID_MCAP else data[: len(data) // 2])
        elif isinstance(content, bytes):
            path.write_bytes(content)
        else:
            # <<name>>: the path of another file of the case
            path.write_text(re.sub(r"<<([^>]+)>>", lambda m: str(tmp_path / m[1]), content))


def expand(tmp_path: Path, argv: list[str]) -> list[str]:
    out = []
    for a in argv:
        if a.startswith("{") and a.endswith("}"):
            a = str(tmp_path / a[1:-1])
        out.append(a)
    return out


def one_line_exit_2(capsys: pytest.CaptureFixture[str], argv: list[str]) -> str:
    code = cli.main(argv)
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert code == 2, (code, captured.err[-2000:])
    assert len(lines) == 1, captured.err[-2000:]
    assert lines[0].startswith("zennav: error: "), lines[0]
    assert "Traceback" not in captured.err
    return lines[0]


FILE_CASES = map_cases() + scenario_cases() + config_cases() + recording_cases()


@pytest.mark.parametrize(
    ("files", "argv"), [c[1:] for c in FILE_CASES], ids=[c[0] for c in FILE_CASES]
)
@pytest.mark.usefixtures("nothing_starts")
def test_a_bad_file_is_one_line_naming_it_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], files: Files, argv: list[str]
) -> None:
    write_files(tmp_path, files)
    line = one_line_exit_2(capsys, expand(tmp_path, argv))
    bad = [n for n in files if n != "r.mcap" or "r.mcap" in " ".join(argv[:2])]
    assert any(str(tmp_path / n) in line or n in line for n in bad), line


@pytest.mark.parametrize(
    ("argv", "flag"), [c[1:] for c in BAD_VALUES], ids=[c[0] for c in BAD_VALUES]
)
@pytest.mark.usefixtures("nothing_starts")
def test_a_bad_value_is_one_line_naming_the_flag_and_exit_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], flag: str
) -> None:
    write_files(tmp_path, {"r.mcap": VALID_MCAP})
    line = one_line_exit_2(capsys, expand(tmp_path, argv))
    assert flag in line, line


@pytest.mark.parametrize(
    "argv",
    [
        ["up", "--timeout", "nan"],
        ["info", "/nonexistent/r.mcap"],
        ["simulate", "/nonexistent/scenario.yaml"],
    ],
)
def test_as_a_user_runs_it(argv: list[str]) -> None:
    """The same through ``python -m zennav``: stderr holds the one line and nothing else."""
    run: Callable[..., Any] = subprocess.run
    r = run(
        [sys.executable, "-m", "zennav", *argv],
        capture_output=True,
        text=True,
        cwd=REPO_ROOT,
        timeout=60,
    )
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert r.stderr.startswith("zennav: error: ")
