"""Every agent body read or written in one pymunk batch call (no per-body Python callback).

pymunk iterates its bodies in its own order; the world keeps its agent table in spawn order.
:func:`native_rows` maps one to the other through the bodies' ids.
"""

from __future__ import annotations

import numpy as np
import pymunk
import pymunk.batch
from numpy.typing import NDArray

__all__ = ["native_rows", "read_bodies", "write_velocities"]

_READ_FIELDS = (
    pymunk.batch.BodyFields.BODY_ID
    | pymunk.batch.BodyFields.POSITION
    | pymunk.batch.BodyFields.VELOCITY
)


def native_rows(body_ids: NDArray[np.uintp], native_ids: NDArray[np.uintp]) -> NDArray[np.int64]:
    """Table row (index into ``body_ids``) of each body in pymunk's native iteration order
    ``native_ids``; -1 for bodies that are no agent (the space's static body is part of the
    iteration)."""
    order = np.argsort(body_ids)
    pos = np.searchsorted(body_ids, native_ids, sorter=order)
    pos = np.minimum(pos, max(len(order) - 1, 0))
    rows = np.full(len(native_ids), -1, dtype=np.int64)
    if len(order):
        hit = body_ids[order[pos]] == native_ids
        rows[hit] = order[pos[hit]]
    return rows


def read_bodies(
    space: pymunk.Space, buf: pymunk.batch.Buffer, body_ids: NDArray[np.uintp], n: int
) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
    """The native-order rows (see :func:`native_rows`) and the positions ``(n, 2)`` [m] and
    velocities ``(n, 2)`` [m/s] of the ``n`` agent bodies with ids ``body_ids``, table order.
    ``buf`` is reused between calls."""
    buf.clear()
    pymunk.batch.get_space_bodies(space, _READ_FIELDS, buf)
    native_ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
    floats = np.frombuffer(buf.float_buf(), dtype=np.float64).reshape(-1, 4)
    rows = native_rows(body_ids, native_ids)
    agent = rows >= 0
    pos = np.empty((n, 2))
    vel = np.empty((n, 2))
    pos[rows[agent]] = floats[agent, 0:2]
    vel[rows[agent]] = floats[agent, 2:4]
    return rows, pos, vel


def write_velocities(space: pymunk.Space, rows: NDArray[np.int64], v: NDArray[np.float64]) -> None:
    """Set the velocity of every body: ``v[rows[i]]`` [m/s] for the ``i``-th native body that
    is an agent (``rows[i] >= 0``), 0 for the others."""
    records = np.zeros((len(rows), 2))
    agent = rows >= 0
    records[agent] = v[rows[agent]]
    out = pymunk.batch.Buffer()
    out.set_float_buf(records.reshape(-1))
    pymunk.batch.set_space_bodies(space, pymunk.batch.BodyFields.VELOCITY, out)
