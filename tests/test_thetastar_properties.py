"""Property tests of the Theta* planner on random small maps (hypothesis, derandomized).

The planner is compared with an independent exact path checker and an 8-connected reference
search, re-implemented from the rules alone (``pathcheck.py``, shared with the ground-truth
test; its docstring lists the rules).
"""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st
from numpy.typing import NDArray
from pathcheck import octile_length, path_violations

from swarm.core.grid import OccupancyGrid
from swarm.planning.thetastar import NoPathError, ThetaStar

SETTINGS = settings(
    derandomize=True,
    max_examples=500,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)


# ----------------------------------------------------------------------------- strategies
@st.composite
def scenes(draw: st.DrawFn) -> tuple[OccupancyGrid, tuple[float, float], tuple[float, float]]:
    w = draw(st.integers(2, 11))
    h = draw(st.integers(2, 11))
    density = draw(st.sampled_from([0.1, 0.25, 0.4]))
    bits = draw(st.lists(st.floats(0, 1), min_size=w * h, max_size=w * h))
    occ = np.array(bits).reshape(h, w) < density
    res, origin = draw(
        st.sampled_from([(1.0, (0.0, 0.0)), (0.5, (-1.25, 3.0)), (2.0, (4.0, -8.0))])
    )
    grid = OccupancyGrid(occ, res, origin)

    def point() -> tuple[float, float]:
        # quarter-cell positions: corners, edge midpoints, centres and points in between
        x = draw(st.integers(0, 4 * w)) / 4
        y = draw(st.integers(0, 4 * h)) / 4
        return (origin[0] + x * res, origin[1] + y * res)

    return grid, point(), point()


def _lattice(grid: OccupancyGrid, xy: NDArray[np.float64]) -> NDArray[np.float64]:
    return (xy - np.asarray(grid.origin)) / grid.resolution


def _clearance(occ: NDArray[np.bool_], p: NDArray[np.float64]) -> NDArray[np.float64]:
    """Distance [lattice units] from points ``p`` (N, 2) to the nearest blocked cell square or
    to the map border."""
    h, w = occ.shape
    border = np.min(np.stack([p[:, 0], w - p[:, 0], p[:, 1], h - p[:, 1]]), axis=0)
    cells = np.argwhere(occ)[:, ::-1].astype(np.float64)
    if len(cells) == 0:
        return border
    dx = np.maximum(
        0.0, np.maximum(cells[None, :, 0] - p[:, None, 0], p[:, None, 0] - cells[None, :, 0] - 1)
    )
    dy = np.maximum(
        0.0, np.maximum(cells[None, :, 1] - p[:, None, 1], p[:, None, 1] - cells[None, :, 1] - 1)
    )
    return np.minimum(border, np.hypot(dx, dy).min(axis=1))


# ----------------------------------------------------------------------------- properties
@SETTINGS
@given(scenes())
def test_path_valid_and_no_longer_than_octile(
    scene: tuple[OccupancyGrid, tuple[float, float], tuple[float, float]],
) -> None:
    grid, start, goal = scene
    if not (grid.is_free(start) and grid.is_free(goal)):
        event("start or goal blocked")
        with pytest.raises(ValueError, match=r"^(start|goal) "):
            ThetaStar(grid).plan(start, goal)
        return
    ref = octile_length(
        grid.occupied, tuple(_lattice(grid, np.array(start))), tuple(_lattice(grid, np.array(goal)))
    )
    try:
        path = ThetaStar(grid).plan(start, goal)
    except NoPathError:
        event("no path")
        assert ref == math.inf, f"planner found no path, reference found one of length {ref}"
        return
    k = len(path.waypoints)
    event(f"path with {k if k < 4 else '4+'} waypoints")
    assert ref < math.inf, "planner found a path the 8-connected reference search could not"
    np.testing.assert_array_equal(path.waypoints[0], start)
    np.testing.assert_array_equal(path.waypoints[-1], goal)
    lat = _lattice(grid, path.waypoints)
    assert path_violations(grid.occupied, lat) == []
    assert path.length == pytest.approx(
        np.sum(np.hypot(*np.diff(path.waypoints, axis=0).T)), abs=1e-9
    )
    assert path.length <= ref * grid.resolution + 1e-9
    assert path.length >= math.dist(start, goal) - 1e-9


@SETTINGS
@given(scenes(), st.sampled_from([0.3, 0.5, 0.8]))
def test_inflated_path_keeps_clearance(
    scene: tuple[OccupancyGrid, tuple[float, float], tuple[float, float]], radius_cells: float
) -> None:
    grid, start, goal = scene
    radius = radius_cells * grid.resolution
    inflated = grid.inflate(radius)
    if not (inflated.is_free(start) and inflated.is_free(goal)):
        with pytest.raises(ValueError, match=r"^(start|goal) "):
            ThetaStar(grid, radius).plan(start, goal)
        return
    ref = octile_length(
        inflated.occupied,
        tuple(_lattice(grid, np.array(start))),
        tuple(_lattice(grid, np.array(goal))),
    )
    try:
        path = ThetaStar(grid, radius).plan(start, goal)
    except NoPathError:
        assert ref == math.inf
        return
    assert ref < math.inf
    lat = _lattice(grid, path.waypoints)
    assert path_violations(inflated.occupied, lat) == []
    # sample the path every 1/20 cell and measure the distance to the original obstacles
    samples = [lat[-1:]]
    for a, b in itertools.pairwise(lat):
        n = max(2, math.ceil(20 * math.dist(a, b)))
        samples.append(a + np.linspace(0, 1, n, endpoint=False)[:, None] * (b - a))
    clearance = _clearance(grid.occupied, np.concatenate(samples))
    assert clearance.min() >= radius_cells - 1e-9


def test_checker_catches_violations() -> None:
    """The independent checker itself rejects each kind of bad segment."""
    occ = np.zeros((4, 4), dtype=bool)
    occ[1, 1] = True  # a single blocked cell
    assert path_violations(occ, np.array([[0.0, 0.0], [3.0, 3.0]]))  # through cell (1, 1)
    assert not path_violations(occ, np.array([[0.0, 1.0], [2.0, 1.0]]))  # along its edge
    assert not path_violations(occ, np.array([[0.0, 4.0], [4.0, 0.0]]))  # touches its corner (2, 2)
    occ[2, 2] = True  # (1, 1) and (2, 2) make (2, 2) a double corner
    assert path_violations(occ, np.array([[1.0, 3.0], [3.0, 1.0]]))
    occ2 = np.zeros((3, 3), dtype=bool)
    occ2[0:2, 1] = True
    occ2[0:2, 2] = True
    assert path_violations(occ2, np.array([[2.0, 0.0], [2.0, 2.0]]))  # between two blocked cells
    assert path_violations(
        np.zeros((2, 2), bool) | np.array([[1, 0], [0, 0]], bool),
        np.array([[0.0, 0.0], [0.0, 1.0]]),
    )  # border next to a blocked cell
    assert octile_length(occ, (0.5, 0.5), (3.5, 3.5)) < math.inf
