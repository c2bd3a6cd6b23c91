"""The compiled twins of the agent's per-tick peer handling: which bodies of the held message
are its peers (:func:`near_peers`, behind :meth:`swarm.agent.near.NearView.peers`) and where
they can be now (:func:`peer_state`, twin of :func:`swarm.agent.predict.compensate_peers`).

Why compiled: an agent process sleeps between ticks, and on waking every distinct numpy call
it makes costs it 10-60 us of refilled caches (``docs/runtime.md``, "Where a tick goes"); these
two replace about fifteen such calls a tick with two. Their numpy references stay the
documentation and are compared with them in ``tests/test_kernels.py``.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

__all__ = ["AOT_EXPORTS", "near_peers", "peer_state"]

FloatArray = NDArray[np.float64]


@njit(cache=True, nogil=True)
def near_peers(
    pos: FloatArray,
    vel: FloatArray,
    radii: FloatArray,
    flags: NDArray[np.uint8],
    order: NDArray[np.uint32],
    own: int,
    x: float,
    y: float,
    reach: float,
) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray, NDArray[np.uint8]]:
    """The bodies within ``reach`` [m] of ``(x, y)`` (``dx^2 + dy^2 <= reach^2``) other than
    row ``own`` (the agent's own body; -1: none), sorted by ``order`` (stable): their rows,
    positions (K, 2), velocities (K, 2), radii (K,) and flags (K,)."""
    n = pos.shape[0]
    keep = np.empty(n, dtype=np.int64)
    r2 = reach * reach
    k = 0
    for j in range(n):
        dx = pos[j, 0] - x
        dy = pos[j, 1] - y
        if dx * dx + dy * dy <= r2 and j != own:
            # insertion by order, after every row of an equal order (stable)
            i = k
            while i > 0 and order[keep[i - 1]] > order[j]:
                keep[i] = keep[i - 1]
                i -= 1
            keep[i] = j
            k += 1
    rows = keep[:k].copy()
    p = np.empty((k, 2))
    v = np.empty((k, 2))
    r = np.empty(k)
    f = np.empty(k, dtype=np.uint8)
    for i in range(k):
        j = rows[i]
        p[i, 0] = pos[j, 0]
        p[i, 1] = pos[j, 1]
        v[i, 0] = vel[j, 0]
        v[i, 1] = vel[j, 1]
        r[i] = radii[j]
        f[i] = flags[j]
    return rows, p, v, r, f


@njit(cache=True, nogil=True)
def peer_state(
    pos: FloatArray,
    vel: FloatArray,
    radii: FloatArray,
    times: FloatArray,
    t_now: float,
    flags: NDArray[np.uint8],
    max_accel: float,
    cap: float,
    extrapolate: bool,
    apply: bool,
    parked: int,
    mover: int,
) -> tuple[FloatArray, FloatArray, FloatArray, int]:
    """The peers' ages ``max(t_now - times, 0)`` [s] and, when ``apply``, where they can be
    now (:func:`swarm.agent.predict.compensate_peers` with those ages: positions carried
    forward by ``velocity * age`` when ``extrapolate``, radii grown by ``min(max_accel age^2 /
    2, cap)`` except for bodies with the ``parked`` flag bit and a velocity of exactly 0;
    without ``apply`` copies of both); and how many have the ``mover`` flag bit:
    ``(positions, radii, ages, movers)``."""
    n = pos.shape[0]
    p = np.empty((n, 2))
    r = np.empty(n)
    ages = np.empty(n)
    half = 0.5 * max_accel
    movers = 0
    for j in range(n):
        a = max(t_now - times[j], 0.0)
        ages[j] = a
        if (flags[j] & mover) != 0:
            movers += 1
        if not apply:
            p[j, 0] = pos[j, 0]
            p[j, 1] = pos[j, 1]
            r[j] = radii[j]
            continue
        grow = min(half * (a * a), cap)  # as numpy evaluates 0.5 * max_accel * ages**2
        if (flags[j] & parked) != 0 and vel[j, 0] == 0.0 and vel[j, 1] == 0.0:
            grow = 0.0
        r[j] = radii[j] + grow
        if extrapolate:
            p[j, 0] = pos[j, 0] + vel[j, 0] * a
            p[j, 1] = pos[j, 1] + vel[j, 1] * a
        else:
            p[j, 0] = pos[j, 0]
            p[j, 1] = pos[j, 1]
    return p, r, ages, movers


AOT_EXPORTS = {
    "near_peers": "Tuple((i8[::1], f8[:, ::1], f8[:, ::1], f8[::1], u1[::1]))(f8[:, ::1], "
    "f8[:, ::1], f8[::1], u1[::1], u4[::1], i8, f8, f8, f8)",
    "peer_state": "Tuple((f8[:, ::1], f8[::1], f8[::1], i8))(f8[:, ::1], f8[:, ::1], f8[::1], "
    "f8[::1], f8, u1[::1], f8, f8, b1, b1, i8, i8)",
}
"""Entry points of the ahead-of-time build (:mod:`swarm.core.native`): numba signatures."""
