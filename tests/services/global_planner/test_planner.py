"""GridPlanner.plan: typed errors, eq. 3-4, the traditional vs improved A*, result invariants."""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import numpy as np
import numpy.typing as npt
import pytest

from common.grid import OccupancyGrid
from common.maps import generate_paper_map, parse_ascii_grid
from common.messages import PlanStatus
from services.global_planner import errors as errors_module
from services.global_planner import smoothing
from services.global_planner.errors import (
    Cancelled,
    GoalBlocked,
    NoPath,
    PlanningError,
    StartBlocked,
)
from services.global_planner.planner import (
    ALGORITHMS,
    IMPROVED,
    PAPER,
    TRADITIONAL,
    CancelToken,
    Diagonal,
    GridPlan,
    GridPlanner,
    Heuristic,
    PlannerOptions,
    paper_weight,
    with_overrides,
)

SQRT2 = math.sqrt(2.0)
D_ST = SQRT2 / 2.0
Blocked = npt.NDArray[np.bool_]
# Fixtures from conftest.py
Contacts = Callable[[Blocked, npt.ArrayLike], set[tuple[int, int]]]
Oracle = Callable[[Blocked, tuple[int, int], tuple[int, int], bool], float]


def planner_of(text: str, resolution: float = 1.0) -> GridPlanner:
    return GridPlanner(parse_ascii_grid(text, resolution=resolution).grid)


def turning_points(path: npt.NDArray[np.int64]) -> list[list[int]]:
    """Start, goal and every cell where the step changes: written out independently."""
    p = path.tolist()
    if len(p) <= 2:
        return p
    out = [p[0]]
    for a, b, c in zip(p, p[1:], p[2:], strict=False):
        if (b[0] - a[0], b[1] - a[1]) != (c[0] - b[0], c[1] - b[1]):
            out.append(b)
    return [*out, p[-1]]


def has_collinear_triple(points: npt.NDArray[np.int64]) -> bool:
    p = points.tolist()
    for a, b, c in zip(p, p[1:], p[2:], strict=False):
        ux, uy, vx, vy = b[0] - a[0], b[1] - a[1], c[0] - b[0], c[1] - b[1]
        if ux * vy - uy * vx == 0 and ux * vx + uy * vy > 0:
            return True
    return False


def check_cell_path(blocked: Blocked, r: GridPlan, corner_cutting: bool) -> None:
    """Every cell free, every step one of the 8 moves, diagonals per the rule; cost adds up."""
    h, w = blocked.shape
    p = r.path
    assert p.dtype == np.int64
    assert p.shape[1] == 2
    assert p[0].tolist() == list(r.start)
    assert p[-1].tolist() == list(r.goal)
    for x, y in p.tolist():
        assert 0 <= x < w
        assert 0 <= y < h
        assert not blocked[y, x]
    steps = np.diff(p, axis=0)
    assert np.all(np.abs(steps).max(axis=1) == 1)
    if not corner_cutting:
        for (x, y), (dx, dy) in zip(p[:-1].tolist(), steps.tolist(), strict=True):
            if dx and dy:
                assert not blocked[y, x + dx]
                assert not blocked[y + dy, x]
    diag = int(np.sum(np.abs(steps).sum(axis=1) == 2))
    straight = len(steps) - diag
    assert r.raw_length == pytest.approx(straight + diag * SQRT2, abs=1e-9)


# --- typed errors -----------------------------------------------------------------------------

ROOM = "....\n.#..\n....\n"


@pytest.mark.parametrize(
    ("start", "goal", "error", "message"),
    [
        ((1, 1), (3, 2), StartBlocked, "start (1, 1) is blocked"),
        ((-1, 0), (3, 2), StartBlocked, "start (-1, 0) is off the map"),
        ((4, 0), (3, 2), StartBlocked, "start (4, 0) is off the map"),
        ((0, 3), (3, 2), StartBlocked, "start (0, 3) is off the map"),
        ((0, 0), (1, 1), GoalBlocked, "goal (1, 1) is blocked"),
        ((0, 0), (0, -1), GoalBlocked, "goal (0, -1) is off the map"),
        ((0, 0), (9, 9), GoalBlocked, "goal (9, 9) is off the map"),
        ((1, 1), (9, 9), StartBlocked, "start (1, 1) is blocked"),  # the start is checked first
    ],
)
def test_blocked_and_off_map_ends(
    start: tuple[int, int], goal: tuple[int, int], error: type[PlanningError], message: str
) -> None:
    planner = planner_of(ROOM)
    for options in (IMPROVED, TRADITIONAL):
        with pytest.raises(error) as info:
            planner.plan(start, goal, options)
        assert str(info.value) == message
        assert isinstance(info.value, PlanningError)


def test_error_statuses() -> None:
    assert (StartBlocked.status, GoalBlocked.status, NoPath.status, Cancelled.status) == (
        PlanStatus.START_BLOCKED,
        PlanStatus.GOAL_BLOCKED,
        PlanStatus.NO_PATH,
        PlanStatus.CANCELLED,
    )
    assert PlanningError.status is PlanStatus.ERROR


def test_every_failure_status_is_one_error_and_every_error_has_its_own() -> None:
    """Each PlanningError that a planner raises carries its own PlanStatus, and each status
    but ok is one error's; a base that only groups others (Blocked) keeps its parent's."""
    errors: list[type[PlanningError]] = [PlanningError]
    for cls in errors:
        errors += cls.__subclasses__()
    leaves = [cls for cls in errors if not cls.__subclasses__()]
    own = [cls for cls in errors if "status" in vars(cls)]
    assert set(leaves) <= set(own), "an error without a status of its own"
    statuses = [cls.status for cls in own]
    assert len(set(statuses)) == len(statuses), "two errors share a status"
    assert set(statuses) == set(PlanStatus) - {PlanStatus.OK}
    assert [cls for cls in errors if cls not in own] == [errors_module.Blocked]


def test_no_path_to_a_walled_off_goal() -> None:
    planner = planner_of("....#.\n....#.\n#####.\n......")
    for options in (IMPROVED, TRADITIONAL):
        # the walled-in room is 4 x 2 = 8 cells
        with pytest.raises(
            NoPath, match=r"^no path from \(0, 0\) to \(5, 0\) \(8 cells searched\)$"
        ):
            planner.plan((0, 0), (5, 0), options)
        # from the other side: column 5 above the gap (3 cells) and the bottom row (6)
        with pytest.raises(
            NoPath, match=r"^no path from \(5, 3\) to \(3, 1\) \(9 cells searched\)$"
        ):
            planner.plan((5, 3), (3, 1), options)


def test_diagonal_wall_blocks_only_the_improved_planner() -> None:
    planner = planner_of("...#\n..#.\n.#..\n#...")
    trad = planner.plan((0, 0), (3, 3), TRADITIONAL)
    assert trad.raw_length == pytest.approx(3 * SQRT2)
    with pytest.raises(NoPath):
        planner.plan((0, 0), (3, 3), IMPROVED)


# --- cancellation -----------------------------------------------------------------------------


def walled_big_grid() -> OccupancyGrid:
    b = np.zeros((300, 300), dtype=np.bool_)
    b[:, 150] = True
    return OccupancyGrid(b)


def test_cancel_before_planning_a_large_map() -> None:
    planner = GridPlanner(walled_big_grid())
    token = CancelToken()
    assert token.cancelled is False
    token.cancel()
    assert token.cancelled is True
    for options in (IMPROVED, TRADITIONAL):
        with pytest.raises(Cancelled, match=r"^cancelled before the search started$"):
            planner.plan((0, 0), (299, 299), options, cancel=token)
    # the planner is still usable, and an unset token changes nothing
    with pytest.raises(NoPath, match=r"45000 cells searched"):
        planner.plan((0, 0), (299, 299), IMPROVED, cancel=CancelToken())
    r = planner.plan((0, 0), (149, 299), TRADITIONAL)
    assert r.raw_length == pytest.approx(149 * SQRT2 + 150)


def test_cancel_long_search_on_an_open_map() -> None:
    # Traditional A* (Euclidean, weight 1) expands ~26 000 cells for this off-diagonal query.
    planner = GridPlanner(OccupancyGrid(np.zeros((300, 300), dtype=np.bool_)))
    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled):
        planner.plan((0, 0), (299, 150), TRADITIONAL, cancel=token)
    assert planner.plan((0, 0), (299, 150), TRADITIONAL).expanded > 4096


def test_token_cancelled_before_a_short_search_still_cancels() -> None:
    # The kernel reads the flag every 4096 expansions; this search needs only 300, so the
    # planner itself must look before it starts.
    planner = GridPlanner(OccupancyGrid(np.zeros((300, 300), dtype=np.bool_)))
    token = CancelToken()
    token.cancel()
    with pytest.raises(Cancelled, match=r"^cancelled before the search started$"):
        planner.plan((0, 0), (299, 299), IMPROVED, cancel=token)
    assert planner.plan((0, 0), (299, 299), IMPROVED).expanded == 300


# --- eq. 3 and eq. 4 --------------------------------------------------------------------------

RATE_GRID = ".#..\n..#.\n#...\n"  # 3 blocked of 12


@pytest.mark.parametrize(
    ("a", "b", "rate"),
    [
        ((0, 0), (3, 2), 3 / 12),  # the whole map, goal right of and below the start
        ((0, 2), (3, 0), 3 / 12),  # goal right of and above the start
        ((1, 0), (2, 1), 2 / 4),  # (1,0) and (2,1) blocked of the 2 x 2 block
        ((1, 1), (2, 0), 2 / 4),
        ((0, 0), (0, 2), 1 / 3),  # one column, (0,2) blocked
        ((0, 1), (3, 1), 1 / 4),  # one row
        ((3, 0), (3, 2), 0.0),
        ((1, 1), (1, 1), 0.0),  # a single free cell
        ((2, 1), (2, 1), 1.0),  # a single blocked cell: eq. 3 itself does not care
        ((1, 1), (3, 2), 1 / 6),
    ],
)
def test_obstacle_rate_eq3(a: tuple[int, int], b: tuple[int, int], rate: float) -> None:
    planner = planner_of(RATE_GRID)
    assert planner.obstacle_rate(a, b) == rate
    assert planner.obstacle_rate(b, a) == rate  # either way round


def test_obstacle_rate_matches_a_direct_count() -> None:
    m = generate_paper_map(30, 0.3, 5)
    planner = GridPlanner(m.grid)
    b = m.grid.blocked
    rng = np.random.default_rng(0)
    for _ in range(200):
        x0, x1, y0, y1 = (int(v) for v in rng.integers(0, 30, 4))
        lo_x, hi_x = sorted((x0, x1))
        lo_y, hi_y = sorted((y0, y1))
        expected = float(b[lo_y : hi_y + 1, lo_x : hi_x + 1].mean())
        assert planner.obstacle_rate((x0, y0), (x1, y1)) == pytest.approx(expected, abs=1e-15)


def test_paper_weight_eq4() -> None:
    assert paper_weight(0.0) == 1.5
    assert paper_weight(1.0) == 1.0 + 1.0 / (1.0 + math.e)
    assert paper_weight(0.25) == pytest.approx(1.0 + 1.0 / (1.0 + math.exp(0.25)), abs=1e-15)
    ks = np.linspace(0.0, 1.0, 11)
    ws = [paper_weight(float(k)) for k in ks]
    assert all(a > b for a, b in itertools.pairwise(ws))  # more obstacles, less greed
    assert all(1.0 < w <= 1.5 for w in ws)


def test_improved_uses_the_paper_weight_of_the_query_rectangle() -> None:
    planner = planner_of(RATE_GRID)
    r = planner.plan((1, 1), (3, 2), IMPROVED)
    assert r.obstacle_rate == 1 / 6
    assert r.weight == paper_weight(1 / 6)
    t = planner.plan((1, 1), (3, 2), TRADITIONAL)
    assert t.obstacle_rate == 1 / 6  # reported for both
    assert t.weight == 1.0
    open_ground = planner.plan((3, 0), (3, 2), IMPROVED)
    assert open_ground.weight == 1.5


# --- traditional vs improved on hand grids ----------------------------------------------------

SQUEEZE = """
......
......
...#..
..#...
......
......
"""


def test_traditional_squeezes_between_blocks_where_improved_does_not(
    contacts: Contacts, oracle: Oracle
) -> None:
    planner = planner_of(SQUEEZE)
    b = planner.grid.blocked
    trad = planner.plan((0, 0), (5, 5), TRADITIONAL)
    # the unique octile-optimal path is the straight diagonal, through the squeeze (2,2)-(3,3)
    assert trad.path.tolist() == [[i, i] for i in range(6)]
    assert trad.raw_length == pytest.approx(5 * SQRT2)
    assert contacts(b, trad.path) == {(3, 2), (2, 3)}
    assert contacts(b, trad.key_points) == {(3, 2), (2, 3)}

    impr = planner.plan((0, 0), (5, 5), IMPROVED)
    check_cell_path(b, impr, corner_cutting=False)
    # around the pair: 6 straight steps and 2 diagonals at best (either side, by symmetry)
    assert oracle(b, (0, 0), (5, 5), False) == pytest.approx(6 + 2 * SQRT2)
    assert impr.raw_length == pytest.approx(6 + 2 * SQRT2)
    assert impr.key_points.tolist() in ([[0, 0], [4, 1], [5, 5]], [[0, 0], [1, 4], [5, 5]])
    assert impr.length == pytest.approx(2 * math.sqrt(17))
    assert impr.turns == 1
    assert contacts(b, impr.path) == set()
    assert contacts(b, impr.key_points) == set()


def test_corner_cutting_with_shortcuts_keeps_the_raw_step(contacts: Contacts) -> None:
    # The documented limit (smoothing's module docstring): on a corner-cutting cell path a raw
    # step the shortcut pass cannot replace is kept as the search made it, grazing corners.
    planner = planner_of(SQUEEZE)
    r = planner.plan((0, 0), (5, 5), with_overrides(IMPROVED, diagonal="corner-cutting"))
    assert r.key_points.tolist() == [[0, 0], [5, 5]]
    assert contacts(planner.grid.blocked, r.key_points) == {(3, 2), (2, 3)}


def test_traditional_cuts_a_single_corner() -> None:
    planner = planner_of("...\n.#.\n...")
    trad = planner.plan((0, 1), (1, 0), TRADITIONAL)
    assert trad.path.tolist() == [[0, 1], [1, 0]]  # diagonally past the blocked (1, 1)
    impr = planner.plan((0, 1), (1, 0), IMPROVED)
    assert impr.path.tolist() == [[0, 1], [0, 0], [1, 0]]
    assert impr.raw_length == 2.0


def test_key_points_keep_the_safety_distance() -> None:
    # An open L-shaped room: the chord between the two arms' ends cuts the inner corner.
    planner = planner_of("......\n......\n..####\n..####\n..####")
    r = planner.plan((0, 4), (5, 0), IMPROVED)
    for p, q in zip(r.key_points[:-1].tolist(), r.key_points[1:].tolist(), strict=True):
        assert smoothing.segment_is_safe(planner._padded, planner._stride, *map(float, p + q))
    assert r.key_points[0].tolist() == [0, 4]
    assert r.key_points[-1].tolist() == [5, 0]
    assert r.length < r.raw_length


def test_resolution_scales_lengths_not_counts() -> None:
    unit = planner_of(SQUEEZE).plan((0, 0), (5, 5), IMPROVED)
    fine = planner_of(SQUEEZE, resolution=0.05).plan((0, 0), (5, 5), IMPROVED)
    assert fine.raw_length == pytest.approx(0.05 * unit.raw_length)
    assert fine.length == pytest.approx(0.05 * unit.length)
    assert (fine.expanded, fine.generated, fine.turns) == (
        unit.expanded,
        unit.generated,
        unit.turns,
    )
    np.testing.assert_array_equal(fine.key_points, unit.key_points)


# --- invariants on generated maps -------------------------------------------------------------

Generated = list[tuple[Blocked, tuple[int, int], tuple[int, int], GridPlanner]]
CASES = [
    (size, rate, seed)
    for size, rate in ((20, 0.25), (30, 0.3), (45, 0.35), (64, 0.4))
    for seed in range(3)
]


@pytest.fixture(scope="module")
def generated() -> Generated:
    out = []
    for size, rate, seed in CASES:
        m = generate_paper_map(size, rate, seed)
        out.append((m.grid.blocked, m.start, m.goal, GridPlanner(m.grid)))
    return out


@pytest.mark.parametrize("case", range(len(CASES)), ids=[f"{s}-{r}-{d}" for s, r, d in CASES])
def test_improved_on_generated_maps(
    case: int, generated: Generated, contacts: Contacts, oracle: Oracle
) -> None:
    b, start, goal, planner = generated[case]
    r = planner.plan(start, goal, IMPROVED)
    check_cell_path(b, r, corner_cutting=False)
    assert contacts(b, r.key_points) == set()
    for p, q in zip(r.key_points[:-1].tolist(), r.key_points[1:].tolist(), strict=True):
        assert smoothing.segment_is_safe(planner._padded, planner._stride, *map(float, p + q))
    assert r.key_points[0].tolist() == list(start)
    assert r.key_points[-1].tolist() == list(goal)
    assert r.length <= r.raw_length + 1e-9
    kp = r.key_points.tolist()
    assert r.length == pytest.approx(sum(math.dist(p, q) for p, q in itertools.pairwise(kp)))
    # weighted A*: no shorter than the optimum, no longer than weight x optimum
    best = oracle(b, start, goal, False)
    assert best - 1e-9 <= r.raw_length <= r.weight * best + 1e-9
    assert r.weight == paper_weight(planner.obstacle_rate(start, goal))
    assert r.turns == smoothing.count_turns(r.key_points)
    if not has_collinear_triple(r.key_points):
        assert r.turns == len(r.key_points) - 2
    assert r.turns <= len(r.key_points) - 2
    assert r.generated >= r.expanded >= len(r.path)
    assert int(planner.searched_cells().sum()) == r.expanded
    assert r.plan_ms > 0.0
    assert (r.start, r.goal) == (start, goal)


@pytest.mark.parametrize("case", range(len(CASES)), ids=[f"{s}-{r}-{d}" for s, r, d in CASES])
def test_traditional_on_generated_maps(case: int, generated: Generated, oracle: Oracle) -> None:
    b, start, goal, planner = generated[case]
    r = planner.plan(start, goal, TRADITIONAL)
    check_cell_path(b, r, corner_cutting=True)
    assert r.key_points.tolist() == turning_points(r.path)
    assert r.length == pytest.approx(r.raw_length, rel=1e-12)
    assert r.raw_length == pytest.approx(oracle(b, start, goal, True), abs=1e-6)
    assert r.weight == 1.0
    assert not has_collinear_triple(r.key_points)
    assert r.turns == len(r.key_points) - 2
    assert r.generated >= r.expanded
    assert r.plan_ms > 0.0


@pytest.mark.parametrize("case", range(len(CASES)), ids=[f"{s}-{r}-{d}" for s, r, d in CASES])
def test_optimal_no_corner_cutting_matches_dijkstra(
    case: int, generated: Generated, oracle: Oracle
) -> None:
    b, start, goal, planner = generated[case]
    for heuristic in Heuristic:
        options = PlannerOptions(heuristic=heuristic, weight=1.0, remove_redundant=False)
        r = planner.plan(start, goal, options)
        assert r.raw_length == pytest.approx(oracle(b, start, goal, False), abs=1e-6)


def test_improved_expands_no_more_than_traditional_on_average(
    generated: Generated,
) -> None:
    trad = impr = 0
    for _, start, goal, planner in generated:
        trad += planner.plan(start, goal, TRADITIONAL).expanded
        impr += planner.plan(start, goal, IMPROVED).expanded
    assert impr < trad


def test_repeated_plans_are_identical() -> None:
    m = generate_paper_map(45, 0.35, 1)
    planner = GridPlanner(m.grid)
    first = planner.plan(m.start, m.goal, IMPROVED)
    planner.plan(m.goal, m.start, TRADITIONAL)  # something else in between
    again = planner.plan(m.start, m.goal, IMPROVED)
    np.testing.assert_array_equal(first.path, again.path)
    np.testing.assert_array_equal(first.key_points, again.key_points)
    assert (first.expanded, first.generated, first.length) == (
        again.expanded,
        again.generated,
        again.length,
    )


# --- options ----------------------------------------------------------------------------------


def test_default_options_are_the_improved_a_star() -> None:
    assert PlannerOptions() == IMPROVED
    assert PlannerOptions(Diagonal.NO_CORNER_CUTTING, Heuristic.EUCLIDEAN, PAPER, True) == IMPROVED
    assert PlannerOptions(Diagonal.CORNER_CUTTING, Heuristic.EUCLIDEAN, 1.0, False) == TRADITIONAL
    assert ALGORITHMS == {"astar": TRADITIONAL, "improved": IMPROVED}


def test_options_accept_enum_values_as_strings() -> None:
    o = PlannerOptions(diagonal="corner-cutting", heuristic="octile", weight=2)  # type: ignore[arg-type]
    assert o.diagonal is Diagonal.CORNER_CUTTING
    assert o.heuristic is Heuristic.OCTILE
    assert o.weight == 2


@pytest.mark.parametrize("weight", [0.99, 0.0, -1.0, math.nan, math.inf, "heavy", "1.5", None])
def test_options_reject_bad_weights(weight: object) -> None:
    with pytest.raises(ValueError, match=r"weight must be a number >= 1 or 'paper'"):
        PlannerOptions(weight=weight)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("field", "value"), [("diagonal", "sideways"), ("diagonal", "L1"), ("heuristic", "manhattan")]
)
def test_options_reject_bad_enums(field: str, value: str) -> None:
    with pytest.raises(ValueError, match=value):
        PlannerOptions(**{field: value})  # type: ignore[arg-type]


def test_with_overrides() -> None:
    assert with_overrides(TRADITIONAL) == TRADITIONAL
    o = with_overrides(TRADITIONAL, diagonal="no-corner-cutting", heuristic="octile", weight="2.5")
    assert o == PlannerOptions(Diagonal.NO_CORNER_CUTTING, Heuristic.OCTILE, 2.5, False)
    assert with_overrides(TRADITIONAL, weight="paper").weight == PAPER
    assert with_overrides(IMPROVED, weight="1").weight == 1.0
    assert with_overrides(IMPROVED, diagonal="corner-cutting").remove_redundant is True
    with pytest.raises(ValueError, match="weight"):
        with_overrides(IMPROVED, weight="0.5")
    with pytest.raises(ValueError, match="sideways"):
        with_overrides(IMPROVED, diagonal="sideways")


def test_overridden_weight_is_used() -> None:
    m = generate_paper_map(30, 0.3, 0)
    planner = GridPlanner(m.grid)
    r = planner.plan(m.start, m.goal, with_overrides(IMPROVED, weight="3"))
    assert r.weight == 3.0


# ---------------------------------------------------------------- planning from a robot's pose

# A room (rows 3-4), a one-cell corridor north out of it (column 1), then east along row 1.
# 6 rows of 1 m: row r has its centre at y = 5.5 - r.
MOUTH = """
########
#......#
#.######
#...####
#...####
########
"""


def test_plan_from_pose_starts_at_the_robot_and_ends_at_the_goal() -> None:
    p = planner_of(MOUTH)
    result, pts = p.plan_from_pose((1.5, 2.4), (6.3, 4.6), IMPROVED, robot_radius=0.25)
    np.testing.assert_array_equal(result.key_points, [[1, 3], [1, 1], [6, 1]])
    assert pts == [(1.5, 2.4), (1.5, 4.5), (6.3, 4.6)]


def test_plan_from_pose_keeps_the_start_cell_when_the_robot_is_off_to_one_side() -> None:
    """The robot stands 0.35 m east of its cell's centre, below the corridor's mouth: the line
    from there to the corridor's far end passes 0.83 m from the wall cell (2, 2)'s centre, under
    D_st + 0.25 m, so the cell's centre stays in to line the robot up first. A point robot
    (radius 0) could take that line, and gets no extra key point."""
    p = planner_of(MOUTH)
    _, pts = p.plan_from_pose((1.85, 2.3), (6.5, 4.5), IMPROVED, robot_radius=0.25)
    assert pts == [(1.85, 2.3), (1.5, 2.5), (1.5, 4.5), (6.5, 4.5)]
    _, pts = p.plan_from_pose((1.85, 2.3), (6.5, 4.5), IMPROVED, robot_radius=0.0)
    assert pts == [(1.85, 2.3), (1.5, 4.5), (6.5, 4.5)]


def test_plan_from_pose_starts_from_the_nearest_free_cell() -> None:
    # the robot's own cell marked blocked (a scan point landed in it): plan from its neighbour
    text = MOUTH.replace("#...####\n#...####", "#.#.####\n#...####")
    p = planner_of(text)
    result, pts = p.plan_from_pose((2.5, 2.5), (6.5, 4.5), IMPROVED, robot_radius=0.0)
    assert tuple(result.key_points[0]) in {(1, 3), (3, 3), (2, 4)}
    assert pts[0] == (2.5, 2.5)
    with pytest.raises(NoPath):
        planner_of(MOUTH.replace("#.######", "########")).plan_from_pose((1.5, 2.5), (6.5, 4.5))


def test_a_goal_off_the_map_or_blocked_is_told_in_metres_where_asked() -> None:
    blocked = np.zeros((10, 20), dtype=np.bool_)  # 10 m x 5 m at 0.5 m cells, origin (1, 2)
    blocked[0, 19] = True  # the north-east corner cell
    planner = GridPlanner(OccupancyGrid(blocked, resolution=0.5, origin=(1.0, 2.0)))
    with pytest.raises(GoalBlocked) as off:
        planner.plan_from_pose((2.0, 3.0), (50.0, 50.0))
    assert str(off.value) == ("goal (50, 50) m is off the map: the map spans x 1..11 m, y 2..7 m")
    with pytest.raises(StartBlocked, match=r"^start \(0.5, 3\) m is off the map: "):
        planner.plan_from_pose((0.5, 3.0), (2.0, 3.0))
    with pytest.raises(GoalBlocked) as wall:
        planner.plan_from_pose((2.0, 3.0), (10.8, 6.8))
    assert str(wall.value) == "goal (10.8, 6.8) m is blocked"
