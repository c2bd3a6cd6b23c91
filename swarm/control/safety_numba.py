"""The compiled twins of :mod:`swarm.control.safety` for one robot per command.

numpy's per-call overhead dominates on a dozen constraints; these compute the same as the
reference (``tests/test_kernels.py`` compares them on random inputs).

==================================  ==========================================
kernel                              numpy reference (:mod:`swarm.control.safety`)
==================================  ==========================================
:func:`obstacle_constraints_kernel`  :func:`~swarm.control.safety.obstacle_constraints`
:func:`half_plane_qp_kernel`         :func:`~swarm.control.safety.half_plane_qp`
:func:`filter_velocity_kernel`       :func:`~swarm.control.safety.filter_velocity`
==================================  ==========================================
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from swarm.control.safety import _TOL, FloatArray

__all__ = [
    "AOT_EXPORTS",
    "filter_velocity_kernel",
    "half_plane_qp_kernel",
    "obstacle_constraints_kernel",
]


@njit(cache=True, nogil=True)
def _bound(s: float, accel: float, period: float, speed: float) -> float:
    """``closing_speed_bound`` for one value; ``speed < 0`` = ``None``."""
    at = accel * period
    mag = np.sqrt(at * at + 2.0 * accel * abs(s)) - at
    out: float = np.sign(s) * mag
    if speed >= 0.0 and s >= 0.0:
        out = min(out, s / (period + speed / (2.0 * accel)))
    return out


@njit(cache=True, nogil=True)
def obstacle_constraints_kernel(
    occupied: NDArray[np.bool_],
    ox: float,
    oy: float,
    res: float,
    px: float,
    py: float,
    reach: float,
    sectors: int,
) -> tuple[FloatArray, FloatArray]:
    """:func:`obstacle_constraints` for the grid ``occupied`` (H, W) with origin ``(ox, oy)``
    [m] and ``res`` [m/cell] at the point ``(px, py)`` [m]: distances (S,) and unit normals
    (S, 2), ordered by sector."""
    h = occupied.shape[0]
    w = occupied.shape[1]
    qx = (px - ox) / res
    qy = (py - oy) / res
    span = reach / res
    best = np.full(sectors, np.inf)
    bdx = np.zeros(sectors)
    bdy = np.zeros(sectors)
    for iy in range(int(np.floor(qy - span)) - 1, int(np.floor(qy + span)) + 2):
        for ix in range(int(np.floor(qx - span)) - 1, int(np.floor(qx + span)) + 2):
            blocked = True
            if 0 <= ix < w and 0 <= iy < h:
                blocked = occupied[iy, ix]
            if not blocked:
                continue
            dx = (min(max(qx, ix), ix + 1) - qx) * res
            dy = (min(max(qy, iy), iy + 1) - qy) * res
            d = np.hypot(dx, dy)
            if not (d < reach and d > 1e-9):
                continue
            sec = int(np.floor((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * sectors))
            sec = min(sec, sectors - 1)
            if d < best[sec]:
                best[sec] = d
                bdx[sec] = dx
                bdy[sec] = dy
    n = 0
    for s in range(sectors):
        if best[s] < np.inf:
            n += 1
    dist = np.empty(n)
    normals = np.empty((n, 2))
    k = 0
    for s in range(sectors):
        if best[s] < np.inf:
            dist[k] = best[s]
            normals[k, 0] = bdx[s] / best[s]
            normals[k, 1] = bdy[s] / best[s]
            k += 1
    return dist, normals


@njit(cache=True, nogil=True)
def half_plane_qp_kernel(
    vx: float, vy: float, n: FloatArray, b: FloatArray, hard: NDArray[np.bool_]
) -> tuple[float, float]:
    """:func:`half_plane_qp` (same candidates, same order, same tie rules)."""
    k = n.shape[0]
    ok = True
    for i in range(k):
        if n[i, 0] * vx + n[i, 1] * vy > b[i] + _TOL:
            ok = False
            break
    if ok:
        return vx, vy
    n_c = k + k * (k - 1) // 2
    cx = np.empty(n_c)
    cy = np.empty(n_c)
    for i in range(k):
        e = n[i, 0] * vx + n[i, 1] * vy - b[i]
        cx[i] = vx - e * n[i, 0]
        cy[i] = vy - e * n[i, 1]
    c = k
    for i in range(k):
        for j in range(i + 1, k):
            det = n[i, 0] * n[j, 1] - n[i, 1] * n[j, 0]
            if abs(det) > 1e-9:
                cx[c] = (b[i] * n[j, 1] - b[j] * n[i, 1]) / det
                cy[c] = (n[i, 0] * b[j] - n[j, 0] * b[i]) / det
                c += 1
    best_cost = np.inf
    best = -1
    any_hard = False
    for i in range(k):
        any_hard |= hard[i]
    soft = np.empty(c)
    hard_ok = np.empty(c, dtype=np.bool_)
    n_hard_ok = 0
    for m in range(c):
        worst = -np.inf
        worst_soft = -np.inf
        worst_hard = -np.inf
        for i in range(k):
            e = cx[m] * n[i, 0] + cy[m] * n[i, 1] - b[i]
            worst = max(worst, e)
            if hard[i]:
                worst_hard = max(worst_hard, e)
            else:
                worst_soft = max(worst_soft, e)
        soft[m] = worst_soft
        hard_ok[m] = worst_hard <= 1e-6
        n_hard_ok += hard_ok[m]
        cost = (cx[m] - vx) ** 2 + (cy[m] - vy) ** 2
        if worst <= _TOL and cost < best_cost:
            best_cost = cost
            best = m
    if best >= 0:
        return cx[best], cy[best]
    best_val = np.inf
    for m in range(c):
        if hard_ok[m] or n_hard_ok == 0:
            val = soft[m] + 1e-6 * ((cx[m] - vx) ** 2 + (cy[m] - vy) ** 2)
            if val < best_val:
                best_val = val
                best = m
    return cx[best], cy[best]


@njit(cache=True, nogil=True)
def filter_velocity_kernel(
    vx: float,
    vy: float,
    px: float,
    py: float,
    radius: float,
    max_speed: float,
    peer_positions: FloatArray,
    peer_radii: FloatArray,
    peer_periods: FloatArray,
    obstacle_gaps: FloatArray,
    obstacle_normals: FloatArray,
    obstacle_period: float,
    accel: float,
    margin: float,
    obstacle_margin: float,
    reach: float,
    v0x: float,
    v0y: float,
    window: float,
    stopping: bool,
) -> tuple[float, float]:
    """:func:`filter_velocity` with a velocity window (``window > 0``; 0 = none)."""
    kp = peer_positions.shape[0]
    ko = obstacle_gaps.shape[0]
    nw = 12 if window > 0 else 0
    n = np.empty((kp + ko + nw, 2))
    b = np.empty(kp + ko + nw)
    hard = np.zeros(kp + ko + nw, dtype=np.bool_)
    top = -1.0
    if stopping:
        top = max_speed
        if window > 0:
            top = min(top, np.hypot(v0x, v0y) + window)
    k = 0
    for j in range(kp):
        rx = peer_positions[j, 0] - px
        ry = peer_positions[j, 1] - py
        dist = np.hypot(rx, ry)
        gap = dist - radius - peer_radii[j]
        if gap < reach and dist > 1e-9:
            n[k, 0] = rx / dist
            n[k, 1] = ry / dist
            b[k] = _bound(0.5 * (gap - margin), accel, peer_periods[j], top)
            k += 1
    for j in range(ko):
        n[k, 0] = obstacle_normals[j, 0]
        n[k, 1] = obstacle_normals[j, 1]
        b[k] = _bound(obstacle_gaps[j] - obstacle_margin, accel, obstacle_period, top)
        k += 1
    for a in range(nw):
        ang = a * (np.pi / 6)
        n[k, 0] = np.cos(ang)
        n[k, 1] = np.sin(ang)
        b[k] = n[k, 0] * v0x + n[k, 1] * v0y + window
        hard[k] = True
        k += 1
    ux, uy = half_plane_qp_kernel(vx, vy, n[:k], b[:k], hard[:k])
    speed = np.hypot(ux, uy)
    if speed > max_speed:
        ux *= max_speed / speed
        uy *= max_speed / speed
    return ux, uy


AOT_EXPORTS = {
    "obstacle_constraints_kernel": "Tuple((f8[::1], f8[:, ::1]))(b1[:, ::1], f8, f8, f8, f8, f8, "
    "f8, i8)",
    "half_plane_qp_kernel": "UniTuple(f8, 2)(f8, f8, f8[:, ::1], f8[::1], b1[::1])",
    "filter_velocity_kernel": "UniTuple(f8, 2)(f8, f8, f8, f8, f8, f8, f8[:, ::1], f8[::1], "
    "f8[::1], f8[::1], f8[:, ::1], f8, f8, f8, f8, f8, f8, f8, f8, b1)",
}
"""Entry points of the ahead-of-time build (:mod:`swarm.core.native`): numba signatures."""
