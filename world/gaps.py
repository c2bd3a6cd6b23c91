"""Exact gaps: between discs, and between a disc and the blocked cells of a grid.

No physics: the world measures with these after each step (``World.min_separation``,
``World.min_obstacle_gap`` in lazy mode) and refuses spawns that overlap.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pymunk
from numpy.typing import ArrayLike, NDArray
from scipy.spatial import cKDTree

from swarm.core.grid import OccupancyGrid

__all__ = [
    "distance_to_blocked",
    "distances_to_blocked",
    "grid_obstacle_gap",
    "min_surface_gap",
    "spawn_refusal",
]

_WINDOW_CELLS = 1 << 22  # cells looked at in one vectorised nearest-blocked-cell query
_ALL_PAIRS_MAX = 128  # up to this many agents the minimum gap checks all pairs at once


def min_surface_gap(positions: ArrayLike, radii: ArrayLike) -> float:
    """Smallest surface-to-surface gap ``|p_i - p_j| - r_i - r_j`` [m] over all pairs ``i < j``.

    Args:
        positions: ``(N, 2)`` disc centres [m].
        radii: ``(N,)`` disc radii [m].

    Returns:
        The gap [m] (negative = overlap); ``inf`` for fewer than two discs. Exact: up to
        128 discs all pairs at once; above, a KD-tree finds an upper bound from nearest
        neighbours and then every pair that could beat it.
    """
    p = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
    r = np.asarray(radii, dtype=np.float64).reshape(-1)
    n = len(p)
    if n < 2:
        return math.inf
    if n <= _ALL_PAIRS_MAX:
        i, j = np.triu_indices(n, k=1)
        d = np.hypot(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1])
        return float(np.min(d - r[i] - r[j]))
    tree = cKDTree(p)
    dist, nearest = tree.query(p, k=2)
    bound = float(np.min(dist[:, 1] - r - r[nearest[:, 1]]))
    pairs = tree.query_pairs(bound + 2.0 * float(r.max()) + 1e-9, output_type="ndarray")
    if len(pairs) == 0:
        return bound
    i, j = pairs[:, 0], pairs[:, 1]
    d = np.hypot(p[i, 0] - p[j, 0], p[i, 1] - p[j, 1])
    return min(bound, float(np.min(d - r[i] - r[j])))


def distance_to_blocked(grid: OccupancyGrid, point: NDArray[np.float64], reach: float) -> float:
    """Exact distance [m] from ``point`` [m, world frame] to the nearest blocked cell square or
    to the outside of the map, if that is below ``reach`` [m]; otherwise ``inf``.
    0 inside a blocked cell or outside the map."""
    res = grid.resolution
    q = grid.world_to_lattice(point)
    span = reach / res
    ix = np.arange(math.floor(q[0] - span) - 1, math.floor(q[0] + span) + 2)
    iy = np.arange(math.floor(q[1] - span) - 1, math.floor(q[1] + span) + 2)
    gx, gy = np.meshgrid(ix, iy)
    inside = (gx >= 0) & (gx < grid.width) & (gy >= 0) & (gy < grid.height)
    blocked = ~inside
    blocked[inside] = grid.occupied[gy[inside], gx[inside]]
    if not blocked.any():
        return math.inf
    dx = np.maximum(np.maximum(gx - q[0], q[0] - (gx + 1)), 0.0)
    dy = np.maximum(np.maximum(gy - q[1], q[1] - (gy + 1)), 0.0)
    d = float(np.min(np.hypot(dx, dy)[blocked])) * res
    return d if d < reach else math.inf


def distances_to_blocked(
    grid: OccupancyGrid, points: NDArray[np.float64], reach: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Exact distance [m] from each of ``points`` ``(K, 2)`` [m, world frame] to the nearest
    blocked cell square or the outside of the map, where it is below ``reach`` ``(K,)`` [m];
    otherwise ``inf``. 0 inside a blocked cell or outside the map. Vectorised over one window
    of cells around every point, as wide as the largest reach needs."""
    res = grid.resolution
    q = grid.world_to_lattice(points).reshape(-1, 2)
    span = math.ceil(float(np.max(reach)) / res) + 1
    chunk = max(1, _WINDOW_CELLS // (2 * span + 1) ** 2)
    if len(q) > chunk:  # bound the memory of the windows
        parts = [
            distances_to_blocked(grid, points[i : i + chunk], reach[i : i + chunk])
            for i in range(0, len(q), chunk)
        ]
        return np.concatenate(parts)
    offsets = np.arange(-span, span + 1)
    cx, cy = np.floor(q[:, 0]).astype(np.int64), np.floor(q[:, 1]).astype(np.int64)
    gx = cx[:, None, None] + offsets[None, None, :]
    gy = cy[:, None, None] + offsets[None, :, None]
    inside = (gx >= 0) & (gx < grid.width) & (gy >= 0) & (gy < grid.height)
    blocked = grid.occupied[np.clip(gy, 0, grid.height - 1), np.clip(gx, 0, grid.width - 1)]
    blocked = blocked | ~inside
    qx, qy = q[:, 0, None, None], q[:, 1, None, None]
    dx = np.maximum(np.maximum(gx - qx, qx - (gx + 1)), 0.0)
    dy = np.maximum(np.maximum(gy - qy, qy - (gy + 1)), 0.0)
    d = np.where(blocked, np.hypot(dx, dy), np.inf).min(axis=(1, 2)) * res
    out: NDArray[np.float64] = np.where(d < reach, d, np.inf)
    return out


def spawn_refusal(
    grid: OccupancyGrid,
    ids: Sequence[str],
    positions: NDArray[np.float64],
    radii: NDArray[np.float64],
    position: ArrayLike,
    radius: float,
    max_speed: float,
) -> str | None:
    """Why a disc of ``radius`` [m] and speed limit ``max_speed`` [m/s] cannot be placed at
    ``position`` [m, world frame] among the discs ``ids`` at ``positions`` ``(N, 2)`` with
    ``radii`` ``(N,)`` on ``grid``, or ``None`` when it can (see ``World.check_spawn``)."""
    if not (isinstance(radius, (int, float)) and math.isfinite(radius) and radius > 0):
        return f"radius must be a positive number of metres, got {radius!r}"
    if not (isinstance(max_speed, (int, float)) and math.isfinite(max_speed) and max_speed >= 0):
        return f"max_speed must be a non-negative number of m/s, got {max_speed!r}"
    p = np.asarray(position, dtype=np.float64)
    if p.shape != (2,) or not np.all(np.isfinite(p)):
        return f"position must be two finite numbers [m], got {position!r}"
    x, y = float(p[0]), float(p[1])
    xmin, xmax, ymin, ymax = grid.extent
    if not bool(grid.contains(p)):
        return (
            f"position ({x:g}, {y:g}) is outside the map "
            f"(x in [{xmin:g}, {xmax:g}], y in [{ymin:g}, {ymax:g}])"
        )
    near = distance_to_blocked(grid, p, float(radius))
    if near < radius - 1e-9:  # touching, up to rounding, is allowed
        inner = min(x - xmin, xmax - x, y - ymin, ymax - y)
        what = "the map border" if inner < radius and inner <= near else "an obstacle"
        return (
            f"a disc of radius {radius:g} m at ({x:g}, {y:g}) overlaps {what} "
            f"(nearest blocked point {near:.4g} m from its centre)"
        )
    if ids:
        d = np.hypot(positions[:, 0] - x, positions[:, 1] - y)
        gaps = d - radii - radius
        k = int(np.argmin(gaps))
        if gaps[k] < 0:
            return (
                f"a disc of radius {radius:g} m at ({x:g}, {y:g}) overlaps agent "
                f"{ids[k]!r} (surface gap {gaps[k]:.4g} m)"
            )
    return None


def grid_obstacle_gap(
    grid: OccupancyGrid,
    positions: NDArray[np.float64],
    radii: NDArray[np.float64],
    clearance: NDArray[np.float64],
    lower: NDArray[np.float64],
    best: float,
) -> float:
    """``best`` [m] lowered to the smallest exact gap between a disc (centres ``positions``
    ``(N, 2)``, ``radii`` ``(N,)``) and the blocked cell squares of ``grid``, looking only at
    the discs whose lower bound ``lower`` (N,) [m] could beat it; ``clearance`` (N,) [m] is the
    grid's clearance at each centre's cell.

    A point's distance to the nearest blocked square is <= centre clearance + point offset (<=
    half a diagonal). The disc with the smallest such upper bound goes first, so the others'
    windows of cells only reach as far as that gap (a few cells, once anything came near a
    wall)."""
    upper = clearance + grid.resolution - radii
    first = int(np.argmin(upper))
    for rows in (np.array([first]), np.flatnonzero(lower < best)):
        if len(rows) == 0 or not lower[rows].min() < best:
            continue
        reaches = clearance[rows] + grid.resolution
        if math.isfinite(best):
            reaches = np.minimum(reaches, best + radii[rows])
        d = distances_to_blocked(grid, positions[rows], reaches)
        best = min(best, float(np.min(d - radii[rows])))
    return best


def update_obstacle_gap(
    grid: OccupancyGrid,
    positions: NDArray[np.float64],
    radii: NDArray[np.float64],
    best: float,
    space: pymunk.Space | None,
    query: pymunk.ShapeFilter,
) -> float:
    """The smallest surface gap [m] between a disc and an obstacle so far: ``best`` lowered by
    the discs at ``positions`` whose clearance lower bound says they could beat it, with exact
    nearest-point queries in ``space`` (``None``: lazy obstacles, not every box is a shape, so
    the grid's cells are asked, :func:`grid_obstacle_gap`)."""
    cells = grid.world_to_cell(positions)
    ix = np.clip(cells[:, 0], 0, grid.width - 1)
    iy = np.clip(cells[:, 1], 0, grid.height - 1)
    # Point-to-nearest-blocked-square >= centre clearance - (point offset + half diagonal).
    clearance = grid.clearance[iy, ix]
    lower = clearance - math.sqrt(2.0) * grid.resolution - radii
    if space is None:
        return grid_obstacle_gap(grid, positions, radii, clearance, lower, best)
    xmin, xmax, ymin, ymax = grid.extent
    reach_all = math.hypot(xmax - xmin, ymax - ymin) + 1.0
    for k in np.flatnonzero(lower < best).tolist():
        r = float(radii[k])
        reach = (best + r) if math.isfinite(best) else reach_all
        x, y = float(positions[k, 0]), float(positions[k, 1])
        info = space.point_query_nearest((x, y), reach, query)
        if info is not None:
            best = min(best, float(info.distance) - r)
    return best
