"""`zennav experiment table1`: the paper's Table 1 claims, checked again by re-planning."""

from __future__ import annotations

import contextlib
import csv
import io
import itertools
import json
import math
from pathlib import Path
from typing import Any

import pytest

from common.maps import generate_paper_map, parse_ascii_grid
from services.global_planner.planner import IMPROVED, TRADITIONAL, GridPlanner
from zennav.cli import main
from zennav.lab.experiments import table1

# The paper's Table 1: nodes saved by the improved A* [%] per map.
PAPER_SAVING = {"20x20": 42.14, "30x30": 56.68, "45x45": 65.16}
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


@pytest.fixture(scope="module")
def experiment(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any], str]:
    """Run once, in-process (capsys is per test, so the streams are redirected here)."""
    out = tmp_path_factory.mktemp("table1")
    stdout, stderr = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(stdout), contextlib.redirect_stderr(stderr):
        code = main(["experiment", "table1", "--out", str(out), "--json"])
    assert code == 0, stderr.getvalue()
    lines = stdout.getvalue().splitlines()
    assert len(lines) == 1, stdout.getvalue()  # one JSON object; progress went to stderr
    return out, json.loads(lines[0]), stderr.getvalue()


def maps_of(doc: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return {m["name"]: m for m in doc["maps"]}


def count_turns(points: list[list[int]]) -> int:
    """Direction changes along a polyline, written out independently (repeats skipped)."""
    dirs = []
    for a, b in itertools.pairwise(points):
        d = (b[0] - a[0], b[1] - a[1])
        if d != (0, 0):
            g = math.gcd(*d)
            dirs.append((d[0] // g, d[1] // g))
    return sum(1 for u, v in itertools.pairwise(dirs) if u != v)


def polyline(points: list[list[int]]) -> float:
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))


def test_three_maps_of_the_paper(experiment: tuple[Path, dict[str, Any], str]) -> None:
    _, doc, stderr = experiment
    assert [m["name"] for m in doc["maps"]] == ["20x20", "30x30", "45x45"]
    for m in doc["maps"]:
        n = int(m["name"].split("x")[0])
        grid = m["grid"]
        assert len(grid) == n
        assert all(len(row) == n for row in grid)
        assert set("".join(grid)) <= {".", "@"}
        blocked = sum(row.count("@") for row in grid)
        assert m["obstacle_rate"] == round(blocked / n**2, 6)
        assert 0.15 <= m["obstacle_rate"] <= 0.40
        # start near the bottom-left corner, goal near the top-right
        (sx, sy), (gx, gy) = m["start"], m["goal"]
        assert sx <= 2
        assert sy >= n - 3
        assert gx >= n - 3
        assert gy <= 2
        assert grid[sy][sx] == "."
        assert grid[gy][gx] == "."
    assert stderr.splitlines() == [f"table1: {n} done" for n in PAPER_SAVING]


@pytest.mark.parametrize("name", list(PAPER_SAVING))
def test_paper_claims_hold(experiment: tuple[Path, dict[str, Any], str], name: str) -> None:
    m = maps_of(experiment[1])[name]
    t, i = m["traditional"], m["improved"]
    saved = 100.0 * (1.0 - i["expanded"] / t["expanded"])
    assert saved >= PAPER_SAVING[name], (t["expanded"], i["expanded"])
    assert i["turns"] <= t["turns"]
    assert i["length"] <= t["length"]


@pytest.mark.parametrize("name", list(PAPER_SAVING))
def test_numbers_reproduce_when_replanned(
    experiment: tuple[Path, dict[str, Any], str], name: str
) -> None:
    m = maps_of(experiment[1])[name]
    planner = GridPlanner(parse_ascii_grid("\n".join(m["grid"])).grid)
    start, goal = tuple(m["start"]), tuple(m["goal"])
    trad = planner.plan(start, goal, TRADITIONAL)
    impr = planner.plan(start, goal, IMPROVED)
    assert trad.expanded == m["traditional"]["expanded"]
    assert impr.expanded == m["improved"]["expanded"]
    assert trad.path.tolist() == m["traditional"]["path"]
    assert impr.key_points.tolist() == m["improved"]["key_points"]
    assert trad.turns == m["traditional"]["turns"]
    assert impr.turns == m["improved"]["turns"]
    assert round(trad.length, 6) == m["traditional"]["length"]
    assert round(impr.length, 6) == m["improved"]["length"]


@pytest.mark.parametrize("name", list(PAPER_SAVING))
def test_reported_paths_are_consistent(
    experiment: tuple[Path, dict[str, Any], str], name: str
) -> None:
    m = maps_of(experiment[1])[name]
    grid = m["grid"]
    path = m["traditional"]["path"]
    kp = m["improved"]["key_points"]
    for pts in (path, kp):
        assert pts[0] == m["start"]
        assert pts[-1] == m["goal"]
        assert all(grid[y][x] == "." for x, y in pts)
    assert all(max(abs(b[0] - a[0]), abs(b[1] - a[1])) == 1 for a, b in itertools.pairwise(path))
    assert m["traditional"]["length"] == pytest.approx(polyline(path), abs=1e-6)
    assert m["improved"]["length"] == pytest.approx(polyline(kp), abs=1e-6)
    assert m["traditional"]["turns"] == count_turns(path)
    assert m["improved"]["turns"] == count_turns(kp)


def test_files_are_written(experiment: tuple[Path, dict[str, Any], str]) -> None:
    out, doc, _ = experiment
    for name in ("table1.md", "table1.csv", "figure5.png"):
        assert (out / name).is_file(), name
    assert (out / "figure5.png").read_bytes()[:8] == PNG_SIGNATURE

    with (out / "table1.csv").open(newline="") as f:
        rows = list(csv.reader(f))
    assert rows[0] == [
        "map",
        "obstacle_rate",
        "seed",
        "algorithm",
        "path_length_m",
        "nodes_expanded",
        "turns",
        "nodes_saved_pct",
        "paper_saved_pct",
    ]
    data = rows[1:]
    assert len(data) == 6
    assert [(r[0], r[3]) for r in data] == [
        (n, a) for n in PAPER_SAVING for a in ("traditional", "improved")
    ]
    by_name = maps_of(doc)
    for r in data:
        m = by_name[r[0]]
        res = m[r[3]]
        assert int(r[5]) == res["expanded"]
        assert int(r[6]) == res["turns"]
        assert float(r[4]) == pytest.approx(res["length"], abs=5e-5)
        assert int(r[2]) == m["seed"]
        if r[3] == "improved":
            saved = 100 * (1 - m["improved"]["expanded"] / m["traditional"]["expanded"])
            assert r[7] == f"{saved:.2f}"
            assert r[8] == f"{PAPER_SAVING[r[0]]:.2f}"
        else:
            assert r[7:] == ["", ""]

    md = (out / "table1.md").read_text().splitlines()
    assert len(md) == 2 + 6
    assert all(line.startswith("|") and line.endswith("|") for line in md)


def meets_claims(size: int, rate: float, seed: int, paper: float) -> bool:
    m = generate_paper_map(size, rate, seed)
    planner = GridPlanner(m.grid)
    t = planner.plan(m.start, m.goal, TRADITIONAL)
    i = planner.plan(m.start, m.goal, IMPROVED)
    saved = 100.0 * (1.0 - i.expanded / t.expanded)
    return saved >= paper and i.turns <= t.turns and i.length <= t.length


@pytest.mark.parametrize("spec", table1.MAPS, ids=[s.name for s in table1.MAPS])
def test_each_seed_is_the_first_that_meets_the_claims(spec: table1.MapSpec) -> None:
    # The module's docstring: "the first of 0..99 whose map meets all three of the paper's claims"
    assert spec.paper_reduction == PAPER_SAVING[spec.name]
    assert meets_claims(spec.size, spec.obstacle_rate, spec.seed, spec.paper_reduction)
    for seed in range(spec.seed):
        assert not meets_claims(spec.size, spec.obstacle_rate, seed, spec.paper_reduction), seed


def test_out_is_a_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    target = tmp_path / "taken"
    target.write_text("not a folder")
    assert main(["experiment", "table1", "--out", str(target)]) == 2
    out, err = capsys.readouterr()
    assert out == ""
    last = err.splitlines()[-1]
    assert last.startswith("zennav: error: ")
    assert "taken" in last
    assert "Traceback" not in err
