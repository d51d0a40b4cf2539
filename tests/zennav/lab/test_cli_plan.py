"""`zennav plan`: the JSON contract (in-process) and the error contract (a real process)."""

from __future__ import annotations

import itertools
import json
import math
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from PIL import Image

from common.maps import parse_ascii_grid, save_ros_map
from zennav.cli import main

SQRT2 = math.sqrt(2.0)
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
NO_CUT = 6 + 2 * SQRT2  # see ROWS
CUT = 2 + 4 * SQRT2

# A wall across row 2 with a two-cell gap at (3,2)-(4,2); the cell (5,0) is walled in, even
# diagonally. From (0,0) to (0,4): without corner cutting the gap is entered and left
# straight, (0,0)->(3,1)->(3,2)->(3,3)->(0,4) = 6 + 2 sqrt 2; with corner cutting the path
# slips diagonally past (2,2) twice, (0,0)->(1,0)->(3,2)->(1,4)->(0,4) = 2 + 4 sqrt 2.
ROWS = [
    "....@.",
    "....@@",
    "@@@..@",
    "......",
    "......",
]
FOUND_KEYS = {
    "start",
    "goal",
    "found",
    "raw_length",
    "length",
    "expanded",
    "generated",
    "turns",
    "plan_ms",
    "weight",
    "obstacle_rate",
    "path",
    "key_points",
}
FAILED_KEYS = {
    "start",
    "goal",
    "found",
    "error",
    "status",
    "raw_length",
    "length",
    "expanded",
    "generated",
    "turns",
    "plan_ms",
    "weight",
    "obstacle_rate",
    "path",
    "key_points",
}


def write_map(tmp_path: Path, rows: list[str] = ROWS, name: str = "m.map") -> Path:
    path = tmp_path / name
    header = f"type octile\nheight {len(rows)}\nwidth {len(rows[0])}\nmap\n"
    path.write_text(header + "\n".join(rows) + "\n")
    return path


def write_scen(
    tmp_path: Path, queries: list[tuple[int, int, int, int, str]], size: tuple[int, int]
) -> Path:
    path = tmp_path / "m.map.scen"
    lines = ["version 1"]
    for sx, sy, gx, gy, length in queries:
        lines.append(
            "\t".join(
                [
                    "0",
                    "m.map",
                    str(size[0]),
                    str(size[1]),
                    str(sx),
                    str(sy),
                    str(gx),
                    str(gy),
                    length,
                ]
            )
        )
    path.write_text("\n".join(lines) + "\n")
    return path


def run_json(capsys: pytest.CaptureFixture[str], *args: str) -> list[dict[str, Any]]:
    code = main(["plan", *args, "--json"])
    out, err = capsys.readouterr()
    assert code == 0, err
    lines = out.splitlines()
    assert len(lines) == 1, out  # exactly one JSON object, nothing else on stdout
    doc = json.loads(lines[0])
    assert list(doc) == ["results"]
    results: list[dict[str, Any]] = doc["results"]
    return results


def turning_points(path: list[list[int]]) -> list[list[int]]:
    out = [path[0]]
    for a, b, c in zip(path, path[1:], path[2:], strict=False):
        if (b[0] - a[0], b[1] - a[1]) != (c[0] - b[0], c[1] - b[1]):
            out.append(b)
    return [*out, path[-1]] if len(path) > 1 else out


def cell_cost(path: list[list[int]]) -> float:
    diag = sum(1 for a, b in itertools.pairwise(path) if a[0] != b[0] and a[1] != b[1])
    return len(path) - 1 - diag + diag * SQRT2


def check_found(e: dict[str, Any], start: list[int], goal: list[int]) -> None:
    assert set(e) == FOUND_KEYS
    assert e["found"] is True
    assert (e["start"], e["goal"]) == (start, goal)
    assert e["path"][0] == start
    assert e["path"][-1] == goal
    assert e["key_points"][0] == start
    assert e["key_points"][-1] == goal
    for name in ("expanded", "generated", "turns"):
        assert isinstance(e[name], int)
    assert e["generated"] >= e["expanded"] >= len(e["path"])
    assert isinstance(e["plan_ms"], float)
    assert e["plan_ms"] >= 0.0
    assert e["raw_length"] == round(cell_cost(e["path"]), 6)
    assert e["length"] <= e["raw_length"]
    for x, y in e["path"]:
        assert ROWS[y][x] == "."


# --- the JSON contract ------------------------------------------------------------------------


def test_plan_json_improved(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = run_json(capsys, str(write_map(tmp_path)), "--start", "0,0", "--goal", "0,4")
    assert len(results) == 1
    e = results[0]
    check_found(e, [0, 0], [0, 4])
    assert e["obstacle_rate"] == 0.2  # the 1 x 5 column x = 0 holds one blocked cell, (0,2)
    assert e["weight"] == round(1 + 1 / (1 + math.exp(0.2)), 6)
    # weighted A*: between the no-corner-cutting optimum and weight x that
    assert NO_CUT - 1e-6 <= e["raw_length"] <= e["weight"] * NO_CUT + 1e-6
    for x, y in e["key_points"]:
        assert ROWS[y][x] == "."


def test_plan_json_astar_key_points_are_turning_points(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    m = str(write_map(tmp_path))
    e = run_json(capsys, m, "--start", "0,0", "--goal", "0,4", "--algorithm", "astar")[0]
    check_found(e, [0, 0], [0, 4])
    assert e["key_points"] == turning_points(e["path"])
    assert e["length"] == e["raw_length"]
    assert e["weight"] == 1.0
    assert e["turns"] == len(e["key_points"]) - 2
    assert e["raw_length"] == round(CUT, 6)
    assert [2, 1] in e["path"]
    assert [3, 2] in e["path"]  # diagonally past the blocked (2, 2)


def test_plan_json_overrides(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = str(write_map(tmp_path))
    args = ["--start", "0,0", "--goal", "0,4", "--algorithm", "astar"]
    e = run_json(capsys, m, *args, "--diagonal", "no-corner-cutting", "--weight", "2")[0]
    assert e["weight"] == 2.0
    assert e["key_points"] == turning_points(e["path"])
    exact = run_json(capsys, m, *args, "--diagonal", "no-corner-cutting", "--heuristic", "octile")
    assert exact[0]["raw_length"] == round(NO_CUT, 6)
    paper = run_json(capsys, m, *args, "--weight", "paper")[0]
    assert paper["weight"] == round(1 + 1 / (1 + math.exp(paper["obstacle_rate"])), 6)


def test_plan_scen_runs_every_query(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = write_map(tmp_path)
    queries = [
        (0, 0, 0, 4, "8.82843"),
        (5, 4, 0, 4, "5"),
        (3, 0, 3, 1, "1"),
        (0, 0, 5, 0, "0"),  # into the walled-in pocket: no path
    ]
    scen = write_scen(tmp_path, queries, (6, 5))
    results = run_json(capsys, str(m), "--scen", str(scen))
    assert [(r["start"], r["goal"]) for r in results] == [
        ([sx, sy], [gx, gy]) for sx, sy, gx, gy, _ in queries
    ]
    assert [r["found"] for r in results] == [True, True, True, False]
    assert results[1]["raw_length"] == 5.0
    assert results[2]["raw_length"] == 1.0
    assert results[3]["status"] == "no_path"


def test_plan_no_path(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    results = run_json(capsys, str(write_map(tmp_path)), "--start", "0,0", "--goal", "5,0")
    e = results[0]
    assert set(e) == FAILED_KEYS
    assert e["found"] is False
    assert e["status"] == "no_path"
    assert isinstance(e["error"], str)
    assert e["error"].startswith("no path from (0, 0) to (5, 0) (")
    # walled in even diagonally: corner cutting does not help
    astar = run_json(
        capsys, str(tmp_path / "m.map"), "--start", "0,0", "--goal", "5,0", "--algorithm", "astar"
    )
    assert astar[0]["status"] == "no_path"
    assert e["path"] == []
    assert e["key_points"] == []
    for name in ("raw_length", "length", "expanded", "generated", "turns", "plan_ms"):
        assert e[name] is None


@pytest.mark.parametrize(
    ("start", "goal", "status", "error"),
    [
        ("0,2", "0,4", "start_blocked", "start (0, 2) is blocked"),
        ("9,9", "0,4", "start_blocked", "start (9, 9) is off the map"),
        ("-1,0", "0,4", "start_blocked", "start (-1, 0) is off the map"),
        ("0,0", "4,0", "goal_blocked", "goal (4, 0) is blocked"),
        ("0,0", "0,5", "goal_blocked", "goal (0, 5) is off the map"),
    ],
)
def test_plan_blocked_ends_are_results_not_errors(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    start: str,
    goal: str,
    status: str,
    error: str,
) -> None:
    # `--start=-1,0`: argparse would read a separate "-1,0" as an option
    e = run_json(capsys, str(write_map(tmp_path)), f"--start={start}", f"--goal={goal}")[0]
    assert e["found"] is False
    assert (e["status"], e["error"]) == (status, error)


def test_plan_repeat(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = str(write_map(tmp_path))
    once = run_json(capsys, m, "--start", "0,0", "--goal", "0,4")[0]
    thrice = run_json(capsys, m, "--start", "0,0", "--goal", "0,4", "--repeat", "3")[0]
    for key in FOUND_KEYS - {"plan_ms"}:
        assert thrice[key] == once[key], key


def test_plan_png(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pics" / "out.png"
    m = str(write_map(tmp_path))
    run_json(capsys, m, "--start", "0,0", "--goal", "0,4", "--png", str(out))
    assert out.read_bytes()[:8] == PNG_SIGNATURE
    with Image.open(out) as im:
        assert im.format == "PNG"
        w, h = im.size
    assert 300 <= w <= 3000
    assert 300 <= h <= 3000
    # a failed first query still draws the map
    failed = tmp_path / "nopath.png"
    run_json(capsys, m, "--start", "0,0", "--goal", "5,0", "--png", str(failed))
    assert failed.read_bytes()[:8] == PNG_SIGNATURE


def test_plan_table_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    m = str(write_map(tmp_path))
    assert main(["plan", m, "--start", "0,0", "--goal", "0,4"]) == 0
    out = capsys.readouterr().out.splitlines()
    assert (
        out[0]
        == "diagonal=no-corner-cutting heuristic=euclidean weight=paper remove_redundant=True"
    )
    assert out[1].split() == [
        "start",
        "goal",
        "raw_length[m]",
        "length[m]",
        "expanded",
        "generated",
        "turns",
        "plan_ms",
    ]
    (e,) = run_json(capsys, m, "--start", "0,0", "--goal", "0,4")
    assert out[2].split() == [
        "0,0",
        "0,4",
        f"{e['raw_length']:.3f}",
        f"{e['length']:.3f}",
        str(e["expanded"]),
        str(e["generated"]),
        str(e["turns"]),
        out[2].split()[-1],
    ]
    assert len(out) == 3
    assert main(["plan", m, "--start", "0,0", "--goal", "5,0"]) == 0
    assert "no path: no path from (0, 0) to (5, 0)" in capsys.readouterr().out


@pytest.mark.parametrize("kind", ["txt", "yaml"])
def test_plan_other_map_formats(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], kind: str
) -> None:
    reference = run_json(capsys, str(write_map(tmp_path)), "--start", "0,0", "--goal", "0,4")[0]
    if kind == "txt":
        path = tmp_path / "m.txt"
        path.write_text("; an ASCII map\n" + "\n".join(r.replace("@", "#") for r in ROWS) + "\n")
    else:
        path = tmp_path / "m.yaml"
        save_ros_map(parse_ascii_grid("\n".join(ROWS)).grid, path)
        assert (tmp_path / "m.pgm").is_file()
    e = run_json(capsys, str(path), "--start", "0,0", "--goal", "0,4")[0]
    for key in FOUND_KEYS - {"plan_ms"}:
        assert e[key] == reference[key], key


def test_plan_ros_resolution_scales_lengths(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "fine.yaml"
    save_ros_map(parse_ascii_grid("\n".join(ROWS), resolution=0.05).grid, path)
    e = run_json(capsys, str(path), "--start", "0,0", "--goal", "0,4", "--algorithm", "astar")[0]
    assert e["raw_length"] == round(0.05 * CUT, 6)


# --- the error contract, in-process -----------------------------------------------------------


def one_error_line(err: str) -> str:
    lines = err.splitlines()
    assert len(lines) == 1, err
    assert "Traceback" not in err
    assert lines[0].startswith("zennav: error: ")
    return lines[0]


@pytest.mark.parametrize(
    "args",
    [
        ["--start", "0,0"],  # no --goal
        ["--start", "0,0", "--goal", "1"],
        ["--start", "a,b", "--goal", "0,4"],
        ["--start", "0,0", "--goal", "0,4", "--algorithm", "dijkstra"],
        ["--start", "0,0", "--goal", "0,4", "--weight", "0.5"],
        ["--start", "0,0", "--goal", "0,4", "--weight", "inf"],
        ["--start", "0,0", "--goal", "0,4", "--repeat", "0"],
        ["--start", "0,0", "--goal", "0,4", "--diagonal", "sideways"],
        [],  # neither --start nor --scen
    ],
)
def test_bad_arguments_in_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], args: list[str]
) -> None:
    assert main(["plan", str(write_map(tmp_path)), *args]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    one_error_line(err)


def test_scen_for_another_map_size_in_process(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scen = write_scen(tmp_path, [(0, 0, 1, 1, "1.41421")], (7, 5))
    assert main(["plan", str(write_map(tmp_path)), "--scen", str(scen)]) == 2
    line = one_error_line(capsys.readouterr().err)
    assert "m.map.scen" in line
    assert "7x5" in line
    assert "6x5" in line


# --- the error contract, as a process ---------------------------------------------------------


def zennav(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "zennav.cli", *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def check_process_error(p: subprocess.CompletedProcess[str], *needles: str) -> None:
    assert p.returncode == 2, p.stderr
    assert p.stdout == ""
    assert "Traceback" not in p.stderr
    line = one_error_line(p.stderr)
    for needle in needles:
        assert needle in line, line


def test_process_bad_map_path(tmp_path: Path) -> None:
    p = zennav(
        "plan", str(tmp_path / "missing.map"), "--start", "0,0", "--goal", "1,1", cwd=tmp_path
    )
    check_process_error(p, "missing.map", "no such map file")


def test_process_malformed_map(tmp_path: Path) -> None:
    bad = tmp_path / "bad.map"
    bad.write_text("type octile\nheigth 5\nwidth 6\nmap\n" + "\n".join(ROWS) + "\n")
    p = zennav("plan", str(bad), "--start", "0,0", "--goal", "1,1", cwd=tmp_path)
    check_process_error(p, f"{bad}:2:", "expected 'height N'")


def test_process_malformed_scen(tmp_path: Path) -> None:
    scen = tmp_path / "bad.scen"
    scen.write_text("version 1\n0\tm.map\t6\t5\t0\t0\t0\t4\t9.8\n0\tm.map\t6\t5\t0\t0\n")
    p = zennav("plan", str(write_map(tmp_path)), "--scen", str(scen), cwd=tmp_path)
    check_process_error(p, f"{scen}:3:")


def test_process_bad_start(tmp_path: Path) -> None:
    p = zennav("plan", str(write_map(tmp_path)), "--start", "0;0", "--goal", "1,1", cwd=tmp_path)
    check_process_error(p, "--start", "'0;0'")


def test_process_unknown_algorithm(tmp_path: Path) -> None:
    m = str(write_map(tmp_path))
    p = zennav(
        "plan", m, "--start", "0,0", "--goal", "1,1", "--algorithm", "dijkstra", cwd=tmp_path
    )
    check_process_error(p, "--algorithm", "dijkstra")


def test_process_scen_for_another_map_size(tmp_path: Path) -> None:
    # A CliError raised by a subcommand, not by argparse: under `-m`, cli.py runs as __main__,
    # so this checks that main() catches the class the subcommands raise.
    scen = write_scen(tmp_path, [(0, 0, 1, 1, "1.41421")], (7, 5))
    p = zennav("plan", str(write_map(tmp_path)), "--scen", str(scen), cwd=tmp_path)
    check_process_error(p, "m.map.scen", "7x5")


def test_process_start_without_goal(tmp_path: Path) -> None:
    p = zennav("plan", str(write_map(tmp_path)), "--start", "0,0", cwd=tmp_path)
    check_process_error(p, "--start needs --goal")


def test_process_success_prints_one_json_line(tmp_path: Path) -> None:
    p = zennav(
        "plan",
        str(write_map(tmp_path)),
        "--start",
        "0,0",
        "--goal",
        "0,4",
        "--algorithm",
        "astar",
        "--json",
        cwd=tmp_path,
    )
    assert p.returncode == 0, p.stderr
    assert p.stderr == ""
    (line,) = p.stdout.splitlines()
    assert json.loads(line)["results"][0]["raw_length"] == round(CUT, 6)


def test_entry_point_main_reports_a_scen_size_mismatch(tmp_path: Path) -> None:
    # What the `zennav` console script runs (zennav.cli imported, not run as __main__).
    scen = write_scen(tmp_path, [(0, 0, 1, 1, "1.41421")], (7, 5))
    code = "import sys; from zennav.cli import main; sys.exit(main())"
    p = subprocess.run(
        [sys.executable, "-c", code, "plan", str(write_map(tmp_path)), "--scen", str(scen)],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    check_process_error(p, "m.map.scen", "7x5")


@pytest.mark.parametrize(
    ("where", "needle"),
    [("afile/out.png", "afile"), ("out.xyz", "out.xyz"), ("out.jpg", "out.jpg")],
)
def test_unwritable_png(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], where: str, needle: str
) -> None:
    (tmp_path / "afile").write_text("a file, not a folder")
    m = str(write_map(tmp_path))
    code = main(["plan", m, "--start", "0,0", "--goal", "0,4", "--png", str(tmp_path / where)])
    assert code == 2
    out, err = capsys.readouterr()
    assert out == ""
    assert needle in one_error_line(err)


def test_plan_many_queries_keep_stdout_clean(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Over 20 queries the progress report switches on; it goes to stderr, never stdout.
    scen = write_scen(tmp_path, [(0, 0, 0, 4, "8.82843")] * 25, (6, 5))
    assert main(["plan", str(write_map(tmp_path)), "--scen", str(scen), "--json"]) == 0
    out, err = capsys.readouterr()
    (line,) = out.splitlines()
    results = json.loads(line)["results"]
    assert len(results) == 25
    assert all(r == {**results[0], "plan_ms": r["plan_ms"]} for r in results)
    assert err.splitlines()[-1].startswith("plan: 25/25")
