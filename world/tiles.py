"""Lazy obstacles: only the obstacle tiles near agents are shapes in the physics space.

pymunk becomes unstable with tens of thousands of static shapes, and a map of scattered blocked
cells (``random512-20``) needs about 37 000 boxes. :class:`LazyObstacles` covers the blocked cells
tile by tile (:func:`swarm.core.obstacles.tile_obstacles`, no box crosses a tile border) and keeps
in the space only the boxes of *active* tiles. Every ``period`` physics steps, before the step,
every tile within the activation margin (max-norm) of an agent's centre is activated, and a tile
no agent is within ``margin + tile edge / 2`` of (the hysteresis) is deactivated, unless an
agent touches one of its boxes. The margin is at least ``max radius + 2 * v * period * dt +``
:data:`ACTIVATION_SAFETY`, with ``v`` the largest ``max_speed`` or current speed of any agent
(twice it, for speed gained in contacts), so between two updates no disc can reach a box that
is not in the space.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pymunk
from numpy.typing import NDArray

from swarm.core.grid import OccupancyGrid
from swarm.core.obstacles import ObstacleTiles, tile_obstacles

__all__ = ["ACTIVATION_SAFETY", "LazyObstacles"]

ACTIVATION_SAFETY = 0.1
"""Distance [m] added to the travel bound of the lazy-obstacle activation margin."""
_SPEED_ALLOWANCE = 2.0  # the margin assumes a body moves at most twice the fastest speed


class LazyObstacles:
    """The tiles of ``grid``'s blocked cells and which of them are shapes in ``space`` now.

    Args:
        grid: the map.
        space: the physics space the boxes go into.
        make_boxes: static obstacle shapes for ``(K, 4)`` box rows (the world's own).
        tile_cells: tile edge [cells].
        period: physics steps between two updates.
        margin: the given activation margin [m] (``None``: the safe bound alone).
        slop: the collision slop [m] within which a disc "reaches" a box.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        space: pymunk.Space,
        make_boxes: Callable[[NDArray[np.float64]], list[pymunk.Shape]],
        *,
        tile_cells: int,
        period: int,
        margin: float | None,
        slop: float,
    ) -> None:
        self.tiles: ObstacleTiles = tile_obstacles(grid, tile_cells)
        self.active = np.zeros(self.tiles.count, dtype=bool)
        self.period = period
        self.given_margin = margin
        self.next_update = 0
        self.late_activations = 0
        self.shape_count = 0  # boxes of active tiles in the space
        self._space = space
        self._make_boxes = make_boxes
        self._slop = slop
        self._contacts = np.zeros(self.tiles.count, dtype=np.int64)
        self._tile_shapes: dict[int, list[pymunk.Shape]] = {}
        self._shape_tile: dict[pymunk.Shape, int] = {}

    def required_margin(
        self,
        radii: NDArray[np.float64],
        max_speed: NDArray[np.float64],
        velocities: NDArray[np.float64],
        dt: float,
    ) -> float:
        """The safe activation margin [m] for agents of these radii [m], speed limits [m/s] and
        velocities ``(N, 2)`` [m/s]."""
        if len(radii) == 0:
            return ACTIVATION_SAFETY
        speed = max(
            float(max_speed.max()),
            float(np.max(np.hypot(velocities[:, 0], velocities[:, 1]))),
        )
        travel = _SPEED_ALLOWANCE * speed * self.period * dt
        return float(radii.max()) + travel + ACTIVATION_SAFETY

    def update(
        self,
        positions: NDArray[np.float64],
        radii: NDArray[np.float64],
        margin: float,
        steps: int,
        spawned: int | None = None,
    ) -> None:
        """Activate the tiles within ``margin`` [m] of an agent at ``positions`` ``(N, 2)``,
        deactivate the ones no agent is near (hysteresis: half a tile edge) and nothing
        touches; the next update is due ``period`` steps after ``steps``. ``spawned``: the row
        of an agent just added, whose disc may touch an obstacle from the start (that is no late
        activation)."""
        tiles = self.tiles
        self.next_update = steps + self.period
        want = tiles.near(positions, margin)
        keep = tiles.near(positions, margin + 0.5 * tiles.size)
        active = want | (self.active & keep) | (self._contacts > 0)
        on = np.flatnonzero(active & ~self.active)
        off = np.flatnonzero(self.active & ~active)
        if len(off):
            gone = [shape for k in off.tolist() for shape in self._tile_shapes.pop(k, [])]
            if gone:
                self._space.remove(*gone)
            for shape in gone:
                del self._shape_tile[shape]
            self.shape_count -= len(gone)
        if len(on):
            self.late_activations += self._reached(on, positions, radii, spawned)
            added: list[pymunk.Shape] = []
            for k in on.tolist():
                shapes = self._make_boxes(tiles.tile_boxes(k))
                if shapes:
                    self._tile_shapes[k] = shapes
                    for shape in shapes:
                        self._shape_tile[shape] = k
                    added.extend(shapes)
            if added:
                self._space.add(*added)
            self.shape_count += len(added)
        self.active = active

    def clear(self) -> None:
        """Take every active tile's boxes out of the space (the map is being replaced)."""
        gone = [shape for shapes in self._tile_shapes.values() for shape in shapes]
        if gone:
            self._space.remove(*gone)
        self._tile_shapes.clear()
        self._shape_tile.clear()
        self.active[:] = False
        self.shape_count = 0

    def touch(self, shape: pymunk.Shape, change: int) -> None:
        """Count a begun (+1) or ended (-1) contact with ``shape``, so that a tile is never
        deactivated while something touches one of its boxes (other shapes: ignored)."""
        if self._shape_tile:
            k = self._shape_tile.get(shape)
            if k is not None:
                self._contacts[k] = max(0, int(self._contacts[k]) + change)

    def _reached(
        self,
        on: NDArray[np.intp],
        positions: NDArray[np.float64],
        radii: NDArray[np.float64],
        spawned: int | None,
    ) -> int:
        """How many boxes of tiles ``on`` the disc of an agent (other than row ``spawned``)
        already reaches (within the collision slop)."""
        rows = np.arange(len(positions))
        if spawned is not None:
            rows = rows[rows != spawned]
        if len(rows) == 0:
            return 0
        boxes = np.concatenate([self.tiles.tile_boxes(k) for k in on.tolist()])
        if len(boxes) == 0:
            return 0
        px, py = positions[None, rows, 0], positions[None, rows, 1]
        dx = np.maximum(np.maximum(boxes[:, 0:1] - px, px - boxes[:, 2:3]), 0.0)
        dy = np.maximum(np.maximum(boxes[:, 1:2] - py, py - boxes[:, 3:4]), 0.0)
        reach = radii[None, rows] + self._slop
        return int(np.count_nonzero(np.any(np.hypot(dx, dy) < reach, axis=1)))
