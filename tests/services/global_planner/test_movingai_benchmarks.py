"""The planner against the Moving AI benchmarks' published optimal lengths (../shared).

Traditional A* with the benchmarks' own rules (8-connected, sqrt(2) diagonals, no corner
cutting), the octile heuristic and weight 1 must reproduce every sampled ``optimal_length``.

How close is "reproduce"? A printed length is only as exact as its last digit, so the
tolerance is half a unit in that digit, plus a small relative term, because the printed
values are not always the correctly rounded exact sums a + b sqrt(2):

* ``rooms/8room_000``: 14 of 1940 lengths differ from the exact octile sum by 0.000502, just
  over the 0.0005 of rounding; the generator seems to have summed in single precision
  (float32 carries ~7 significant digits, so a ~300-cell sum drifts by ~1e-5 relatively at
  worst, ~2e-6 in practice). ``random512-10-0`` (6 of 1670) and ``lak303d`` (3 of 1060) do the
  same.
* ``cities/Berlin_0_256`` prints 8 decimals but its values sit ~1.5e-10 x length below the
  exact sums (sqrt(2) taken as 1.41421356), i.e. up to ~7e-8 away, far beyond 5e-9.

So: tolerance = 0.5 * 10**-decimals + 2e-6 * optimal_length, where ``decimals`` is what the
field carries. The version-1 files are written with C's %g (6 significant digits), which drops
trailing zeros: "7" there means 7.00000 and "123.45" means 123.450, so a field carries
max(printed decimals, 6 - integer digits). Files with a fixed number of decimals (the legacy
"version 1.0" file: 2, Berlin: 8) carry what they print. Each file is checked to be one kind.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt
import pytest

from common.maps import Scenario, load_movingai_map, load_scenarios
from services.global_planner import smoothing
from services.global_planner.planner import (
    IMPROVED,
    Diagonal,
    GridPlan,
    GridPlanner,
    Heuristic,
    PlannerOptions,
)

# The ten maps of ../shared/benchmarks/movingai/PROVENANCE.md.
MAPS = [
    "bg512/AR0011SR.map",
    "cities/map/Berlin_0_256.map",
    "da2/ht_store.map",
    "da2/lt_backalley_n.map",
    "dao/arena.map",
    "dao/den312d.map",
    "dao/lak303d.map",
    "mazes/maze512-1-0.map",
    "random/random512-10-0.map",
    "rooms/8room_000.map",
]
SAMPLE = 25  # scenarios per map, spread evenly over the file's lengths, shortest and longest
BENCHMARK_RULES = PlannerOptions(
    diagonal=Diagonal.NO_CORNER_CUTTING,
    heuristic=Heuristic.OCTILE,
    weight=1.0,
    remove_redundant=False,
)
Contacts = Callable[[npt.NDArray[np.bool_], npt.ArrayLike], set[tuple[int, int]]]  # conftest


def length_fields(scen: Path) -> list[str]:
    """The optimal_length text of every scenario line, as printed."""
    lines = scen.read_text(encoding="latin-1").splitlines()
    return [ln.split()[-1] for ln in lines[1:] if ln.strip()]


def carried_decimals(fields: list[str]) -> list[int]:
    """Decimals each field carries (see the module docstring); asserts the file's format."""
    printed = [len(f.partition(".")[2]) for f in fields]
    if len(set(printed)) == 1 and printed[0] > 0:  # fixed point, e.g. %.2f or %.8f
        assert all(f"{float(f):.{d}f}" == f for f, d in zip(fields, printed, strict=True))
        return printed
    assert all(f"{float(f):.6g}" == f for f in fields), "neither fixed point nor %g"
    return [
        max(d, 6 - len(f.partition(".")[0].lstrip("0")))
        for f, d in zip(fields, printed, strict=True)
    ]


def tolerance(decimals: int, optimal_length: float) -> float:
    return 0.5 * 10.0**-decimals + 2e-6 * optimal_length


def test_the_tolerance_rule() -> None:
    assert carried_decimals(["7", "7.65685", "123.45", "4787", "0.5"]) == [5, 5, 3, 2, 6]
    assert carried_decimals(["244.95", "1.00"]) == [2, 2]
    assert carried_decimals(["3.00000000", "1.41421356"]) == [8, 8]
    # 8room_000's worst case: 0.000502 off at a 3-decimal, ~250-cell length still passes
    assert 0.000502 > 0.0005
    assert tolerance(3, 250.0) >= 0.000502


@dataclass
class MapSample:
    name: str
    blocked: npt.NDArray[np.bool_]
    planner: GridPlanner
    scenarios: list[Scenario]
    decimals: list[int]


_cache: dict[str, MapSample] = {}


def sample_of(movingai_dir: Path, rel: str) -> MapSample:
    if rel in _cache:
        return _cache[rel]
    map_path = movingai_dir / rel
    scen_path = map_path.with_name(map_path.name + ".scen")
    grid = load_movingai_map(map_path)
    scenarios = load_scenarios(scen_path)
    fields = length_fields(scen_path)
    assert [float(f) for f in fields] == [sc.optimal_length for sc in scenarios]
    decimals = carried_decimals(fields)
    order = sorted(range(len(scenarios)), key=lambda i: (scenarios[i].optimal_length, i))
    picks = sorted({order[round(j)] for j in np.linspace(0, len(order) - 1, SAMPLE)})
    longest = max(s.optimal_length for s in scenarios)
    assert any(scenarios[i].optimal_length == longest for i in picks)
    for i in picks:
        assert (scenarios[i].width, scenarios[i].height) == (grid.width, grid.height)
    out = MapSample(
        rel,
        grid.blocked,
        GridPlanner(grid),
        [scenarios[i] for i in picks],
        [decimals[i] for i in picks],
    )
    _cache[rel] = out
    return out


def test_the_benchmark_folder_holds_the_ten_maps(movingai_dir: Path) -> None:
    found = sorted(
        str(p.relative_to(movingai_dir))
        for p in movingai_dir.rglob("*.map")
        if p.with_name(p.name + ".scen").is_file()
    )
    assert found == MAPS


@pytest.mark.parametrize("rel", MAPS)
def test_traditional_a_star_reproduces_the_optimal_lengths(movingai_dir: Path, rel: str) -> None:
    s = sample_of(movingai_dir, rel)
    assert len(s.scenarios) == SAMPLE
    assert len({sc.bucket for sc in s.scenarios}) >= min(5, len(s.scenarios))
    for sc, dec in zip(s.scenarios, s.decimals, strict=True):
        r = s.planner.plan(sc.start, sc.goal, BENCHMARK_RULES)
        tol = tolerance(dec, sc.optimal_length)
        assert abs(r.raw_length - sc.optimal_length) <= tol, (sc, r.raw_length, tol)
        # the library's own per-format rounding agrees up to the relative term
        assert abs(r.raw_length - sc.optimal_length) <= sc.tolerance + 2e-6 * sc.optimal_length
        # the cell path is a legal benchmark path whose cost is the reported length
        steps = np.diff(r.path, axis=0)
        assert np.all(np.abs(steps).max(axis=1) == 1)
        assert not s.blocked[r.path[:, 1], r.path[:, 0]].any()
        diag = steps[(steps[:, 0] != 0) & (steps[:, 1] != 0)]
        corners = r.path[:-1][(steps[:, 0] != 0) & (steps[:, 1] != 0)]
        assert not s.blocked[corners[:, 1], corners[:, 0] + diag[:, 0]].any()
        assert not s.blocked[corners[:, 1] + diag[:, 1], corners[:, 0]].any()
        n_diag = len(diag)
        assert r.raw_length == pytest.approx(len(steps) - n_diag + n_diag * math.sqrt(2.0))


_improved: dict[str, list[tuple[Scenario, GridPlan]]] = {}


@pytest.mark.parametrize("rel", MAPS)
def test_improved_key_points_never_touch_a_blocked_cell(
    movingai_dir: Path, rel: str, contacts: Contacts
) -> None:
    s = sample_of(movingai_dir, rel)
    results = []
    for sc, dec in zip(s.scenarios, s.decimals, strict=True):
        r = s.planner.plan(sc.start, sc.goal, IMPROVED)
        kp = r.key_points
        assert kp[0].tolist() == list(sc.start)
        assert kp[-1].tolist() == list(sc.goal)
        assert contacts(s.blocked, kp) == set(), sc
        for p, q in zip(kp[:-1].tolist(), kp[1:].tolist(), strict=True):
            assert smoothing.segment_is_safe(
                s.planner._padded, s.planner._stride, *map(float, p + q)
            )
        assert r.length <= r.raw_length + 1e-9
        # weighted A* on a cell path: at least the optimum, at most weight x optimum
        tol = tolerance(dec, sc.optimal_length)
        assert sc.optimal_length - tol <= r.raw_length <= r.weight * (sc.optimal_length + tol)
        results.append((sc, r))
    _improved[rel] = results


def test_improved_mean_length_is_within_one_percent_of_the_optimum(movingai_dir: Path) -> None:
    pooled = []
    for rel in MAPS:
        if rel not in _improved:  # run on its own: plan here
            s = sample_of(movingai_dir, rel)
            _improved[rel] = [
                (sc, s.planner.plan(sc.start, sc.goal, IMPROVED)) for sc in s.scenarios
            ]
        pooled += _improved[rel]
    assert len(pooled) == len(MAPS) * SAMPLE
    improved = sum(r.length for _, r in pooled) / len(pooled)
    optimum = sum(sc.optimal_length for sc, _ in pooled) / len(pooled)
    assert improved <= 1.01 * optimum, (improved, optimum)


def test_improved_expands_at_most_30_percent_of_traditional(movingai_dir: Path) -> None:
    """The issue's expansion figure, on an even sample of every map: per map, the improved A*'s
    median expansions over the traditional A*'s; the median of that ratio over the maps.

    100 scenarios a map: a median of per-map medians is noisy on small samples (0.34 with 30 a
    map, 0.22-0.26 from 40 to 150, 0.228 over all 19,800 scenarios)."""
    from zennav.lab.experiments.movingai import Summary, evaluate_map
    from zennav.paths import movingai_maps

    maps = movingai_maps(movingai_dir)
    assert len(maps) == 10
    summary = Summary([evaluate_map(name, m, s, 100) for name, m, s in maps])
    assert summary.median_expanded_ratio <= 0.30
    assert sum(m.exact_failures for m in summary.maps) == 0
    assert sum(m.unsafe_key_paths for m in summary.maps) == 0
    assert summary.mean_length_ratio <= 1.01
