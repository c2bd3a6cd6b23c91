"""Theta*: any-angle shortest paths on an occupancy grid.

Basic Theta* (Daniel, Nash, Koenig, Felner, "Theta*: Any-Angle Path Planning on Grids", JAIR 39,
2010) on the lattice of cell *corners*, with a continuous start and goal.

Search graph
    The vertices are the corners ``(i, j)``, ``0 <= i <= W``, ``0 <= j <= H`` (corner ``(i, j)`` is
    the world point ``origin + (i, j) * resolution``), plus the start and the goal as two extra
    vertices. A corner is usable when at least one of its four cells is free. Each corner has up to
    eight unit moves (the same line-of-sight rules below, applied to a unit step). The start is
    joined to the corners of the free cell(s) it lies in, the goal likewise. When a vertex ``s``
    with parent ``p`` is expanded, a neighbour ``n`` gets parent ``p`` if ``p`` sees ``n`` (path 2
    of the paper), otherwise parent ``s`` (path 1). The heuristic is the Euclidean distance to the
    goal. A straight start-goal line of sight is tried first.

Line of sight (the rules of the GPPC any-angle track and of ``docs/contract.md``)
    1. a segment never enters the interior of a blocked cell;
    2. it never runs along an edge shared by two blocked cells (outside the map counts as
       blocked, so never along the border next to a blocked cell);
    3. it never passes *through* a double corner: a lattice point where exactly two diagonally
       touching cells are blocked. A straight segment whose relative interior contains such a
       point always goes from one free quadrant to the other, so that is the test. A path may
       still end or start there, and a double corner is never a turning point of a path (a turn
       there would also pass from one free quadrant to the other; Theta* never needs one).
    A path may touch corners of blocked cells and run along their edges otherwise.
    4. A start or goal lying exactly on a double corner may only leave/enter through the closed
       quadrant of its *lower-right* cell (x+, y-) in our y-up world frame: the GPPC "south-east"
       rule, written in their y-down frame, where a corner is the top-left corner of its own cell.
       If that cell is blocked (the other diagonal orientation), the upper-right cell (x+, y+) is
       used instead.

Numbers: all geometry runs in lattice units (a corner is an integer point); the line-of-sight
kernel compares crossing parameters by cross-multiplication, without division, so it is exact
for integer and half-integer end points (cell corners and cell centres). The search is a numba
kernel with a binary heap over flat arrays; its compiled code is cached on disk
(``cache=True``), so a fresh process pays only the cache load on its first plan.

This module is pure: numpy only; the kernels are in :mod:`swarm.planning.thetastar_numba`
(numba JIT, or the ahead-of-time build of :mod:`swarm.core.native` where it is current).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import OccupancyGrid
from swarm.core.native import twin

__all__ = [
    "KIND_CORNER",
    "KIND_DOUBLE",
    "KIND_UNUSABLE",
    "NoPathError",
    "PlannedPath",
    "ThetaStar",
    "plan",
]

KIND_UNUSABLE = 0
"""A lattice corner none of whose four cells is free."""
KIND_CORNER = 1
"""A usable corner."""
KIND_DOUBLE = 2
"""A double corner: exactly two diagonally touching cells are blocked (rule 3)."""


class NoPathError(Exception):
    """The goal cannot be reached from the start (on the inflated grid)."""


@dataclass(frozen=True, eq=False)
class PlannedPath:
    """A planned path.

    Attributes:
        waypoints: ``(K, 2)`` float64 array of positions [m, world frame], ``K >= 2``; the first row
            is the start, the last row the goal. For ``start == goal`` it is ``[start, goal]``.
        length: sum of the segment lengths [m].
    """

    waypoints: NDArray[np.float64]
    length: float


# --------------------------------------------------------------------------- Python side
def _lattice_tables(
    occupied: NDArray[np.bool_],
) -> tuple[NDArray[np.uint8], NDArray[np.uint8], NDArray[np.uint8]]:
    """Padded blocked cells, the kind of every corner and its unit-move bit mask.

    Returns ``blk`` ``(H+2, W+2)`` (1 = blocked, border blocked), ``kind`` (flat, ``(H+1)*(W+1)``:
    0 unusable, 1 corner, 2 double corner) and ``nbmask`` (flat, bit ``k`` = unit move
    ``k`` of ``thetastar_numba._DX/_DY`` allowed).
    """
    h, w = occupied.shape
    blk = np.ones((h + 2, w + 2), dtype=np.uint8)
    blk[1:-1, 1:-1] = occupied
    free = blk == 0
    ne = free[1:, 1:]  # cell (i, j) of corner (i, j)
    nw = free[1:, :-1]  # cell (i-1, j)
    se = free[:-1, 1:]  # cell (i, j-1)
    sw = free[:-1, :-1]  # cell (i-1, j-1)
    usable = ne | nw | se | sw
    double = (ne & sw & ~nw & ~se) | (nw & se & ~ne & ~sw)
    kind = np.where(double, KIND_DOUBLE, np.where(usable, KIND_CORNER, KIND_UNUSABLE))
    moves = [
        se | ne,  # (+1, 0): along y = j, cells (i, j-1) and (i, j)
        ne,  # (+1, +1)
        nw | ne,  # (0, +1)
        nw,  # (-1, +1)
        sw | nw,  # (-1, 0)
        sw,  # (-1, -1)
        sw | se,  # (0, -1)
        se,  # (+1, -1)
    ]
    mask = np.zeros((h + 1, w + 1), dtype=np.uint8)
    for bit, ok in enumerate(moves):
        mask |= ok.astype(np.uint8) << np.uint8(bit)
    return blk, kind.astype(np.uint8).ravel(), mask.ravel()


class ThetaStar:
    """Theta* planner for one map and one robot radius.

    The grid is inflated once by ``radius`` [m] (:meth:`OccupancyGrid.inflate`) and the lattice
    tables and search buffers are kept, so repeated :meth:`plan` calls cost only the search.
    Not thread-safe (the buffers are shared between queries).
    """

    def __init__(self, grid: OccupancyGrid, radius: float = 0.0) -> None:
        if not (math.isfinite(radius) and radius >= 0):
            raise ValueError(f"radius must be a finite number >= 0 [m], got {radius!r}")
        self.grid = grid
        self.radius = float(radius)
        self.inflated = grid.inflate(radius)
        self._blk, self._kind, self._nbmask = _lattice_tables(self.inflated.occupied)
        self._w1 = grid.width + 1
        nlat = self._kind.shape[0]
        n = nlat + 2
        self._g = np.zeros(n, dtype=np.float64)
        self._parent = np.zeros(n, dtype=np.int64)
        self._stamp = np.zeros(n + nlat, dtype=np.int64)
        self._heap = np.zeros(n, dtype=np.int64)
        self._hpos = np.full(n, -1, dtype=np.int64)
        self._hkey = np.zeros(n, dtype=np.float64)
        self._out = np.zeros(n, dtype=np.int64)
        self._gen = 0

    # ------------------------------------------------------------------ helpers
    def _check_point(self, name: str, xy: ArrayLike) -> NDArray[np.float64]:
        p = np.asarray(xy, dtype=np.float64)
        if p.shape != (2,) or not np.all(np.isfinite(p)):
            raise ValueError(f"{name} must be a finite (x, y) position [m], got {xy!r}")
        grid = self.inflated
        if not bool(grid.contains(p)):
            xmin, xmax, ymin, ymax = grid.extent
            raise ValueError(
                f"{name} ({p[0]:g}, {p[1]:g}) is outside the map "
                f"[{xmin:g}, {xmax:g}] x [{ymin:g}, {ymax:g}] m ({self.grid.source})"
            )
        if not bool(grid.is_free(p)):
            why = "inside an obstacle"
            if self.radius > 0 and bool(self.grid.is_free(p)):
                why = f"closer than the robot radius {self.radius:g} m to an obstacle"
            raise ValueError(f"{name} ({p[0]:g}, {p[1]:g}) is {why} ({self.grid.source})")
        return p

    def _cells_of(self, q: NDArray[np.float64]) -> tuple[list[tuple[int, int]], tuple[int, int]]:
        """Free cells whose closed square holds lattice point ``q``, and the rule-4 quadrant."""
        xs = [int(q[0]) - 1, int(q[0])] if q[0] == math.floor(q[0]) else [math.floor(q[0])]
        ys = [int(q[1]) - 1, int(q[1])] if q[1] == math.floor(q[1]) else [math.floor(q[1])]
        occ = self.inflated.occupied
        h, w = occ.shape
        cells = [
            (ix, iy) for ix in xs for iy in ys if 0 <= ix < w and 0 <= iy < h and not occ[iy, ix]
        ]
        quad = (0, 0)
        if len(xs) == 2 and len(ys) == 2:
            i, j = int(q[0]), int(q[1])
            if self._kind[j * self._w1 + i] == KIND_DOUBLE:
                own = (i, j - 1) if (i, j - 1) in cells else (i, j)  # lower-right, else upper-right
                cells = [own]
                quad = (1, -1) if own[1] == j - 1 else (1, 1)
        return cells, quad

    def _links(self, cells: list[tuple[int, int]]) -> NDArray[np.int64]:
        ids = {(iy + b) * self._w1 + ix + a for ix, iy in cells for a in (0, 1) for b in (0, 1)}
        return np.array(sorted(ids), dtype=np.int64)

    # ------------------------------------------------------------------ public
    def plan(self, start: ArrayLike, goal: ArrayLike) -> PlannedPath:
        """Shortest any-angle path from ``start`` to ``goal`` [m, world frame].

        Raises:
            ValueError: a point is not a finite (x, y), lies outside the map or is not free in
                the inflated grid.
            NoPathError: the goal cannot be reached.
        """
        s = self._check_point("start", start)
        t = self._check_point("goal", goal)
        if np.array_equal(s, t):
            return PlannedPath(np.stack([s, t]), 0.0)
        res = self.grid.resolution
        origin = np.asarray(self.grid.origin, dtype=np.float64)
        qs = (s - origin) / res
        qt = (t - origin) / res
        s_cells, s_quad = self._cells_of(qs)
        t_cells, t_quad = self._cells_of(qt)
        pts = np.stack([qs, qt])
        quad = np.array([s_quad, t_quad], dtype=np.int64)
        self._gen += 1
        count = _search()(
            self._blk,
            self._kind,
            self._nbmask,
            self._w1,
            pts,
            quad,
            self._links(s_cells),
            self._links(t_cells),
            self._g,
            self._parent,
            self._stamp,
            self._heap,
            self._hpos,
            self._hkey,
            self._gen,
            self._out,
        )
        if count == 0:
            raise NoPathError(
                f"no path from ({s[0]:g}, {s[1]:g}) to ({t[0]:g}, {t[1]:g}) on {self.grid.source}"
                + (f" for radius {self.radius:g} m" if self.radius > 0 else "")
            )
        return self._to_path(self._out[:count][::-1], qs, qt, s, t)

    def _to_path(
        self,
        ids: NDArray[np.int64],
        qs: NDArray[np.float64],
        qt: NDArray[np.float64],
        s: NDArray[np.float64],
        t: NDArray[np.float64],
    ) -> PlannedPath:
        nlat = self._kind.shape[0]
        lat = np.stack([ids % self._w1, ids // self._w1], axis=1).astype(np.float64)
        lat[ids == nlat] = qs
        lat[ids == nlat + 1] = qt
        keep = np.ones(len(lat), dtype=bool)
        keep[1:] = np.any(lat[1:] != lat[:-1], axis=1)  # zero-length links at lattice start/goal
        lat = lat[keep]
        way = np.asarray(self.grid.origin, dtype=np.float64) + lat * self.grid.resolution
        way[0] = s  # exact user input, no round trip through lattice units
        way[-1] = t
        length = float(np.sum(np.hypot(*np.diff(way, axis=0).T)))
        way.setflags(write=False)
        return PlannedPath(way, length)


def _search() -> Callable[..., int]:
    """The compiled search kernel (resolved on first use: the planner's import loads no numba)."""
    global _SEARCH
    if _SEARCH is None:
        _SEARCH = twin("swarm.planning.thetastar_numba", "theta_star_search")
    return _SEARCH


_SEARCH: Callable[..., int] | None = None


def plan(
    grid: OccupancyGrid, start: ArrayLike, goal: ArrayLike, radius: float = 0.0
) -> PlannedPath:
    """Theta* path from ``start`` to ``goal`` [m, world frame] for a disc robot of ``radius`` [m].

    Convenience for a single query; keep a :class:`ThetaStar` to plan many on the same map.
    Raises ``ValueError`` for a start/goal outside the map or in an (inflated) obstacle and
    :class:`NoPathError` when the goal is unreachable.
    """
    return ThetaStar(grid, radius).plan(start, goal)
