"""The spatial key space: tiles of the map, the neighbourhood mask, and per-tile state messages.

The world publishes the state of tick ``k`` per tile (``docs/runtime.md``, "Spatial key space"):
a square tile ``(tx, ty)`` of edge ``size`` [m] holds the bodies whose centre lies in
``[ox + tx*size, ox + (tx+1)*size) x [oy + ty*size, oy + (ty+1)*size)`` (``(ox, oy)`` = the
map origin, :func:`tile_of`), and goes to ``swarm/<w>/state/<tx>/<ty>``
(:func:`swarm.wire.keys.state_tile_key`) as a :class:`~swarm.wire.messages.State` of those
bodies. Only non-empty tiles are published. Every tile message of tick ``k`` carries

* ``tiles``: how many tile messages tick ``k`` has. An observer subscribed to
  ``swarm/<w>/state/*/*`` (or ``state/**``) has the whole tick once it holds that many distinct
  tiles of it; merging them by ``order`` gives the full state's body order.
* ``near``: a bit mask of which tiles within :data:`NEAR_REACH` tiles of this one (in x and in
  y) are non-empty at tick ``k`` (bit :func:`near_bit`). An agent always receives its own tile
  (its body is in it), so from it alone it knows which of the tiles it subscribes to will come
  for tick ``k`` and which are empty: it waits for exactly those, never for a tile that will not
  come, and in lockstep never deadlocks on one.

The full state (every body in one message, ``tile == ""``) still goes to ``swarm/<w>/state``
while anyone subscribes to that key.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

from swarm.wire.messages import PROTOCOL_VERSION, State

__all__ = [
    "NEAR_REACH",
    "TileId",
    "by_tile",
    "encode_tiles",
    "near_bit",
    "near_masks",
    "parse_tile",
    "rect_distance",
    "tile_name",
    "tile_of",
    "tiles_of",
    "tiles_within",
]

NEAR_REACH = 3
"""Tiles each way (x and y) that :attr:`State.near` covers: a 7 x 7 block, 49 bits."""

TileId = tuple[int, int]


def tile_of(x: float, y: float, origin: tuple[float, float], size: float) -> TileId:
    """The tile ``(tx, ty)`` of the point ``(x, y)`` [m, world frame] (a point on a tile border
    belongs to the tile above / to the right)."""
    return (math.floor((x - origin[0]) / size), math.floor((y - origin[1]) / size))


def tiles_of(
    positions: NDArray[np.float64], origin: tuple[float, float], size: float
) -> NDArray[np.int64]:
    """:func:`tile_of` for every row of ``positions`` (N, 2) [m] -> (N, 2) int64 (the same
    floating-point operations, so world and agent always agree)."""
    o = np.asarray(origin, dtype=np.float64)
    out: NDArray[np.int64] = np.floor((positions - o) / size).astype(np.int64)
    return out


def tile_name(tile: TileId) -> str:
    """``"tx/ty"``: the tile part of its key and :attr:`State.tile`."""
    return f"{tile[0]}/{tile[1]}"


def parse_tile(name: str) -> TileId | None:
    """The tile named ``"tx/ty"``, or ``None`` for anything else (the full state's ``""``)."""
    parts = name.split("/")
    if len(parts) != 2:
        return None
    try:
        return (int(parts[0]), int(parts[1]))
    except ValueError:
        return None


def near_bit(dx: int, dy: int) -> int:
    """The bit of :attr:`State.near` for the tile ``(tx + dx, ty + dy)`` (``|dx|, |dy| <=``
    :data:`NEAR_REACH`), row by row from ``(-R, -R)``."""
    if abs(dx) > NEAR_REACH or abs(dy) > NEAR_REACH:
        raise ValueError(f"offset ({dx}, {dy}) is beyond NEAR_REACH = {NEAR_REACH}")
    side = 2 * NEAR_REACH + 1
    return (dy + NEAR_REACH) * side + (dx + NEAR_REACH)


def near_masks(tiles: NDArray[np.int64]) -> NDArray[np.uint64]:
    """The :attr:`State.near` mask of each of the distinct non-empty ``tiles`` (T, 2)."""
    out = np.zeros(len(tiles), dtype=np.uint64)
    if len(tiles) == 0:
        return out
    r = NEAR_REACH
    lo = tiles.min(axis=0) - r
    span = tiles.max(axis=0) + r - lo + 1
    occ = np.zeros((int(span[0]), int(span[1])), dtype=np.uint64)
    ix = tiles[:, 0] - lo[0]
    iy = tiles[:, 1] - lo[1]
    occ[ix, iy] = 1
    for dy in range(-r, r + 1):
        for dx in range(-r, r + 1):
            out |= occ[ix + dx, iy + dy] << np.uint64(near_bit(dx, dy))
    return out


def rect_distance(px: float, py: float, tile: TileId, origin: tuple[float, float],
                  size: float) -> float:  # fmt: skip
    """Distance [m] from the point ``(px, py)`` to the closed square of ``tile`` (0 inside)."""
    x0 = origin[0] + tile[0] * size
    y0 = origin[1] + tile[1] * size
    dx = max(x0 - px, 0.0, px - (x0 + size))
    dy = max(y0 - py, 0.0, py - (y0 + size))
    return math.hypot(dx, dy)


def tiles_within(px: float, py: float, radius: float, origin: tuple[float, float],
                 size: float) -> set[TileId]:  # fmt: skip
    """Every tile whose square comes within ``radius`` [m] of ``(px, py)`` (closed: a tile at
    exactly ``radius`` is in)."""
    x0, y0 = tile_of(px - radius, py - radius, origin, size)
    x1, y1 = tile_of(px + radius, py + radius, origin, size)
    return {
        (tx, ty)
        for tx in range(x0 - 1, x1 + 2)
        for ty in range(y0 - 1, y1 + 2)
        if rect_distance(px, py, (tx, ty), origin, size) <= radius
    }


def by_tile(
    state: State, origin: tuple[float, float], size: float
) -> tuple[NDArray[np.int64], tuple[list[str], bytes, bytes, bytes, bytes, bytes]]:
    """The bodies of ``state`` sorted by tile (ascending ``(tx, ty)``, the body order within a
    tile): their tiles (N, 2) and the wire columns ``ids, positions, velocities, radii, flags,
    order`` (little-endian bytes, row by row), which a message of rows ``a:b`` slices."""
    t = tiles_of(state.positions, origin, size)
    rows = np.lexsort((t[:, 1], t[:, 0]))  # stable: body order within a tile
    cols = (
        [state.ids[i] for i in rows],
        np.ascontiguousarray(state.positions[rows], dtype="<f8").tobytes(),
        np.ascontiguousarray(state.velocities[rows], dtype="<f8").tobytes(),
        np.ascontiguousarray(state.radii[rows], dtype="<f8").tobytes(),
        np.ascontiguousarray(state.flags[rows], dtype="<u1").tobytes(),
        np.asarray(state.order, dtype="<u4")[rows].tobytes(),
    )
    return t[rows], cols


def encode_tiles(
    state: State,
    origin: tuple[float, float],
    size: float,
    wanted: Callable[[TileId], bool] | None = None,
) -> list[tuple[TileId, bytes | None]]:
    """The wire bytes of one :class:`State` per non-empty tile of the full ``state`` (its
    ``tile``, ``tiles``, ``near`` and ``order`` set as the module docstring says; ``tick``,
    ``time``, ``stamp`` and ``vmax`` as in ``state``), tiles in ascending ``(tx, ty)`` order and
    bodies within a tile in the body order. Decodes to what
    :func:`swarm.wire.messages.encode` of the same :class:`State` would give. A tile that
    ``wanted`` (when given) says nobody receives is listed with ``None`` instead of bytes (it
    still counts in ``tiles`` and the ``near`` masks)."""
    n = len(state.ids)
    if n == 0:
        return []
    ts, (ids, pos, vel, rad, flags, order) = by_tile(state, origin, size)
    starts = np.flatnonzero(np.r_[True, np.any(ts[1:] != ts[:-1], axis=1)])
    ends = np.r_[starts[1:], n]
    distinct = ts[starts]
    masks = near_masks(distinct)
    total = len(starts)
    out: list[tuple[TileId, bytes | None]] = []
    for k in range(total):
        a, b = int(starts[k]), int(ends[k])
        tile = (int(distinct[k, 0]), int(distinct[k, 1]))
        if wanted is not None and not wanted(tile):
            out.append((tile, None))
            continue
        d: dict[str, Any] = {
            "v": PROTOCOL_VERSION, "t": State.TAG, "tick": state.tick, "time": state.time,
            "ids": ids[a:b], "positions": pos[16 * a : 16 * b],
            "velocities": vel[16 * a : 16 * b], "radii": rad[8 * a : 8 * b],
            "flags": flags[a:b], "tile": tile_name(tile), "stamp": state.stamp,
            "tiles": total, "near": int(masks[k]), "order": order[4 * a : 4 * b],
            "vmax": state.vmax,
        }  # fmt: skip
        out.append((tile, msgpack.packb(d, use_bin_type=True)))
    return out
