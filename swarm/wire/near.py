"""Neighbourhood messages: each agent's whole neighbourhood in one message per tick.

The tiles of :mod:`swarm.wire.tiles` bound what an agent receives by the bodies around it, but an
agent still takes 4-9 tile messages a tick (each a wake-up of its process, a decode, a part to
assemble and wait for). On a machine where many agent processes share few cores that per-message
cost is most of an agent's CPU. So the world also publishes neighbourhoods on a grid of its own
(edge ``size``, by default half the state tiles'): for a tile ``T = (tx, ty)`` of that grid, one
message on ``swarm/<w>/near/<tx>/<ty>`` (:func:`swarm.wire.keys.near_key`), a
:class:`~swarm.wire.messages.State` of every body in the block of ``(2 NEAR_SPAN + 1)^2`` tiles
centred on ``T`` (5 x 5; ``tile`` = ``"near/tx/ty"``, ``tiles`` = how many neighbourhood messages
the tick has, ``near`` 0, bodies in ascending tile order and in the body order within a tile;
``order`` says each body's place in the world's body order). It builds one only for a tile
someone subscribes to, among the tiles next to an agent's (:func:`near_tiles`).

An agent whose centre lies in ``T`` grown by ``h`` (max-norm) receives from ``T``'s message every
body within ``NEAR_SPAN * size - h`` of itself (7 m with the default 4 m tiles and ``h`` = 1 m:
more than its neighbour radius plus the margin it keeps for the age of its data). It follows one
key and changes it with hysteresis (:class:`swarm.agent.near.NearView`): once it is more than
``h`` outside ``T`` it subscribes to the tile it is in and lets ``T`` go when the new key has
brought its body; ``T`` is sent meanwhile, as it is still subscribed.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import msgpack
import numpy as np
from numpy.typing import NDArray

from swarm.wire.messages import FLAG_MOVER, PROTOCOL_VERSION, State
from swarm.wire.tiles import TileId, by_tile, tile_name, tiles_of

__all__ = ["NEAR_PREFIX", "NEAR_SPAN", "encode_near", "near_name", "near_tiles", "parse_near"]

NEAR_SPAN = 2
"""Tiles each way (x and y) a neighbourhood message holds around its own: a 5 x 5 block."""

NEAR_PREFIX = "near/"
""":attr:`State.tile` of a neighbourhood message is ``NEAR_PREFIX + "tx/ty"``."""


def near_name(tile: TileId) -> str:
    """``"near/tx/ty"``: :attr:`State.tile` of the neighbourhood message of ``tile``."""
    return NEAR_PREFIX + tile_name(tile)


def parse_near(name: str) -> TileId | None:
    """The tile of a neighbourhood message's ``tile`` field, or ``None`` for anything else."""
    if not name.startswith(NEAR_PREFIX):
        return None
    parts = name[len(NEAR_PREFIX) :].split("/")
    if len(parts) != 2:
        return None
    try:
        return (int(parts[0]), int(parts[1]))
    except ValueError:
        return None


def near_tiles(
    positions: NDArray[np.float64], origin: tuple[float, float], size: float
) -> NDArray[np.int64]:
    """The distinct tiles (T, 2), ascending, of ``positions`` (N, 2) [m] and the 8 around each:
    every tile an agent there may follow (its own, or the one it is handing over from)."""
    if len(positions) == 0:
        return np.zeros((0, 2), dtype=np.int64)
    t = tiles_of(positions, origin, size)
    steps = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)], dtype=np.int64)
    every = (t[:, None, :] + steps[None, :, :]).reshape(-1, 2)
    distinct: NDArray[np.int64] = np.unique(every, axis=0)
    return distinct


def encode_near(
    state: State,
    origin: tuple[float, float],
    size: float,
    wanted: Callable[[TileId], bool] | None = None,
) -> list[tuple[TileId, bytes]]:
    """The wire bytes of the neighbourhood message of every tile of :func:`near_tiles` of the
    agents' bodies in the full ``state`` (people, ``FLAG_MOVER``, subscribe to nothing) that
    ``wanted`` (when given) says someone receives, in ascending tile order (module docstring).
    Decodes to :class:`State` messages whose bodies are those of
    :func:`swarm.wire.tiles.encode_tiles` of the 5 x 5 tiles around each."""
    n = len(state.ids)
    if n == 0 or size <= 0:
        return []
    agents = (state.flags & FLAG_MOVER) == 0
    centres = near_tiles(state.positions[agents], origin, size)
    if wanted is not None:
        centres = centres[[wanted((int(a), int(b))) for a, b in centres.tolist()]]
    if len(centres) == 0:
        return []
    ts, (ids, pos, vel, rad, flags, order) = by_tile(state, origin, size)
    r = NEAR_SPAN
    lo = np.minimum(ts.min(axis=0), centres.min(axis=0)) - r
    width = int(max(ts[:, 1].max(), centres[:, 1].max()) - lo[1]) + 2 * r + 1
    codes = (ts[:, 0] - lo[0]) * width + (ts[:, 1] - lo[1])  # ascending, as rows are sorted
    cx = centres[:, 0] - lo[0]
    cy = centres[:, 1] - lo[1]
    spans = []  # per column dx: the rows of tiles (cx + dx, cy - r .. cy + r), contiguous
    for dx in range(-r, r + 1):
        first = np.searchsorted(codes, (cx + dx) * width + cy - r, side="left")
        last = np.searchsorted(codes, (cx + dx) * width + cy + r, side="right")
        spans.append((first, last))
    total = len(centres)
    out: list[tuple[TileId, bytes]] = []
    for k in range(total):
        parts = [(int(a[k]), int(b[k])) for a, b in spans if b[k] > a[k]]
        tile = (int(centres[k, 0]), int(centres[k, 1]))
        d: dict[str, Any] = {
            "v": PROTOCOL_VERSION, "t": State.TAG, "tick": state.tick, "time": state.time,
            "ids": [i for a, b in parts for i in ids[a:b]],
            "positions": b"".join(pos[16 * a : 16 * b] for a, b in parts),
            "velocities": b"".join(vel[16 * a : 16 * b] for a, b in parts),
            "radii": b"".join(rad[8 * a : 8 * b] for a, b in parts),
            "flags": b"".join(flags[a:b] for a, b in parts),
            "tile": near_name(tile), "stamp": state.stamp, "tiles": total, "near": 0,
            "order": b"".join(order[4 * a : 4 * b] for a, b in parts), "vmax": state.vmax,
        }  # fmt: skip
        out.append((tile, msgpack.packb(d, use_bin_type=True)))
    return out
