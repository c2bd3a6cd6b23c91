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
) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray, FloatArray]:
    """Indices, (extrapolated) positions (K', 2) [m], velocities (K', 2), radii (K',) and ages
    (K', non-finite or negative ones as 0) of the kept peers (see :func:`near_arrays`), in
    their input order."""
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
    v = np.empty((n, 2))
    r = np.empty(n)
    a = np.empty(n)
    for i in range(n):
        j = idx[i]
        v[i, 0] = vel[j, 0]
        v[i, 1] = vel[j, 1]
        r[i] = radii[j]
        a[i] = max(ages[j], 0.0) if np.isfinite(ages[j]) else 0.0
    return idx[:n].copy(), out[:n].copy(), v, r, a


AOT_EXPORTS = {
    "select_peers": "Tuple((i8[::1], f8[:, ::1], f8[:, ::1], f8[::1], f8[::1]))(f8[:, ::1], "
    "f8[:, ::1], f8[::1], f8[::1], b1[::1], f8, f8, f8, b1)",
}
"""Entry points of the ahead-of-time build (:mod:`swarm.core.native`): numba signatures."""
