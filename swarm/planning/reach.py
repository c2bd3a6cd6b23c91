"""Can a disc of radius r get from a start to a goal at all? Checked before a body is made.

The world asks this of every spawn request (``world/process.py``), so that an agent whose goal
is off the map, inside a wall or cut off from its start is refused at the door, with the reason,
instead of getting a body that it then cannot drive anywhere.

It answers as :class:`~swarm.planning.thetastar.ThetaStar` would, without searching: a point is
usable when it lies in the map and in the closed square of a free cell of the grid inflated by
the radius (``OccupancyGrid.inflate``, the planner's own test), and two usable points are
connected when one of the free cells around the start and one around the goal are in the same
4-connected component of free cells. That is the planner's connectivity: a path may cross from a
free cell into an edge neighbour, never through a corner where only two diagonal cells are free
(a double corner, rule 3 of :mod:`swarm.planning.thetastar`). The components are labelled once
per radius (``scipy.ndimage.label``) and kept, so each request costs a few array lookups.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import OccupancyGrid

__all__ = ["Reachability", "Refusal"]


@dataclass(frozen=True)
class Refusal:
    """Why a start/goal pair cannot be driven. ``bad_input``: the request itself is wrong (a
    point outside the map or in an inflated obstacle: exit 2, as ``swarm plan``); otherwise the
    goal is valid but cannot be reached from the start (exit 3, "no path")."""

    reason: str
    bad_input: bool


class Reachability:
    """Reachability on ``grid`` for discs of any radius [m] (module docstring)."""

    def __init__(self, grid: OccupancyGrid) -> None:
        self.grid = grid
        self._labels: dict[float, tuple[OccupancyGrid, NDArray[np.int32]]] = {}

    def _components(self, radius: float) -> tuple[OccupancyGrid, NDArray[np.int32]]:
        got = self._labels.get(radius)
        if got is None:
            from scipy import ndimage

            inflated = self.grid.inflate(radius)
            labels, _n = ndimage.label(~inflated.occupied)  # 4-connected (the default cross)
            got = self._labels[radius] = (inflated, labels.astype(np.int32))
        return got

    def _cells(self, labels: NDArray[np.int32], p: NDArray[np.float64]) -> set[int]:
        """Component labels of the free cells a path may leave ``p`` through: those whose closed
        square holds it, and on a double corner only the planner's one (rule 4 of
        :mod:`swarm.planning.thetastar`: the lower-right cell, else the upper-right)."""
        q = self.grid.world_to_lattice(p)
        xs = [int(q[0]) - 1, int(q[0])] if q[0] == math.floor(q[0]) else [math.floor(q[0])]
        ys = [int(q[1]) - 1, int(q[1])] if q[1] == math.floor(q[1]) else [math.floor(q[1])]
        h, w = labels.shape

        def label(ix: int, iy: int) -> int:
            return int(labels[iy, ix]) if 0 <= ix < w and 0 <= iy < h else 0

        if len(xs) == 2 and len(ys) == 2:
            i, j = xs[1], ys[1]
            ne, nw, se, sw = label(i, j), label(i - 1, j), label(i, j - 1), label(i - 1, j - 1)
            if (ne and sw and not nw and not se) or (nw and se and not ne and not sw):
                return {se} if se else {ne}
        return {label(ix, iy) for ix in xs for iy in ys} - {0}

    def refusal(self, start: ArrayLike, goal: ArrayLike, radius: float) -> Refusal | None:
        """``None`` when a disc of ``radius`` [m] can be planned from ``start`` to ``goal``
        [m, world frame]; otherwise the :class:`Refusal`."""
        if not (isinstance(radius, (int, float)) and np.isfinite(radius) and radius > 0):
            return Refusal(f"radius must be a positive number of metres, got {radius!r}", True)
        inflated, labels = self._components(float(radius))
        found: dict[str, set[int]] = {}
        for name, xy in (("start", start), ("goal", goal)):
            p = np.asarray(xy, dtype=np.float64)
            if p.shape != (2,) or not np.all(np.isfinite(p)):
                return Refusal(f"{name} must be two finite numbers [m], got {xy!r}", True)
            where = f"{name} ({p[0]:g}, {p[1]:g})"
            if not bool(self.grid.contains(p)):
                xmin, xmax, ymin, ymax = self.grid.extent
                return Refusal(f"{where} is outside the map (x in [{xmin:g}, {xmax:g}], y in "
                               f"[{ymin:g}, {ymax:g}] m)", True)  # fmt: skip
            if not bool(inflated.is_free(p)):
                what = f"closer than the radius {radius:g} m to an obstacle or the map border"
                if not bool(self.grid.is_free(p)):
                    what = "inside an obstacle"
                return Refusal(f"{where} is {what}", True)
            found[name] = self._cells(labels, p)
        if not found["start"] & found["goal"]:
            return Refusal(
                f"no path: goal {tuple(float(v) for v in np.asarray(goal))} cannot be reached "
                f"from start {tuple(float(v) for v in np.asarray(start))} by a disc of radius "
                f"{radius:g} m (they are in separate free regions of the map)",
                False,
            )
        return None
