"""The occupancy grid: one type for every map, every planner and every field.

Conventions (see ``docs/contract.md``):

* ``occupied[iy, ix]`` is ``True`` for a blocked cell. Row ``iy = 0`` is the *bottom* row, so the
  array is indexed in the world frame (x right, y up), not in image order.
* Cell ``(ix, iy)`` is the closed square
  ``[ox + ix*res, ox + (ix+1)*res] x [oy + iy*res, oy + (iy+1)*res]`` where ``(ox, oy)`` is the
  origin [m, world frame] of the lower-left corner of cell ``(0, 0)``.
* Cell corners form the lattice ``(i, j)``, ``0 <= i <= W``, ``0 <= j <= H``; corner ``(i, j)`` is
  the world point ``origin + (i, j) * res``.
* Everything outside the map counts as blocked.

This module is pure numpy: no plotting, no transport, no physics. Its distance transform is the
native build of :mod:`swarm.core.edt_numba` where there is one (:mod:`swarm.core.native`, so a
planning process needs no scipy), else ``scipy.ndimage`` (the same numbers, bit for bit).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.core.errors import InputError

__all__ = [
    "AUTO_MAX_CELLS",
    "AUTO_SHARE",
    "AUTO_TRIGGER",
    "MapError",
    "OccupancyGrid",
    "auto_subdivision",
    "subdivision_matters",
]

AUTO_SHARE = 0.1
"""Largest over-approximation of the inflation, as a share of the radius, that
:func:`auto_subdivision` aims at."""
AUTO_TRIGGER = 0.5
""":func:`auto_subdivision` subdivides only where a cell is wider than this share of the radius
(the project's maps at 0.1 m with 0.3 m robots are planned as they are)."""
AUTO_MAX_CELLS = 1_000_000
"""Most cells :func:`auto_subdivision` lets a subdivided grid have."""


def auto_subdivision(
    resolution: float,
    cells: int,
    radius: float,
    *,
    share: float = AUTO_SHARE,
    trigger: float = AUTO_TRIGGER,
    max_cells: int = AUTO_MAX_CELLS,
) -> int:
    """The factor ``k`` a grid of ``cells`` cells of ``resolution`` [m] is split by
    (:meth:`OccupancyGrid.subdivide`) for robots of ``radius`` [m].

    Exact inflation over whole cells (:meth:`OccupancyGrid.inflate`) blocks a cell when any
    point of it is closer than ``radius`` to an obstacle, so next to a straight wall it demands
    up to one cell more clearance than ``radius`` (a cell diagonal at a corner): a robot of
    radius 0.2 m on 0.5 m cells loses every cell that touches a wall, and one-cell doors close.
    The factor is 1 when ``resolution <= trigger * radius``; otherwise the smallest ``k`` with
    ``resolution / k <= share * radius``, lowered until the grid has at most ``max_cells`` cells
    (then the over-approximation is larger than ``share``; at least 1). ``radius <= 0``: 1.
    """
    if radius <= 0 or resolution <= trigger * radius:
        return 1
    k = math.ceil(resolution / (share * radius) - 1e-9)
    while k > 1 and cells * k * k > max_cells:
        k -= 1
    return k


def subdivision_matters(
    grid: OccupancyGrid,
    k: int,
    radius: float,
    points: Sequence[tuple[float, float]] = (),
) -> bool:
    """Whether planning for robots of ``radius`` [m] on ``grid`` subdivided by ``k`` reaches
    anything that planning on ``grid`` itself does not: two regions that the coarse
    inflation separates but the fine one joins (a door the whole cells close), or one of
    ``points`` (starts, goals) that is blocked coarse but free fine. An open hall gains nothing
    from a finer grid but pays for it in every agent (k^2 cells to inflate and plan on), so
    :meth:`~swarm.scenario.spec.Scenario.load_grid` subdivides automatically only when this
    holds."""
    if k <= 1 or radius <= 0:
        return False
    from scipy import ndimage  # the world and the launcher decide; agents receive the grid

    coarse_grid, fine_grid = grid.inflate(radius), grid.subdivide(k).inflate(radius)
    if len(points):
        xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        if np.any(fine_grid.is_free(xy) & ~coarse_grid.is_free(xy)):
            return True
    coarse, fine = ~coarse_grid.occupied, ~fine_grid.occupied
    # 4-neighbour regions on the coarse grid (a diagonal touch is no passage to count on),
    # 8-neighbour on the fine one: in doubt, subdivide.
    coarse_labels, n = ndimage.label(coarse)
    if n < 2:
        return False
    fine_labels, _ = ndimage.label(fine, structure=np.ones((3, 3), dtype=bool))
    # Every sub-cell of a free coarse cell is free fine (it lies inside the coarse square), so
    # the fine label of a coarse cell's first sub-cell is its region's label on the fine grid.
    iy, ix = np.nonzero(coarse)
    pairs = np.unique(np.stack([fine_labels[iy * k, ix * k], coarse_labels[iy, ix]]), axis=1)
    return bool(len(np.unique(pairs[0])) < pairs.shape[1])


class MapError(InputError):
    """A map file could not be used. The message names the file and the problem."""


@dataclass(frozen=True, eq=False)
class OccupancyGrid:
    """A binary occupancy grid in the world frame.

    Attributes:
        occupied: ``(H, W)`` bool array, ``occupied[iy, ix]``, row 0 at the bottom.
        resolution: cell edge length [m/cell], > 0.
        origin: world position [m] of the lower-left corner of cell ``(0, 0)``.
        source: where the grid came from (a file path), used in error messages.
    """

    occupied: NDArray[np.bool_]
    resolution: float = 1.0
    origin: tuple[float, float] = (0.0, 0.0)
    source: str = "<array>"
    _cache: dict[str, object] = field(default_factory=dict, repr=False, compare=False)

    def __post_init__(self) -> None:
        occ = np.asarray(self.occupied)
        if occ.ndim != 2 or occ.shape[0] == 0 or occ.shape[1] == 0:
            raise MapError(
                f"{self.source}: a map must be a non-empty 2-D grid, got shape {occ.shape}"
            )
        if not (np.isfinite(self.resolution) and self.resolution > 0):
            raise MapError(
                f"{self.source}: resolution must be a positive number of metres per cell, "
                f"got {self.resolution!r}"
            )
        if not all(np.isfinite(v) for v in self.origin):
            raise MapError(f"{self.source}: origin must be finite, got {self.origin!r}")
        occ = np.array(occ, dtype=np.bool_, order="C")  # own copy: never freeze the caller's array
        occ.setflags(write=False)
        object.__setattr__(self, "occupied", occ)
        object.__setattr__(self, "resolution", float(self.resolution))
        object.__setattr__(self, "origin", (float(self.origin[0]), float(self.origin[1])))

    # ------------------------------------------------------------------ shape
    @property
    def height(self) -> int:
        """Number of rows H [cells]."""
        return int(self.occupied.shape[0])

    @property
    def width(self) -> int:
        """Number of columns W [cells]."""
        return int(self.occupied.shape[1])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(xmin, xmax, ymin, ymax)`` [m, world frame]."""
        ox, oy = self.origin
        return (ox, ox + self.width * self.resolution, oy, oy + self.height * self.resolution)

    # ------------------------------------------------------------ conversion
    def world_to_cell(self, xy: ArrayLike) -> NDArray[np.int64]:
        """Cell indices ``(ix, iy)`` containing world points ``xy`` [m], shape ``(..., 2)``.

        Points on a shared edge go to the cell above/right. No bounds check: use
        :meth:`contains` first.
        """
        p = np.asarray(xy, dtype=np.float64)
        o = np.asarray(self.origin)
        cells: NDArray[np.int64] = np.floor((p - o) / self.resolution).astype(np.int64)
        return cells

    def cell_to_world(self, ij: ArrayLike) -> NDArray[np.float64]:
        """World position [m] of the centres of cells ``(ix, iy)``, shape ``(..., 2)``."""
        c = np.asarray(ij, dtype=np.float64)
        return np.asarray(self.origin) + (c + 0.5) * self.resolution

    def corner_to_world(self, ij: ArrayLike) -> NDArray[np.float64]:
        """World position [m] of lattice corners ``(i, j)``, shape ``(..., 2)``."""
        c = np.asarray(ij, dtype=np.float64)
        return np.asarray(self.origin) + c * self.resolution

    def world_to_lattice(self, xy: ArrayLike) -> NDArray[np.float64]:
        """World points [m] in continuous lattice units (corner (i, j) = integer point)."""
        p = np.asarray(xy, dtype=np.float64)
        q: NDArray[np.float64] = (p - np.asarray(self.origin)) / self.resolution
        return q

    def contains(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Whether world points [m] lie inside the map rectangle (boundary included)."""
        q = self.world_to_lattice(xy)
        return np.asarray(
            (q[..., 0] >= 0)
            & (q[..., 0] <= self.width)
            & (q[..., 1] >= 0)
            & (q[..., 1] <= self.height)
        )

    def is_free(self, xy: ArrayLike) -> NDArray[np.bool_]:
        """Whether world points [m] are in free space: in the closed square of at least one
        free cell. A point on an edge or corner shared with blocked cells is free (paths may run
        along obstacle edges); a point inside a blocked cell, or outside the map, is not.
        Shape of the result: ``xy.shape[:-1]``."""
        p = np.asarray(xy, dtype=np.float64)
        q = self.world_to_lattice(p).reshape(-1, 2)
        out = np.zeros(len(q), dtype=bool)
        eps = 1e-9
        for sx in (-eps, eps):
            for sy in (-eps, eps):
                ix = np.floor(q[:, 0] + sx).astype(np.int64)
                iy = np.floor(q[:, 1] + sy).astype(np.int64)
                inside = (ix >= 0) & (ix < self.width) & (iy >= 0) & (iy < self.height)
                free = np.zeros(len(q), dtype=bool)
                free[inside] = ~self.occupied[iy[inside], ix[inside]]
                out |= free
        return out.reshape(p.shape[:-1])

    # ------------------------------------------------------------- inflation
    def inflate(self, radius: float) -> OccupancyGrid:
        """The configuration-space grid for a disc robot of ``radius`` [m].

        A cell is blocked when some point of its square is closer than ``radius`` to a blocked
        cell (or to the outside of the map). The test is exact: the square-to-square distance of
        cells ``(dx, dy)`` apart is ``hypot(max(0,|dx|-1), max(0,|dy|-1)) * res``, which is the
        centre-to-centre distance to the 3x3 dilation of the obstacle, so one Euclidean distance
        transform of the dilated grid gives it. Consequently every point in the closure of a free
        cell of the result has clearance >= ``radius``. ``radius <= 0`` returns ``self``.
        """
        if not np.isfinite(radius):
            raise ValueError(f"radius must be finite, got {radius!r}")
        if radius <= 0:
            return self
        key = f"inflate:{radius!r}"
        cached = self._cache.get(key)
        if isinstance(cached, OccupancyGrid):
            return cached
        padded = np.pad(self.occupied, 1, constant_values=True)
        dist = _edt(~_dilate3(padded)) * self.resolution
        blocked = (dist < radius)[1:-1, 1:-1] | self.occupied
        grid = OccupancyGrid(
            blocked, self.resolution, self.origin, f"{self.source} (inflated {radius} m)"
        )
        self._cache[key] = grid
        return grid

    def subdivide(self, k: int) -> OccupancyGrid:
        """This grid with every cell split into ``k x k`` cells of ``resolution / k`` [m]; same
        origin and extent, same blocked area. Lets a disc robot of radius < half a cell use a
        one-cell aisle, which exact inflation of the coarse grid closes (its cells touch the
        walls)."""
        if k < 1:
            raise ValueError(f"subdivide must be >= 1, got {k}")
        if k == 1:
            return self
        fine = np.repeat(np.repeat(self.occupied, k, axis=0), k, axis=1)
        return OccupancyGrid(fine, self.resolution / k, self.origin, self.source)

    @cached_property
    def clearance(self) -> NDArray[np.float64]:
        """``(H, W)`` distance [m] from each cell centre to the nearest blocked cell centre or to
        the map border (outside counts as blocked); 0 in blocked cells."""
        padded = np.pad(self.occupied, 1, constant_values=True)
        dist = _edt(~padded) * self.resolution
        out = np.asarray(dist[1:-1, 1:-1], dtype=np.float64)
        out.setflags(write=False)
        return out

    @property
    def free_fraction(self) -> float:
        """Share of free cells, in [0, 1]."""
        return float(1.0 - self.occupied.mean())

    def __repr__(self) -> str:
        return (
            f"OccupancyGrid({self.width}x{self.height} cells, resolution={self.resolution} m, "
            f"origin={self.origin}, source={self.source!r})"
        )


def _dilate3(mask: NDArray[np.bool_]) -> NDArray[np.bool_]:
    """``mask`` dilated by the 3 x 3 square (``scipy.ndimage.binary_dilation`` with
    ``np.ones((3, 3))`` and the outside counted as ``False``)."""
    h, w = mask.shape
    p = np.pad(mask, 1, constant_values=False)
    out = np.zeros_like(mask)
    for dy in range(3):
        for dx in range(3):
            out |= p[dy : dy + h, dx : dx + w]
    return out


def _edt(free: NDArray[np.bool_]) -> NDArray[np.float64]:
    """Distance [cells] from every cell centre to the nearest centre of a cell where ``free`` is
    ``False`` (``scipy.ndimage.distance_transform_edt(free)``)."""
    from swarm.core.native import native_kernel

    kernel = native_kernel("swarm.core.edt_numba", "edt_squared")
    if kernel is None:
        from scipy import ndimage  # here, not at import: `import swarm` stays cheap

        out: NDArray[np.float64] = ndimage.distance_transform_edt(free)
        return out
    d2: NDArray[np.float64] = kernel(np.ascontiguousarray(~free, dtype=np.uint8))
    return np.sqrt(d2)
