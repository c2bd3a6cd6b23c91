"""Occupancy grid -> a few axis-aligned rectangles that the physics turns into static boxes.

Every rectangle is ``(x0, y0, x1, y1)`` [m, world frame] with ``x0 < x1`` and ``y0 < y1``.
:func:`rectangles` covers the blocked cells exactly (the union of the rectangles is the union of
the blocked cells' squares) with pairwise disjoint interiors; :func:`border` adds four boxes
just outside the map, because everything outside the map counts as blocked.

The decomposition: maximal runs of blocked cells per row, then runs with the same column span
in consecutive rows merge into one rectangle. It runs once over the rows and once over the
columns (the transposed grid), and the smaller result wins. All numpy, about 30 ms for a
512 x 512 map. (A sequential greedy maximal-rectangle scan saves only 1-7 % more rectangles on
the 512 x 512 benchmark maps and would need a JIT kernel.)

A cover can never use fewer rectangles than the grid has 4-connected blocked components, so a
map of scattered single blocked cells (``random512-20``) needs about as many rectangles as
it has obstacles; mazes and rooms compress well.

For maps with too many rectangles to keep in one physics space at once, :func:`tile_obstacles`
partitions the blocked cells into square tiles of ``tile_cells`` cells and covers each tile on its
own (no rectangle crosses a tile border), so the physics can materialise only the tiles near its
agents (:meth:`ObstacleTiles.near`). The union of the rectangles of any set of tiles is exactly the
blocked cells inside those tiles.

Pure: numpy only, no physics and no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import OccupancyGrid

__all__ = [
    "ObstacleTiles",
    "border",
    "cell_rectangles",
    "rectangles",
    "tile_obstacles",
    "tiled_cell_rectangles",
]

_CLOSED = 1e-9  # [m] a tile this much beyond the margin still counts as near


def _merge_rows(occupied: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Run-length per row, then merge runs with the same ``[ix0, ix1)`` in consecutive rows.

    ``occupied`` ``(H, W)`` bool. Returns ``(R, 4)`` int64 rows ``(ix0, iy0, ix1, iy1)``,
    half-open cell ranges. Fully vectorised: the runs come from one ``diff`` of the padded
    rows; sorting them by ``(ix0, ix1, iy)`` puts vertically mergeable runs next to each other,
    and a new rectangle starts wherever the span changes or a row is skipped.
    """
    h, w = occupied.shape
    padded = np.zeros((h, w + 2), dtype=np.int8)
    padded[:, 1:-1] = occupied
    step = np.diff(padded, axis=1)
    rows, x0 = np.nonzero(step == 1)
    _, x1 = np.nonzero(step == -1)  # same row-major order, so the i-th end closes the i-th start
    order = np.lexsort((rows, x1, x0))
    rows, x0, x1 = rows[order], x0[order], x1[order]
    starts = np.ones(len(rows), dtype=bool)
    starts[1:] = (x0[1:] != x0[:-1]) | (x1[1:] != x1[:-1]) | (rows[1:] != rows[:-1] + 1)
    first = np.flatnonzero(starts)
    last = np.append(first[1:], len(rows)) - 1
    return np.stack([x0[first], rows[first], x1[first], rows[last] + 1], axis=1).astype(np.int64)


def cell_rectangles(occupied: NDArray[np.bool_]) -> NDArray[np.int64]:
    """Greedy rectangle cover of the True cells of a bool array ``occupied[iy, ix]`` ``(H, W)``.

    Returns ``(R, 4)`` int64 rows ``(ix0, iy0, ix1, iy1)`` in cells, half-open
    (``ix0 <= ix < ix1``, ``iy0 <= iy < iy1``), pairwise disjoint, whose union is exactly the
    True cells. Rows are sorted by ``(iy0, ix0)`` so the result does not depend on which scan
    direction won.
    """
    occ = np.ascontiguousarray(occupied, dtype=np.bool_)
    if occ.ndim != 2:
        raise ValueError(f"occupied must be a 2-D bool array, got shape {occ.shape}")
    if not occ.any():
        return np.zeros((0, 4), dtype=np.int64)
    by_rows = _merge_rows(occ)
    by_cols = _merge_rows(np.ascontiguousarray(occ.T))[:, [1, 0, 3, 2]]
    best = by_rows if len(by_rows) <= len(by_cols) else by_cols
    order = np.lexsort((best[:, 0], best[:, 1]))
    return np.ascontiguousarray(best[order])


def rectangles(grid: OccupancyGrid) -> NDArray[np.float64]:
    """Rectangles covering exactly the blocked cells of ``grid``.

    Returns ``(R, 4)`` float64 rows ``(x0, y0, x1, y1)`` [m, world frame], pairwise disjoint
    interiors, union = the blocked cells' squares. The map border is not included: see
    :func:`border`.
    """
    cells = cell_rectangles(grid.occupied).astype(np.float64)
    ox, oy = grid.origin
    res = grid.resolution
    out = cells * res + np.array([ox, oy, ox, oy])
    return np.ascontiguousarray(out, dtype=np.float64)


def border(grid: OccupancyGrid, thickness: float | None = None) -> NDArray[np.float64]:
    """Four boxes just outside the map extent, so that nothing leaves the map.

    Args:
        grid: the map.
        thickness: wall thickness [m]; default ``max(1.0, 4 * resolution)``, thick enough that
            a body moving at a few m/s with a 0.01 s step cannot tunnel through it.

    Returns:
        ``(4, 4)`` float64 rows ``(x0, y0, x1, y1)`` [m, world frame]: left, right, bottom,
        top. Their inner faces lie on the map boundary; left and right span the corners.
    """
    t = max(1.0, 4.0 * grid.resolution) if thickness is None else float(thickness)
    if not (np.isfinite(t) and t > 0):
        raise ValueError(f"border thickness must be a positive number of metres, got {thickness!r}")
    xmin, xmax, ymin, ymax = grid.extent
    return np.array(
        [
            [xmin - t, ymin - t, xmin, ymax + t],
            [xmax, ymin - t, xmax + t, ymax + t],
            [xmin, ymin - t, xmax, ymin],
            [xmin, ymax, xmax, ymax + t],
        ],
        dtype=np.float64,
    )


def tiled_cell_rectangles(
    occupied: NDArray[np.bool_], tile_cells: int
) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
    """Rectangle cover of the True cells of ``occupied[iy, ix]`` ``(H, W)`` in which no rectangle
    crosses the border of a ``tile_cells`` x ``tile_cells`` tile.

    Tile ``(tx, ty)`` holds the cells ``tx * tile_cells <= ix < (tx + 1) * tile_cells`` (likewise
    for ``iy``); tiles are numbered ``ty * ntx + tx`` with ``ntx = ceil(W / tile_cells)``.
    The cover is :func:`cell_rectangles` of the grid with an empty row and column inserted at
    every tile border, mapped back, so it is vectorised and exact.

    Returns:
        ``(cells, tile)``: ``(R, 4)`` int64 rows ``(ix0, iy0, ix1, iy1)`` [cells, half-open],
        pairwise disjoint, union = the True cells, sorted by tile and then ``(iy0, ix0)``; and
        ``(R,)`` int64, the tile of each rectangle.
    """
    occ = np.asarray(occupied, dtype=np.bool_)
    if occ.ndim != 2:
        raise ValueError(f"occupied must be a 2-D bool array, got shape {occ.shape}")
    if not (isinstance(tile_cells, (int, np.integer)) and tile_cells >= 1):
        raise ValueError(f"tile_cells must be an integer >= 1, got {tile_cells!r}")
    t = int(tile_cells)
    h, w = occ.shape
    ntx = -(-w // t)
    iy, ix = np.arange(h), np.arange(w)
    spread = np.zeros((h + h // t, w + w // t), dtype=np.bool_)
    spread[np.ix_(iy + iy // t, ix + ix // t)] = occ
    cover = cell_rectangles(spread)
    # A rectangle never contains an inserted separator, so its first and last cells map back
    # with e -> e - e // (t + 1).
    first = cover[:, 0:2]
    last = cover[:, 2:4] - 1
    lo = first - first // (t + 1)
    hi = last - last // (t + 1) + 1
    cells = np.concatenate([lo, hi], axis=1)
    tile = (cells[:, 1] // t) * ntx + cells[:, 0] // t
    order = np.lexsort((cells[:, 0], cells[:, 1], tile))
    return np.ascontiguousarray(cells[order]), np.ascontiguousarray(tile[order])


@dataclass(frozen=True, eq=False)
class ObstacleTiles:
    """The blocked cells' rectangles, partitioned into square tiles.

    Attributes:
        boxes: ``(R, 4)`` float64 rows ``(x0, y0, x1, y1)`` [m, world frame], sorted by tile;
            each lies inside one tile, disjoint interiors, union = the blocked cells.
        start: ``(T + 1,)`` int64; the boxes of tile ``k`` are ``boxes[start[k]:start[k + 1]]``.
        bounds: ``(T, 4)`` float64 tile squares ``(x0, y0, x1, y1)`` [m, world frame], cut at
            the map extent; tile ``k = ty * ntx + tx``.
        shape: ``(nty, ntx)`` tiles.
        size: tile edge [m] (``tile_cells * resolution``).
        origin: world position [m] of the lower-left corner of tile ``(0, 0)`` (the map origin).
    """

    boxes: NDArray[np.float64]
    start: NDArray[np.int64]
    bounds: NDArray[np.float64]
    shape: tuple[int, int]
    size: float
    origin: tuple[float, float]

    @property
    def count(self) -> int:
        """Number of tiles ``T``."""
        return self.shape[0] * self.shape[1]

    def tile_boxes(self, k: int) -> NDArray[np.float64]:
        """``(n, 4)`` boxes [m, world frame] of tile ``k``."""
        return self.boxes[int(self.start[k]) : int(self.start[k + 1])]

    def near(self, positions: ArrayLike, margin: float) -> NDArray[np.bool_]:
        """Tiles whose square comes within ``margin`` [m] of any of ``positions`` ``(N, 2)``
        [m, world frame], in the max-norm (a superset of the Euclidean test; closed).

        Returns ``(T,)`` bool. Vectorised and O(N + T): each point marks its block of tiles in
        a 2-D difference array, one cumulative sum per axis resolves them. Points off the map
        mark the tiles at its edge.
        """
        p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        nty, ntx = self.shape
        out = np.zeros(self.count, dtype=np.bool_)
        if len(p) == 0:
            return out
        if not (np.isfinite(margin) and margin >= 0):
            raise ValueError(f"margin must be a finite number of metres >= 0, got {margin!r}")
        q = (p - np.asarray(self.origin)) / self.size
        # closed, up to _CLOSED [m]: a point exactly on a tile border (or margin away from it)
        # also marks the tile on the other side
        m = (margin + _CLOSED) / self.size
        tx0 = np.clip(np.floor(q[:, 0] - m), 0, ntx - 1).astype(np.int64)
        tx1 = np.clip(np.floor(q[:, 0] + m), 0, ntx - 1).astype(np.int64)
        ty0 = np.clip(np.floor(q[:, 1] - m), 0, nty - 1).astype(np.int64)
        ty1 = np.clip(np.floor(q[:, 1] + m), 0, nty - 1).astype(np.int64)
        diff = np.zeros((nty + 1, ntx + 1), dtype=np.int64)
        np.add.at(diff, (ty0, tx0), 1)
        np.add.at(diff, (ty0, tx1 + 1), -1)
        np.add.at(diff, (ty1 + 1, tx0), -1)
        np.add.at(diff, (ty1 + 1, tx1 + 1), 1)
        marked = diff.cumsum(axis=0).cumsum(axis=1)[:nty, :ntx] > 0
        return np.ascontiguousarray(marked.reshape(-1))


def tile_obstacles(grid: OccupancyGrid, tile_cells: int) -> ObstacleTiles:
    """The blocked cells of ``grid`` as :class:`ObstacleTiles` of ``tile_cells`` x ``tile_cells``
    cells (the map border is not included: see :func:`border`)."""
    cells, tile = tiled_cell_rectangles(grid.occupied, tile_cells)
    t = int(tile_cells)
    res = grid.resolution
    ox, oy = grid.origin
    nty, ntx = -(-grid.height // t), -(-grid.width // t)
    count = nty * ntx
    start = np.searchsorted(tile, np.arange(count + 1)).astype(np.int64)
    boxes = cells.astype(np.float64) * res + np.array([ox, oy, ox, oy])
    k = np.arange(count)
    tx, ty = k % ntx, k // ntx
    bounds = np.stack(
        [
            ox + tx * t * res,
            oy + ty * t * res,
            ox + np.minimum((tx + 1) * t, grid.width) * res,
            oy + np.minimum((ty + 1) * t, grid.height) * res,
        ],
        axis=1,
    ).astype(np.float64)
    return ObstacleTiles(
        boxes=np.ascontiguousarray(boxes),
        start=start,
        bounds=np.ascontiguousarray(bounds),
        shape=(nty, ntx),
        size=t * res,
        origin=(ox, oy),
    )
