"""The compiled neighbour selection: the one loop behind
:func:`swarm.control.neighbours.near_arrays` and :func:`~swarm.control.neighbours.select_neighbours`
(its reference in ``tests/test_kernels.py`` is a plain numpy filter)."""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from swarm.control.state import FloatArray

__all__ = ["AOT_EXPORTS", "select_peers"]


@njit(cache=True, nogil=True)
def select_peers(
    pos: FloatArray,
    vel: FloatArray,
    radii: FloatArray,
    ages: FloatArray,
    own: NDArray[np.bool_],
    px: float,
    py: float,
    radius: float,
    extrapolate: bool,
) -> tuple[NDArray[np.int64], FloatArray]:
    """Indices and (extrapolated) positions (K', 2) [m] of the kept peers (see
    :func:`near_arrays`), in their input order."""
    k = pos.shape[0]
    idx = np.empty(k, dtype=np.int64)
    out = np.empty((k, 2))
    n = 0
    for j in range(k):
        if own[j]:
            continue
        if not (
            np.isfinite(pos[j, 0])
            and np.isfinite(pos[j, 1])
            and np.isfinite(vel[j, 0])
            and np.isfinite(vel[j, 1])
            and np.isfinite(radii[j])
        ):
            continue
        x, y = pos[j, 0], pos[j, 1]
        if extrapolate:
            a = ages[j] if np.isfinite(ages[j]) else 0.0
            a = max(a, 0.0)
            x += vel[j, 0] * a
            y += vel[j, 1] * a
        if np.hypot(x - px, y - py) <= radius:
            idx[n] = j
            out[n, 0] = x
            out[n, 1] = y
            n += 1
    return idx[:n], out[:n].copy()


AOT_EXPORTS = {
    "select_peers": "Tuple((i8[::1], f8[:, ::1]))(f8[:, ::1], f8[:, ::1], f8[::1], f8[::1], "
    "b1[::1], f8, f8, f8, b1)",
}
"""Entry points of the ahead-of-time build (:mod:`swarm.core.native`): numba signatures."""
