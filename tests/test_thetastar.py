"""Unit tests of the Theta* planner (swarm.planning.thetastar)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm import NoPathError, Path, ThetaStar, plan
from swarm.core.grid import OccupancyGrid


def _grid(
    rows: list[str], resolution: float = 1.0, origin: tuple[float, float] = (0.0, 0.0)
) -> OccupancyGrid:
    """Grid from picture rows, top row first, '#' blocked."""
    occ = np.array([[c == "#" for c in row] for row in reversed(rows)], dtype=bool)
    return OccupancyGrid(occ, resolution, origin)


def test_straight_line_in_open_map() -> None:
    grid = OccupancyGrid(np.zeros((20, 30), dtype=bool))
    path = plan(grid, (0.5, 0.5), (29.5, 19.5))
    assert isinstance(path, Path)
    np.testing.assert_array_equal(path.waypoints, [[0.5, 0.5], [29.5, 19.5]])
    assert path.length == pytest.approx(math.hypot(29, 19))
    assert path.waypoints.dtype == np.float64


def test_around_a_wall_touches_its_corner() -> None:
    grid = _grid(
        [
            "..........",
            "....#.....",
            "....#.....",
            "....#.....",
            "..........",
        ]
    )  # wall cells x = 4, y = 1..3
    path = plan(grid, (1.5, 2.5), (8.5, 2.5))
    # the shortest path bends at the wall's top (4, 4) or bottom (4, 1) corners
    assert len(path.waypoints) == 4
    assert path.length == pytest.approx(math.hypot(2.5, 1.5) + 1 + math.hypot(3.5, 1.5))
    assert {tuple(p) for p in path.waypoints[1:3]} in (
        {(4.0, 4.0), (5.0, 4.0)},
        {(4.0, 1.0), (5.0, 1.0)},
    )


def test_world_frame_resolution_and_origin() -> None:
    rows = ["....", ".##.", "...."]
    a = plan(_grid(rows), (0.5, 1.5), (3.5, 1.5))
    b = plan(_grid(rows, 0.25, (10.0, -2.0)), (10.125, -1.625), (10.875, -1.625))
    np.testing.assert_allclose(b.waypoints, np.array([10.0, -2.0]) + a.waypoints * 0.25)
    assert b.length == pytest.approx(a.length * 0.25)


def test_start_equals_goal() -> None:
    path = plan(_grid(["...", "..."]), (1.2, 1.3), (1.2, 1.3))
    assert path.length == 0.0
    np.testing.assert_array_equal(path.waypoints, [[1.2, 1.3], [1.2, 1.3]])


@pytest.mark.parametrize(
    ("start", "goal", "message"),
    [
        ((-0.1, 0.5), (2.5, 0.5), r"^start \(-0.1, 0.5\) is outside the map"),
        ((0.5, 0.5), (2.5, 3.01), r"^goal \(2.5, 3.01\) is outside the map"),
        ((1.5, 1.5), (2.5, 0.5), r"^start \(1.5, 1.5\) is inside an obstacle"),
        ((0.5, 0.5), (1.5, 1.5), r"^goal \(1.5, 1.5\) is inside an obstacle"),
        ((0.5, float("nan")), (1.5, 0.5), r"^start must be a finite"),
    ],
)
def test_bad_start_or_goal(
    start: tuple[float, float], goal: tuple[float, float], message: str
) -> None:
    with pytest.raises(ValueError, match=message):
        plan(_grid(["...", ".#.", "..."]), start, goal)


def test_point_on_obstacle_edge_is_free() -> None:
    # from the middle of the block's bottom edge to the middle of its top edge, round a side
    path = plan(_grid(["...", ".#.", "..."]), (1.5, 1.0), (1.5, 2.0))
    assert path.length == pytest.approx(0.5 + 1.0 + 0.5)


def test_radius_too_close_to_obstacle() -> None:
    grid = _grid(["....", ".#..", "...."])
    with pytest.raises(ValueError, match=r"^start .* closer than the robot radius 0.6 m"):
        ThetaStar(grid, 0.6).plan((0.5, 0.5), (3.5, 2.5))
    with pytest.raises(ValueError, match="radius"):
        ThetaStar(grid, -1.0)


def test_no_path() -> None:
    grid = _grid(["..#..", "..#..", "..#.."])
    with pytest.raises(NoPathError, match="no path"):
        plan(grid, (0.5, 0.5), (4.5, 2.5))


def test_inflation_closes_a_gap() -> None:
    grid = _grid(["...#...", "...#...", ".......", "...#...", "...#..."])  # a one-cell gap
    assert plan(grid, (1.5, 2.5), (5.5, 2.5)).length == pytest.approx(4.0)
    with pytest.raises(NoPathError, match=r"radius 0\.6 m"):
        ThetaStar(grid, 0.6).plan((1.5, 2.5), (5.5, 2.5))


def test_double_corner_is_not_passed() -> None:
    # (2, 2) is a double corner: cells (1, 1) and (2, 2) blocked, (1, 2) and (2, 1) free.
    grid = _grid(["....", "..#.", ".#..", "...."])
    path = plan(grid, (1.5, 2.5), (2.5, 1.5))  # the two free cells that touch at (2, 2)
    assert path.length > math.sqrt(2) + 0.5  # the diagonal through (2, 2) would be sqrt(2)
    for a, b in zip(path.waypoints[:-1], path.waypoints[1:], strict=True):
        assert not np.allclose((a + b) / 2, (2.0, 2.0))


def test_double_corner_start_leaves_through_lower_right() -> None:
    # start exactly on the double corner (2, 2): only the lower-right cell (2, 1) may be used
    grid = _grid(["....", "..#.", ".#..", "...."])
    down = plan(grid, (2.0, 2.0), (3.5, 0.5))
    assert len(down.waypoints) == 2  # straight into the lower-right quadrant
    up = plan(grid, (2.0, 2.0), (0.5, 3.5))  # the upper-left cell is not allowed: go round
    assert up.length > math.hypot(1.5, 1.5) + 1.0
    d = np.diff(up.waypoints, axis=0)[0]
    assert d[0] >= 0 and d[1] <= 0
    back = plan(grid, (0.5, 3.5), (2.0, 2.0))  # entering the goal obeys the same rule
    assert back.length == pytest.approx(up.length)


def test_map_border_is_blocked() -> None:
    # the bottom row is blocked except at both ends; running along y = 0 would pass between the
    # border and the blocked cells, so the path must go over the top of them at y = 1
    grid = _grid([".....", ".....", ".###."])
    path = plan(grid, (0.5, 0.0), (4.5, 0.0))
    assert np.all(path.waypoints[1:-1, 1] >= 1.0)
    assert path.length == pytest.approx(2 * math.hypot(0.5, 1.0) + 3.0)


def test_segment_may_run_along_obstacle_edge() -> None:
    grid = _grid(["......", ".####.", "......"])
    path = plan(grid, (0.0, 2.0), (6.0, 2.0))  # along the top edge of the block
    assert path.length == pytest.approx(6.0)
    assert len(path.waypoints) == 2


def test_planner_is_reusable_and_deterministic() -> None:
    grid = _grid(["..........", "...##.....", "...##..#..", ".......#.."])
    ts = ThetaStar(grid)
    a = [ts.plan((0.5, 0.5), (9.5, 3.5)).waypoints for _ in range(3)]
    b = plan(grid, (0.5, 0.5), (9.5, 3.5)).waypoints
    for w in a:
        np.testing.assert_array_equal(w, b)
    assert ts.plan((9.5, 3.5), (0.5, 0.5)).length == pytest.approx(
        ts.plan((0.5, 0.5), (9.5, 3.5)).length
    )
