"""A decentralised safety filter on a velocity command: the numpy reference (the test oracle).

The world moves a robot toward its commanded velocity with a bounded acceleration, and a new
command can only arrive once per control period ``T`` (plus the age of the data it is based
on). The filter keeps every gap large enough to brake in: for a gap ``g`` [m] (surface to
surface) and a margin ``m``, a robot whose closing speed ``w`` [m/s] along the line of centres
obeys ::

    w T + w^2 / (2 a) <= s            (s = the share of g - m that is its own to use)

can always hold the command for ``T`` and then brake with deceleration ``a`` before the gap
reaches ``m``. Solving for ``w`` gives the closing-speed bound ::

    b(s) = sqrt((a T)^2 + 2 a s) - a T          for s >= 0,
    b(s) = -(sqrt((a T)^2 + 2 a |s|) - a T)     for s < 0 (inside the margin: back off),

continuous through 0.

**The stopping certificate** (``speed`` given). The bound above brakes each closing speed on its
own, as if the whole deceleration were available along every line of centres at once; with
several neighbours in different directions it is not (the acceleration is bounded as a vector),
which let a crowd squeeze a robot into a state that no command could keep safe. Instead every
bound is made to hold for *one* manoeuvre, the emergency stop: hold the command for ``T``, then
brake along the velocity's own direction with ``a`` until at rest. A robot at speed ``S`` stops
within ``S^2 / (2 a)`` along that straight line, of which ``w S / (2 a)`` lies along a line of
centres it closes on with speed ``w``; so ::

    w T + w S / (2 a) <= s      i.e.      w <= b_S(s) = s / (T + S / (2 a))     (s >= 0)

(``b(s)`` as above for ``s < 0``). ``b_S <= b`` whenever ``w <= S``, with equality head-on (``w =
S``). If every robot keeps every bound, all of them can stop at once: each one's stopping path is
a straight segment whose extent along each line of centres is within its share, so the
projection of the two positions onto that line -- a lower bound of their distance -- never
shrinks below the margin. The QP is linear in ``w``, so ``S`` is bounded from above: by the speed
limit, or by the current speed plus the window.

For another robot the two are reciprocal and each takes half of the gap
(``s = (g - m) / 2``, so each bounds its own approach and the sum stays brakeable when both
do); a static obstacle does not move, so ``s = g - m`` in full. Every bound is a half-plane
``n . v <= b`` on the velocity (``n`` the unit vector toward the peer or the obstacle). The
command is replaced by the closest velocity that satisfies all half-planes (an exact 2-D
quadratic programme: the command itself, its projection onto each line, or a vertex of two
lines, whichever is feasible and closest; with no feasible point, the candidate of least
worst violation), then clipped to the speed limit. This is a control-barrier-style filter:
the set of brakeable states is kept forward invariant, up to the discretisation.

The controllers run the compiled twins in :mod:`swarm.control.safety_numba`
(``tests/test_kernels.py`` checks that they agree, and ``tests/test_safety.py`` checks this
reference against an independent brute-force oracle).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import OccupancyGrid

__all__ = [
    "closing_speed_bound",
    "filter_velocity",
    "half_plane_qp",
    "obstacle_constraints",
]

FloatArray = NDArray[np.float64]
_TOL = 1e-9


def closing_speed_bound(
    share: ArrayLike, accel: float, period: ArrayLike, speed: float | None = None
) -> FloatArray:
    """The closing-speed bound ``b(s)`` [m/s] of the module docstring, or with ``speed`` the
    stopping certificate's ``b_S(s)`` (``s >= 0``; ``b(s)`` below 0).

    Args:
        share: ``s`` [m], the part of the gap beyond the margin this robot may use (any shape;
            negative = already inside the margin).
        accel: braking deceleration ``a`` [m/s^2], > 0.
        period: ``T`` [s], the time a command is held (control period + data age), broadcast
            with ``share``.
        speed: ``S`` [m/s], an upper bound of the robot's speed (``None``: the per-line bound).
    """
    s = np.asarray(share, dtype=np.float64)
    t = np.asarray(period, dtype=np.float64)
    at = accel * t
    mag = np.sqrt(at * at + 2.0 * accel * np.abs(s)) - at
    out: FloatArray = np.sign(s) * mag
    if speed is not None:
        stop = np.maximum(s, 0.0) / (t + max(float(speed), 0.0) / (2.0 * accel))
        out = np.where(s >= 0, np.minimum(out, stop), out)
    return out


def half_plane_qp(
    v_des: ArrayLike,
    normals: ArrayLike,
    bounds: ArrayLike,
    hard: ArrayLike | None = None,
) -> FloatArray:
    """The velocity (2,) closest to ``v_des`` with ``normals[i] . v <= bounds[i]`` for all i.

    Exact for two dimensions: the optimum is ``v_des`` itself, its projection onto one
    constraint line, or the intersection of two lines; all candidates are checked at once.
    If no point satisfies every constraint, the candidate with the smallest worst violation
    of the soft constraints is returned among those that satisfy the ``hard`` ones (a (K,)
    bool mask; by default none is hard).

    Args:
        v_des: desired velocity (2,) [m/s].
        normals: (K, 2) unit normals.
        bounds: (K,) bounds [m/s].
        hard: (K,) which constraints must hold even when the others cannot.
    """
    v = np.asarray(v_des, dtype=np.float64).reshape(2)
    n = np.asarray(normals, dtype=np.float64).reshape(-1, 2)
    b = np.asarray(bounds, dtype=np.float64).reshape(-1)
    if len(n) == 0 or np.all(n @ v <= b + _TOL):
        return v.copy()
    proj = v[None, :] - (n @ v - b)[:, None] * n  # (K, 2) projections onto each line
    cands = [proj]
    k = len(n)
    if k >= 2:
        i, j = np.triu_indices(k, 1)
        det = n[i, 0] * n[j, 1] - n[i, 1] * n[j, 0]
        ok = np.abs(det) > 1e-9
        i, j, det = i[ok], j[ok], det[ok]
        x = (b[i] * n[j, 1] - b[j] * n[i, 1]) / det
        y = (n[i, 0] * b[j] - n[j, 0] * b[i]) / det
        cands.append(np.column_stack([x, y]))
    c = np.concatenate(cands)
    excess = c @ n.T - b[None, :]  # (C, K) violation of every constraint by every candidate
    cost = np.sum((c - v) ** 2, axis=1)
    feasible = np.max(excess, axis=1) <= _TOL
    if feasible.any():
        best = int(np.argmin(np.where(feasible, cost, np.inf)))
    else:
        hm = np.zeros(k, dtype=bool) if hard is None else np.asarray(hard, dtype=bool)
        soft_viol = np.max(np.where(hm[None, :], -np.inf, excess), axis=1)
        hard_ok = np.max(np.where(hm[None, :], excess, -np.inf), axis=1) <= 1e-6
        if not hard_ok.any():
            hard_ok[:] = True
        best = int(np.argmin(np.where(hard_ok, soft_viol + 1e-6 * cost, np.inf)))
    out: FloatArray = c[best].copy()
    return out


def obstacle_constraints(
    grid: OccupancyGrid, position: ArrayLike, reach: float, sectors: int = 8
) -> tuple[FloatArray, FloatArray]:
    """The nearest blocked points around ``position``: distances (S,) [m] from the centre and
    unit directions (S, 2) toward them, at most one per angular sector.

    Exact on the grid: every blocked cell square (and the outside of the map) within ``reach``
    [m] of the point is measured to its nearest point; per sector of ``2 pi / sectors`` the
    nearest is kept, so a corner or a door jamb gives one constraint per wall instead of the
    single, blended direction of a distance-transform gradient.
    """
    p = np.asarray(position, dtype=np.float64).reshape(2)
    res = grid.resolution
    q = (p - np.asarray(grid.origin, dtype=np.float64)) / res  # lattice coordinates [cells]
    span = reach / res
    ix = np.arange(int(np.floor(q[0] - span)) - 1, int(np.floor(q[0] + span)) + 2)
    iy = np.arange(int(np.floor(q[1] - span)) - 1, int(np.floor(q[1] + span)) + 2)
    gx, gy = np.meshgrid(ix, iy)
    inside = (gx >= 0) & (gx < grid.width) & (gy >= 0) & (gy < grid.height)
    blocked = ~inside
    blocked[inside] = grid.occupied[gy[inside], gx[inside]]
    if not blocked.any():
        return np.zeros(0), np.zeros((0, 2))
    bx, by = gx[blocked], gy[blocked]
    nx = np.clip(q[0], bx, bx + 1)  # nearest point of each blocked square [cells]
    ny = np.clip(q[1], by, by + 1)
    dx, dy = (nx - q[0]) * res, (ny - q[1]) * res
    d = np.hypot(dx, dy)
    near = (d < reach) & (d > 1e-9)
    if not near.any():
        return np.zeros(0), np.zeros((0, 2))
    dx, dy, d = dx[near], dy[near], d[near]
    sector = np.floor((np.arctan2(dy, dx) + np.pi) / (2 * np.pi) * sectors).astype(np.int64)
    sector = np.minimum(sector, sectors - 1)
    order = np.lexsort((d, sector))
    first = np.ones(len(order), dtype=bool)
    first[1:] = sector[order][1:] != sector[order][:-1]
    keep = order[first]
    dist = d[keep]
    normals = np.column_stack([dx[keep], dy[keep]]) / dist[:, None]
    return dist, normals


def filter_velocity(
    v_des: ArrayLike,
    position: ArrayLike,
    radius: float,
    max_speed: float,
    *,
    peer_positions: ArrayLike,
    peer_radii: ArrayLike,
    peer_periods: ArrayLike,
    obstacle_gaps: ArrayLike | None = None,
    obstacle_normals: ArrayLike | None = None,
    obstacle_period: float = 0.05,
    accel: float = 2.0,
    margin: float = 0.05,
    obstacle_margin: float = 0.05,
    reach: float = 3.0,
    velocity: ArrayLike | None = None,
    window: float | None = None,
    stopping: bool = False,
) -> FloatArray:
    """The safe velocity (2,) [m/s, world frame] closest to ``v_des``.

    Args:
        v_des: desired velocity (2,) [m/s].
        position: the robot's centre (2,) [m, world frame].
        radius: its radius [m].
        max_speed: speed limit [m/s]; the result is clipped to it.
        peer_positions: (K, 2) centres of the other robots [m].
        peer_radii: (K,) their radii [m].
        peer_periods: (K,) ``T`` per peer [s]: the control period plus that peer's data age.
        obstacle_gaps: (S,) surface gaps [m] to nearby static obstacle points (``None``: none).
        obstacle_normals: (S, 2) unit directions *toward* those points.
        obstacle_period: ``T`` [s] for the obstacle (the control period).
        accel: braking deceleration [m/s^2] the filter assumes (at most the actuator's bound).
        margin: gap [m] kept to other robots.
        obstacle_margin: gap [m] kept to obstacles.
        reach: peers with a gap beyond this [m] are not constrained.
        velocity: the robot's current velocity (2,) [m/s]; with ``window``, the command is
            looked for within ``window`` [m/s] of it (a 12-gon circumscribing that disc, so
            its corners are at most 3.5 % farther): the change the actuator can make within
            one period, so the robot really has the commanded velocity when the next command
            comes and the bounds above hold for it. When no velocity in the window is safe,
            the window stays a hard limit and the worst closing-speed excess is minimised
            (brake as hard as possible, without a sideways swing that would eat the
            actuator's acceleration).
        stopping: use the stopping certificate ``b_S`` (module docstring) with ``S`` the
            smaller of ``max_speed`` and ``|velocity| + window`` (``max_speed`` without a
            window).
    """
    p = np.asarray(position, dtype=np.float64).reshape(2)
    pp = np.asarray(peer_positions, dtype=np.float64).reshape(-1, 2)
    pr = np.asarray(peer_radii, dtype=np.float64).reshape(-1)
    pt = np.asarray(peer_periods, dtype=np.float64).reshape(-1)
    rel = pp - p[None, :]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    gap = dist - radius - pr
    use = (gap < reach) & (dist > 1e-9)
    normals = rel[use] / dist[use, None]
    top: float | None = None
    if stopping:
        top = float(max_speed)
        if velocity is not None and window is not None and window > 0:
            v_now = np.asarray(velocity, dtype=np.float64).reshape(2)
            top = min(top, float(np.hypot(v_now[0], v_now[1])) + window)
    bounds = closing_speed_bound(0.5 * (gap[use] - margin), accel, pt[use], top)
    if obstacle_gaps is not None and obstacle_normals is not None:
        og = np.asarray(obstacle_gaps, dtype=np.float64).reshape(-1)
        on = np.asarray(obstacle_normals, dtype=np.float64).reshape(-1, 2)
        b_obs = closing_speed_bound(og - obstacle_margin, accel, obstacle_period, top)
        normals = np.vstack([normals, on])
        bounds = np.concatenate([bounds, b_obs])
    if velocity is not None and window is not None and window > 0:
        v0 = np.asarray(velocity, dtype=np.float64).reshape(2)
        ang = np.arange(12) * (np.pi / 6)
        wn = np.column_stack([np.cos(ang), np.sin(ang)])
        wb = wn @ v0 + window
        hard = np.concatenate([np.zeros(len(bounds), dtype=bool), np.ones(12, dtype=bool)])
        v = half_plane_qp(v_des, np.vstack([normals, wn]), np.concatenate([bounds, wb]), hard=hard)
    else:
        v = half_plane_qp(v_des, normals, bounds)
    speed = float(np.hypot(v[0], v[1]))
    if speed > max_speed:
        v = v * (max_speed / speed)
    return v
