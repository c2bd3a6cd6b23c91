"""swarm.core.obstacles: the rectangle cover of the blocked cells and the border walls."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from numpy.typing import NDArray
from scipy import ndimage

from swarm.core.grid import OccupancyGrid
from swarm.core.maps import load_map
from swarm.core.obstacles import (
    border,
    cell_rectangles,
    rectangles,
    tile_obstacles,
    tiled_cell_rectangles,
)

BENCH = Path(__file__).resolve().parents[1] / "maps" / "benchmarks" / "anyangle" / "anya-benchmark"


def rasterise(cells: NDArray[np.int64], shape: tuple[int, int]) -> NDArray[np.int64]:
    """How many rectangles cover each cell."""
    count = np.zeros((shape[0] + 1, shape[1] + 1), dtype=np.int64)
    ix0, iy0, ix1, iy1 = cells.T
    np.add.at(count, (iy0, ix0), 1)
    np.add.at(count, (iy0, ix1), -1)
    np.add.at(count, (iy1, ix0), -1)
    np.add.at(count, (iy1, ix1), 1)
    return count.cumsum(0).cumsum(1)[: shape[0], : shape[1]]


def assert_exact_cover(occ: NDArray[np.bool_], cells: NDArray[np.int64]) -> None:
    assert cells.shape[1] == 4
    assert np.all(cells[:, 2] > cells[:, 0])
    assert np.all(cells[:, 3] > cells[:, 1])
    cover = rasterise(cells, occ.shape)
    assert cover.max(initial=0) <= 1, "rectangles overlap"
    np.testing.assert_array_equal(cover == 1, occ)


def test_small_shapes_merge() -> None:
    occ = np.zeros((6, 8), dtype=bool)
    occ[1:5, 2:4] = True  # a 2x4 block: one rectangle
    occ[0, 5:8] = True  # a run: one rectangle
    cells = cell_rectangles(occ)
    assert_exact_cover(occ, cells)
    assert len(cells) == 2
    assert {tuple(r) for r in cells.tolist()} == {(2, 1, 4, 5), (5, 0, 8, 1)}


def test_l_shape_needs_two() -> None:
    occ = np.zeros((5, 5), dtype=bool)
    occ[0:4, 0] = True
    occ[0, 0:4] = True
    cells = cell_rectangles(occ)
    assert_exact_cover(occ, cells)
    assert len(cells) == 2


def test_empty_and_full() -> None:
    assert cell_rectangles(np.zeros((3, 4), dtype=bool)).shape == (0, 4)
    full = cell_rectangles(np.ones((3, 4), dtype=bool))
    assert full.tolist() == [[0, 0, 4, 3]]


@settings(max_examples=60, deadline=None)
@given(arrays(np.bool_, st.tuples(st.integers(1, 24), st.integers(1, 24))))
def test_random_grids_exact_cover(occ: NDArray[np.bool_]) -> None:
    cells = cell_rectangles(occ)
    assert_exact_cover(occ, cells)
    # never more rectangles than row runs, never fewer than 4-connected components
    _, components = ndimage.label(occ)
    runs = int((np.diff(np.pad(occ, ((0, 0), (1, 0))).astype(np.int8), axis=1) == 1).sum())
    assert components <= len(cells) <= runs


def test_world_coordinates_follow_resolution_and_origin() -> None:
    occ = np.zeros((4, 5), dtype=bool)
    occ[1, 2] = True
    grid = OccupancyGrid(occ, resolution=0.5, origin=(-1.0, 2.0))
    np.testing.assert_allclose(rectangles(grid), [[0.0, 2.5, 0.5, 3.0]])


def test_border_surrounds_the_map() -> None:
    grid = OccupancyGrid(np.zeros((4, 6), dtype=bool), resolution=0.5, origin=(1.0, 2.0))
    walls = border(grid, thickness=0.25)
    xmin, xmax, ymin, ymax = grid.extent
    left, right, bottom, top = walls
    assert left[2] == xmin and right[0] == xmax and bottom[3] == ymin and top[1] == ymax
    assert left[1] < ymin and left[3] > ymax and right[1] < ymin and right[3] > ymax
    assert bottom[0] == xmin and bottom[2] == xmax and top[0] == xmin and top[2] == xmax
    np.testing.assert_allclose(walls[:, 2] - walls[:, 0], [0.25, 0.25, 3.0, 3.0])
    with pytest.raises(ValueError, match="thickness"):
        border(grid, thickness=0.0)


@pytest.mark.parametrize(
    ("name", "components_floor"),
    [("random512-20-0", 31_000), ("maze512-2-5", 90)],
)
def test_benchmark_maps(name: str, components_floor: int) -> None:
    path = BENCH / f"{name}.map"
    occ = np.array(load_map(path).occupied)
    cells = cell_rectangles(occ)
    assert_exact_cover(occ, cells)
    runs = int((np.diff(np.pad(occ, ((0, 0), (1, 0))).astype(np.int8), axis=1) == 1).sum())
    _, components = ndimage.label(occ)
    assert components >= components_floor
    assert components <= len(cells) < runs
    assert len(cells) < 40_000
    if name.startswith("maze"):
        assert len(cells) < 0.5 * runs


# ---------------------------------------------------------------- tiles
@settings(max_examples=60, deadline=None)
@given(
    arrays(np.bool_, st.tuples(st.integers(1, 30), st.integers(1, 30))),
    st.integers(1, 7),
)
def test_tiled_cover_is_exact_and_stays_inside_tiles(occ: NDArray[np.bool_], t: int) -> None:
    cells, tile = tiled_cell_rectangles(occ, t)
    assert_exact_cover(occ, cells)
    ntx = -(-occ.shape[1] // t)
    # the first and the last cell of each rectangle lie in its tile
    np.testing.assert_array_equal(tile, (cells[:, 1] // t) * ntx + cells[:, 0] // t)
    np.testing.assert_array_equal(tile, ((cells[:, 3] - 1) // t) * ntx + (cells[:, 2] - 1) // t)
    assert np.all(np.diff(tile) >= 0)


def test_tile_obstacles_partition_and_bounds() -> None:
    rng = np.random.default_rng(5)
    occ = rng.random((23, 37)) < 0.3
    grid = OccupancyGrid(occ, resolution=0.5, origin=(-2.0, 1.0))
    tiles = tile_obstacles(grid, 4)
    assert tiles.shape == (6, 10) and tiles.count == 60 and tiles.size == 2.0
    assert tiles.start[0] == 0 and tiles.start[-1] == len(tiles.boxes)
    xmin, xmax, ymin, ymax = grid.extent
    np.testing.assert_allclose(tiles.bounds[0], [xmin, ymin, xmin + 2.0, ymin + 2.0])
    np.testing.assert_allclose(tiles.bounds[-1], [xmin + 18.0, ymin + 10.0, xmax, ymax])
    for k in range(tiles.count):
        b = tiles.tile_boxes(k)
        x0, y0, x1, y1 = tiles.bounds[k]
        assert np.all((b[:, 0] >= x0) & (b[:, 1] >= y0) & (b[:, 2] <= x1) & (b[:, 3] <= y1))
    # the tiles' boxes together are the grid's cells, in metres
    cells = np.round((tiles.boxes - [-2.0, 1.0, -2.0, 1.0]) / 0.5).astype(np.int64)
    assert_exact_cover(occ, cells)


@settings(max_examples=40, deadline=None)
@given(
    arrays(np.float64, st.tuples(st.integers(0, 12), st.just(2)), elements=st.floats(-3.0, 25.0)),
    st.floats(0.0, 6.0),
)
@example(np.array([[2.5, 2.5]]), 0.0)  # exactly on a tile corner: the tiles around it are near
@example(np.array([[0.0, 2.5], [2.5, 2.5]]), 0.0)
def test_near_matches_the_max_norm_distance(points: NDArray[np.float64], margin: float) -> None:
    grid = OccupancyGrid(np.zeros((17, 21), dtype=bool), resolution=1.0, origin=(0.5, -0.5))
    tiles = tile_obstacles(grid, 3)
    b = tiles.bounds
    px, py = points[:, None, 0], points[:, None, 1]
    dx = np.maximum(np.maximum(b[None, :, 0] - px, px - b[None, :, 2]), 0.0)
    dy = np.maximum(np.maximum(b[None, :, 1] - py, py - b[None, :, 3]), 0.0)
    expected = np.any(np.maximum(dx, dy) <= margin + 1e-9, axis=0)
    got = tiles.near(points, margin)
    inside = grid.contains(points)
    if inside.all():  # off the map the tiles at its edge are marked (a superset)
        np.testing.assert_array_equal(got, expected)
    assert np.all(got | ~expected)


@pytest.mark.parametrize("name", ["random512-20-0", "maze512-2-5"])
def test_benchmark_maps_tiled(name: str) -> None:
    path = BENCH / f"{name}.map"
    occ = np.array(load_map(path).occupied)
    cells, tile = tiled_cell_rectangles(occ, 8)
    assert_exact_cover(occ, cells)
    per_tile = np.bincount(tile, minlength=64 * 64)
    print(f"{name}: {len(cells)} tiled boxes, at most {per_tile.max()} in one 8x8 tile")
    assert len(cells) < 1.5 * len(cell_rectangles(occ))
    assert per_tile.max() <= 32  # an 8x8 tile never needs more than 32 boxes
