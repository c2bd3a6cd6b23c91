"""The compiled twins of the field references, evaluated once per command.

References: :mod:`swarm.control.static_field` and :mod:`swarm.control.dipole_field`.

The controllers call these for one agent and its few neighbours, where numpy's per-call
overhead (~1-5 us per operation on arrays of ten rows) dominates. They compute exactly the
functions of the numpy reference (``tests/test_kernels.py`` compares every pair on random
inputs); loops run over one agent's segments and neighbours only. ``cache=True`` keeps the
compiled code in ``__pycache__`` so a process loads it instead of compiling it again; an agent
process runs them from the ahead-of-time build (:mod:`swarm.core.native`, ``AOT_EXPORTS``).

=============================  ===================================================
kernel                         numpy reference
=============================  ===================================================
:func:`bilinear`               ``ObstacleField._lookup`` for one point
:func:`obstacle_repulsion_at`  :class:`ObstacleField` at one point
:func:`flow_at`                :meth:`FlowField.__call__` with ``progress, horizon``
:func:`pair_force_sum`         :func:`extended_pair_forces` summed over the peers
:func:`segment_free`           :func:`segment_is_free` (line of sight on a grid)
:func:`conflict_weights_at`    :func:`~swarm.control.dipole_field.conflict_weights`
:func:`anticipation_at`        :func:`~swarm.control.dipole_field.anticipation`
=============================  ===================================================
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from swarm.control.static_field import EPS as _EPS
from swarm.control.static_field import TIE as _TIE
from swarm.control.static_field import FloatArray

__all__ = [
    "AOT_EXPORTS",
    "anticipation_at",
    "bilinear",
    "conflict_weights_at",
    "flow_at",
    "obstacle_repulsion_at",
    "pair_force_sum",
    "segment_free",
]


@njit(cache=True, nogil=True)
def bilinear(
    stack: FloatArray, ox: float, oy: float, res: float, px: float, py: float
) -> tuple[float, float, float]:
    """Bilinear interpolation of ``stack`` (H, W, 3) (distance, d/dx, d/dy) at ``(px, py)``
    [m, world frame]; the map origin ``(ox, oy)`` [m], ``res`` [m/cell]. As
    :meth:`ObstacleField._lookup` for one point."""
    h = stack.shape[0]
    w = stack.shape[1]
    ux = min(max((px - ox) / res - 0.5, 0.0), w - 1.0)
    uy = min(max((py - oy) / res - 0.5, 0.0), h - 1.0)
    ix0 = min(max(int(np.floor(ux)), 0), max(w - 2, 0))
    iy0 = min(max(int(np.floor(uy)), 0), max(h - 2, 0))
    ix1 = min(ix0 + 1, w - 1)
    iy1 = min(iy0 + 1, h - 1)
    fx = ux - ix0
    fy = uy - iy0
    out = np.empty(3)
    for c in range(3):
        v0 = (1 - fx) * stack[iy0, ix0, c] + fx * stack[iy0, ix1, c]
        v1 = (1 - fx) * stack[iy1, ix0, c] + fx * stack[iy1, ix1, c]
        out[c] = (1 - fy) * v0 + fy * v1
    return out[0], out[1], out[2]


@njit(cache=True, nogil=True)
def obstacle_repulsion_at(
    stack: FloatArray,
    ox: float,
    oy: float,
    res: float,
    px: float,
    py: float,
    gain: float,
    influence: float,
    min_distance: float,
) -> tuple[float, float]:
    """:class:`ObstacleField` at one point ``(px, py)`` [m] -> ``(fx, fy)`` [m]."""
    d, gx, gy = bilinear(stack, ox, oy, res, px, py)
    norm = max(np.hypot(gx, gy), 1.0)
    if d >= influence:
        return 0.0, 0.0
    de = max(d, min_distance)
    mag = gain * (1.0 / de - 1.0 / influence) / de**2
    return mag * gx / norm, mag * gy / norm


@njit(cache=True, nogil=True)
def flow_at(
    starts: FloatArray,
    dirs: FloatArray,
    lengths: FloatArray,
    k1: float,
    k2: float,
    clamp: bool,
    px: float,
    py: float,
    lo: int,
    hi: int,
) -> tuple[float, float, int]:
    """Eq. (1) at one point ``(px, py)`` [m] over the segments ``lo <= i < hi`` ->
    ``(fx, fy, i)``: the field [m] and the nearest segment (ties to the higher index), as
    :meth:`FlowField.__call__` with ``progress=lo, horizon=hi-lo``."""
    s = starts.shape[0]
    lo = min(max(lo, 0), s - 1)
    hi = min(max(hi, lo + 1), s)
    best = np.inf
    for i in range(lo, hi):
        t = min(max((px - starts[i, 0]) * dirs[i, 0] + (py - starts[i, 1]) * dirs[i, 1], 0.0),
                lengths[i])  # fmt: skip
        d = np.hypot(px - starts[i, 0] - t * dirs[i, 0], py - starts[i, 1] - t * dirs[i, 1])
        best = min(best, d)
    k = lo
    cx = 0.0
    cy = 0.0
    dk = 0.0
    for i in range(lo, hi):
        t = min(max((px - starts[i, 0]) * dirs[i, 0] + (py - starts[i, 1]) * dirs[i, 1], 0.0),
                lengths[i])  # fmt: skip
        qx = starts[i, 0] + t * dirs[i, 0]
        qy = starts[i, 1] + t * dirs[i, 1]
        d = np.hypot(px - qx, py - qy)
        if d <= best + _TIE:
            k, cx, cy, dk = i, qx, qy, d
    nx, ny = dirs[k, 0], dirs[k, 1]
    if clamp:
        bx, by = cx - px, cy - py
    else:
        ax, ay = starts[k, 0] - px, starts[k, 1] - py
        dot = ax * nx + ay * ny
        bx, by = ax - dot * nx, ay - dot * ny
    w = np.exp(-k1 * dk)
    return (1.0 - w) * bx + k2 * w * nx, (1.0 - w) * by + k2 * w * ny, k


@njit(cache=True, nogil=True)
def pair_force_sum(
    pkx: float,
    pky: float,
    mkx: float,
    mky: float,
    rk: float,
    pj: FloatArray,
    mj: FloatArray,
    rj: FloatArray,
    vj: FloatArray,
    rho: float,
    bounded: bool,
    no_attraction: bool,
    see_stationary: bool,
    gap_gain: float,
    gap_influence: float,
    pass_on_right: bool,
    pass_gain: float,
    hx: float,
    hy: float,
    stack: FloatArray,
    ox: float,
    oy: float,
    res: float,
    safety_margin: float,
    obstacle_margin: float,
) -> FloatArray:
    """The sum (2,) over the K peers of ``dipole-flow``'s extended pair force on agent ``k``.

    Per peer: eq. (2) (:func:`dipole_pair_forces`, with ``d_min = max(rk + rj, 1e-3)`` when
    ``bounded``), then :func:`without_attraction`, :func:`gap_repulsion` (``min_gap`` 0.02 m)
    and :func:`pass_right`, each when its flag is set, in this order. The passing side of a
    stationary peer (speed of ``vj`` below 0.05 m/s) is the left when the clearance (``stack``,
    as :meth:`ObstacleField.distance`) at its right-hand passing point leaves less than
    ``obstacle_margin`` and the left leaves more (:func:`~swarm.control.dipole_field.passing_side`).
    Agent ``k`` at ``(pkx, pky)`` [m] with moment ``(mkx, mky)`` [m] and unit heading
    ``(hx, hy)``; peers' positions [m], moments [m], velocities ``vj`` [m/s], radii [m].
    """
    out = np.zeros(2)
    for j in range(pj.shape[0]):
        dx = pkx - pj[j, 0]
        dy = pky - pj[j, 1]
        r = np.hypot(dx, dy)
        if r > _EPS:
            ux, uy = dx / r, dy / r
        else:
            ux, uy = 0.0, 0.0
        fx = 0.0
        fy = 0.0
        if r > _EPS:
            r_eff = max(r, max(rk + rj[j], 1e-3)) if bounded else r
            coef = 3.0 * rho / r_eff**4
            a = mj[j, 0] * ux + mj[j, 1] * uy
            b = mkx * ux + mky * uy
            g = mj[j, 0] * mkx + mj[j, 1] * mky
            fx = coef * (a * mkx + b * mj[j, 0] + (g - 5.0 * a * b) * ux)
            fy = coef * (a * mky + b * mj[j, 1] + (g - 5.0 * a * b) * uy)
        if no_attraction:
            radial = fx * ux + fy * uy
            if radial < 0.0:
                fx -= radial * ux
                fy -= radial * uy
        if see_stationary:
            gap = r - rk - rj[j]
            if gap < gap_influence:
                ge = max(gap, 0.02)
                mag = gap_gain * (1.0 / ge - 1.0 / gap_influence) / ge**2
                fx += mag * ux
                fy += mag * uy
        if pass_on_right:
            side = 1.0
            if np.hypot(vj[j, 0], vj[j, 1]) < 0.05:
                reach = rj[j] + rk + safety_margin
                rxp, ryp = pj[j, 0] + reach * hy, pj[j, 1] - reach * hx
                lxp, lyp = pj[j, 0] - reach * hy, pj[j, 1] + reach * hx
                r_room = bilinear(stack, ox, oy, res, rxp, ryp)[0] - rk
                l_room = bilinear(stack, ox, oy, res, lxp, lyp)[0] - rk
                if r_room < obstacle_margin and l_room > r_room:
                    side = -1.0
            radial = max(fx * ux + fy * uy, 0.0)
            ahead = max(-(ux * hx + uy * hy), 0.0)
            c = pass_gain * radial * ahead * side
            fx += c * -uy
            fy += c * ux
        out[0] += fx
        out[1] += fy
    return out


@njit(cache=True, nogil=True)
def segment_free(
    occupied: NDArray[np.bool_],
    ox: float,
    oy: float,
    res: float,
    ax: float,
    ay: float,
    bx: float,
    by: float,
) -> bool:
    """:func:`~swarm.control.static_field.segment_is_free` for the grid ``occupied`` (H, W)
    with origin ``(ox, oy)`` [m] and ``res`` [m/cell]: the segment ``(ax, ay)``-``(bx, by)``
    [m]. Sweeps the cell columns the segment crosses and, in each, the rows of its y range
    (the cells whose closed squares it meets), clipping each blocked one as the reference
    does: linear in the segment's length, not in its bounding box."""
    h = occupied.shape[0]
    w = occupied.shape[1]
    qax, qay = (ax - ox) / res, (ay - oy) / res
    qbx, qby = (bx - ox) / res, (by - oy) / res
    for q, n in ((qax, w), (qay, h), (qbx, w), (qby, h)):
        if not (0.0 <= q <= n):
            return False
    dx, dy = qbx - qax, qby - qay
    c_lo = max(int(np.floor(min(qax, qbx))) - 1, 0)
    c_hi = min(int(np.floor(max(qax, qbx))) + 1, w - 1)
    for ix in range(c_lo, c_hi + 1):
        # the segment's y range over the column [ix, ix + 1] (+ a cell of slack)
        if abs(dx) < _EPS:
            ya, yb = qay, qby
        else:
            t0 = min(max((ix - qax) / dx, 0.0), 1.0)
            t1 = min(max((ix + 1 - qax) / dx, 0.0), 1.0)
            ya, yb = qay + t0 * dy, qay + t1 * dy
        r_lo = max(int(np.floor(min(ya, yb))) - 1, 0)
        r_hi = min(int(np.floor(max(ya, yb))) + 1, h - 1)
        for iy in range(r_lo, r_hi + 1):
            if not occupied[iy, ix]:
                continue
            x0, y0 = ix + _TIE, iy + _TIE
            x1, y1 = ix + 1 - _TIE, iy + 1 - _TIE
            t_in, t_out = 0.0, 1.0
            inside = True
            for qa, d, c0, c1 in ((qax, dx, x0, x1), (qay, dy, y0, y1)):
                if abs(d) < _EPS:
                    if not (c0 < qa < c1):
                        inside = False
                    continue
                ta, tb = (c0 - qa) / d, (c1 - qa) / d
                t_in = max(t_in, min(ta, tb))
                t_out = min(t_out, max(ta, tb))
            if inside and t_in < t_out:
                return False
    return True


@njit(cache=True, nogil=True)
def conflict_weights_at(
    px: float,
    py: float,
    vx: float,
    vy: float,
    radius: float,
    pos: FloatArray,
    vel: FloatArray,
    radii: FloatArray,
    horizon: float,
    clearance: float,
    near: float,
) -> FloatArray:
    """:func:`~swarm.control.dipole_field.conflict_weights` for the agent at ``(px, py)`` [m]
    driving ``(vx, vy)`` [m/s]: per peer (K,) in [0, 1]."""
    n = pos.shape[0]
    out = np.empty(n)
    for j in range(n):
        dx, dy = px - pos[j, 0], py - pos[j, 1]
        ux, uy = vx - vel[j, 0], vy - vel[j, 1]
        uu = ux * ux + uy * uy
        t = -(dx * ux + dy * uy) / max(uu, 1e-12) if uu > 1e-12 else 0.0
        t = min(max(t, 0.0), horizon)
        gap_now = np.hypot(dx, dy) - radius - radii[j]
        if gap_now < near:
            out[j] = 1.0
            continue
        miss = np.hypot(dx + ux * t, dy + uy * t) - radius - radii[j]
        out[j] = min(max((2.0 * clearance - miss) / max(clearance, 1e-9), 0.0), 1.0)
    return out


@njit(cache=True, nogil=True)
def anticipation_at(
    px: float,
    py: float,
    vx: float,
    vy: float,
    radius: float,
    pos: FloatArray,
    vel: FloatArray,
    radii: FloatArray,
    hx: float,
    hy: float,
    horizon: float,
    clearance: float,
    share: float,
    tau: float,
) -> tuple[float, float]:
    """:func:`~swarm.control.dipole_field.anticipation` for the agent at ``(px, py)`` [m]
    driving ``(vx, vy)`` [m/s] with heading ``(hx, hy)``: the correction [m/s]."""
    cx, cy = 0.0, 0.0
    for j in range(pos.shape[0]):
        dx, dy = px - pos[j, 0], py - pos[j, 1]
        ux, uy = vx - vel[j, 0], vy - vel[j, 1]
        uu = ux * ux + uy * uy
        t = -(dx * ux + dy * uy) / max(uu, 1e-9) if uu > 1e-9 else 0.0
        ex, ey = dx + ux * t, dy + uy * t
        miss = np.hypot(ex, ey)
        big_r = radius + radii[j] + clearance
        if not (t > 0.0 and t <= horizon and miss < big_r):
            continue
        if miss > 1e-3:
            nx, ny = ex / max(miss, 1e-3), ey / max(miss, 1e-3)
        else:
            nx, ny = hy, -hx
        k = (1.0 if np.hypot(vel[j, 0], vel[j, 1]) < 0.05 else share) * (big_r - miss)
        k = k / max(t, tau)
        cx += k * nx
        cy += k * ny
    return cx, cy


AOT_EXPORTS = {
    "obstacle_repulsion_at": "UniTuple(f8, 2)(f8[:, :, ::1], f8, f8, f8, f8, f8, f8, f8, f8)",
    "flow_at": "Tuple((f8, f8, i8))(f8[:, ::1], f8[:, ::1], f8[::1], f8, f8, b1, f8, f8, i8, i8)",
    "pair_force_sum": "f8[::1](f8, f8, f8, f8, f8, f8[:, ::1], f8[:, ::1], f8[::1], f8[:, ::1], "
    "f8, b1, b1, b1, f8, f8, b1, f8, f8, f8, f8[:, :, ::1], f8, f8, f8, f8, f8)",
    "segment_free": "b1(b1[:, ::1], f8, f8, f8, f8, f8, f8, f8)",
    "conflict_weights_at": "f8[::1](f8, f8, f8, f8, f8, f8[:, ::1], f8[:, ::1], f8[::1], "
    "f8, f8, f8)",
    "anticipation_at": "UniTuple(f8, 2)(f8, f8, f8, f8, f8, f8[:, ::1], f8[:, ::1], f8[::1], "
    "f8, f8, f8, f8, f8, f8)",
}
"""Entry points of the ahead-of-time build (:mod:`swarm.core.native`): numba signatures."""
