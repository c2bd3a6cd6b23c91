"""Planning around robots parked in the way: their discs as temporary obstacles.

A robot parked on its goal (or dead) is an obstacle the static map does not know. When it sits
in a narrow passage that an agent's path runs through, the reactive controller alone cannot get
past it; a plan on the map with the parked robot's disc as an obstacle finds the way around
(:func:`plan_around`). The disc is stamped into a copy of the map (:func:`stamp_discs`, every
cell whose square meets the disc) and the planner inflates it by the agent's own radius, as any
wall: the agent's centre keeps at least both radii from the parked robot's.

The agent is usually close to the robot it is stuck behind, closer than the planner's exact
whole-cell inflation admits; it then plans from the nearest point that is free with the disc
(:func:`nearest_free`, within a short reach, reachable in a straight line on the map without
the disc) and the path starts with the step there.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from swarm.core.grid import OccupancyGrid
from swarm.planning.thetastar import NoPathError, PlannedPath, ThetaStar

__all__ = ["Disc", "nearest_free", "plan_around", "stamp_discs"]

Disc = tuple[float, float, float]
"""``(x, y, radius)`` [m, world frame] of a robot treated as an obstacle."""


def stamp_discs(grid: OccupancyGrid, discs: Sequence[Disc]) -> OccupancyGrid:
    """A copy of ``grid`` with every cell whose square meets one of ``discs`` blocked."""
    if not discs:
        return grid
    occ = np.array(grid.occupied, dtype=np.bool_)
    res = grid.resolution
    ox, oy = grid.origin
    h, w = occ.shape
    for x, y, r in discs:
        i0 = max(math.floor((x - r - ox) / res), 0)
        i1 = min(math.floor((x + r - ox) / res), w - 1)
        j0 = max(math.floor((y - r - oy) / res), 0)
        j1 = min(math.floor((y + r - oy) / res), h - 1)
        if i0 > i1 or j0 > j1:
            continue
        ix = np.arange(i0, i1 + 1)
        iy = np.arange(j0, j1 + 1)
        # distance from the centre to the nearest point of each cell's square
        dx = np.maximum(np.maximum(ox + ix * res - x, x - (ox + (ix + 1) * res)), 0.0)
        dy = np.maximum(np.maximum(oy + iy * res - y, y - (oy + (iy + 1) * res)), 0.0)
        meets = dy[:, None] ** 2 + dx[None, :] ** 2 < r * r
        occ[j0 : j1 + 1, i0 : i1 + 1] |= meets
    return OccupancyGrid(occ, res, grid.origin, f"{grid.source} (with {len(discs)} parked robots)")


def nearest_free(
    planner: ThetaStar, free_map: OccupancyGrid, point: tuple[float, float], reach: float
) -> tuple[float, float] | None:
    """The centre of the cell nearest to ``point`` [m] that is free for ``planner`` (its map
        inflated by its radius), within ``reach`` [m], whose straight segment from ``point`` is
        free on ``free_map`` (already inflated: the map without the discs) and misses the discs
    themselves (``planner.grid``); ``None`` if none."""
    inflated = planner.inflated
    res = inflated.resolution
    ox, oy = inflated.origin
    px, py = point
    n = math.ceil(reach / res)
    ci = math.floor((px - ox) / res)
    cj = math.floor((py - oy) / res)
    h, w = inflated.occupied.shape
    cand: list[tuple[float, float, float]] = []
    for j in range(max(cj - n, 0), min(cj + n, h - 1) + 1):
        for i in range(max(ci - n, 0), min(ci + n, w - 1) + 1):
            if inflated.occupied[j, i]:
                continue
            x, y = ox + (i + 0.5) * res, oy + (j + 0.5) * res
            d = math.hypot(x - px, y - py)
            if d <= reach:
                cand.append((d, x, y))
    for _, x, y in sorted(cand):
        q = (x, y)
        if _segment_free(free_map, point, q) and _segment_free(planner.grid, point, q):
            return q
    return None


def _segment_free(grid: OccupancyGrid, a: tuple[float, float], b: tuple[float, float]) -> bool:
    """Whether the segment ``ab`` stays in free cells of ``grid`` (sampled at a fifth of a
    cell)."""
    length = math.hypot(b[0] - a[0], b[1] - a[1])
    k = max(math.ceil(5.0 * length / grid.resolution), 1)
    t = np.linspace(0.0, 1.0, k + 1)
    pts = np.stack([a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])], axis=1)
    return bool(np.all(grid.contains(pts)) and np.all(grid.is_free(pts)))


def plan_around(
    grid: OccupancyGrid,
    radius: float,
    start: tuple[float, float],
    goal: tuple[float, float],
    discs: Sequence[Disc],
) -> PlannedPath:
    """Theta* from ``start`` to ``goal`` for a robot of ``radius`` [m] on ``grid`` with
    ``discs`` as obstacles. A start that only the discs' inflation covers is left by the
    shortest straight step to a free point (within ``2 radius + 2 cells``), as is a start
    that the whole-cell inflation of the map alone covers (up to a cell diagonal). Raises
    :class:`~swarm.planning.thetastar.NoPathError` (no way around, or the goal is covered)
    or ``ValueError`` (the start or goal is not free on ``grid`` itself)."""
    planner = ThetaStar(stamp_discs(grid, discs), radius)
    s = (float(start[0]), float(start[1]))
    if bool(planner.inflated.is_free(np.array(s))):
        return planner.plan(s, goal)
    if not bool(planner.inflated.is_free(np.array(goal, dtype=np.float64))):
        raise NoPathError(f"the goal {tuple(goal)} is covered by a parked robot")
    free_map = grid.inflate(radius)
    if not bool(free_map.is_free(np.array(s))):
        # the exact whole-cell inflation blocks points up to a cell diagonal clear of a wall
        free_map = grid.inflate(max(radius - math.sqrt(2.0) * grid.resolution, 0.0))
        if not bool(free_map.is_free(np.array(s))):
            raise ValueError(f"start {s} is closer than the robot radius {radius:g} m to the map")
    step = nearest_free(planner, free_map, s, 2.0 * radius + 2.0 * grid.resolution)
    if step is None:
        raise NoPathError(f"no free point near {s} with the parked robots as obstacles")
    path = planner.plan(step, goal)
    wp = np.vstack([np.array([s]), path.waypoints])
    return PlannedPath(wp, float(path.length) + math.hypot(step[0] - s[0], step[1] - s[1]))
