"""``"dipole-flow"``: the dependable dipole flow field, the project's default controller."""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
from numpy.typing import NDArray

from swarm.control.controllers.dipole_paper import PaperDipoleFlowController
from swarm.control.kernels import (
    anticipation_at,
    conflict_weights_at,
    filter_velocity_kernel,
    obstacle_constraints_kernel,
    pair_force_sum,
    segment_free,
)
from swarm.control.neighbours import near_arrays, select_neighbours
from swarm.control.params import DipoleFlowParams, FlowParams
from swarm.control.state import AgentState, FloatArray, Neighbours, PathLike
from swarm.control.static_field import FlowField
from swarm.core.grid import OccupancyGrid

__all__ = ["DipoleFlowController"]


class DipoleFlowController(PaperDipoleFlowController):
    """``"dipole-flow"``: the dependable dipole flow field (the default).

    The literal method (moments ``m = c v``, eqs. (1)-(3)) plus switchable extensions, each a
    flag of :class:`DipoleFlowParams` (all on by default), applied in this order:

    1. peers: non-finite data dropped (always), positions extrapolated by their age;
    2. path term with progress tracking, plus the obstacle repulsion (``F_flow``);
    3. per peer: eq. (2) with a bounded near field (the peer's moment weighted by the
       predicted conflict, ``conflict_gate``), its attraction removed, plus the gap repulsion,
       plus the pass-on-the-right term; faded near the goal; summed (``F_dip``); with
       ``steer_only`` its part opposing the heading dropped (the peers turn, the filter brakes);
    4. deadlock recovery: a side-step to the right is added to the unit flow while active;
    5. ``F = alpha unit(F_flow) + beta F_dip``; velocity ``speed * F / max(|F|, 1)``, plus the
       agent's share of the change that clears every predicted conflict (``anticipate``,
       :func:`~swarm.control.dipole_field.anticipation`), within the speed limit;
    6. the safety filter limits every closing speed to what can still be braked.

    A non-finite result becomes a zero command.
    """

    name: str = "dipole-flow"
    params_type: ClassVar[type[FlowParams]] = DipoleFlowParams
    params: DipoleFlowParams

    def __init__(
        self, path: PathLike, grid: OccupancyGrid, params: FlowParams | None = None
    ) -> None:
        super().__init__(path, grid, params)
        if self.params.clamp_to_segment:
            wp = np.asarray(path.waypoints, dtype=np.float64)
            self.flow = FlowField(wp, self.params.k1, self.params.k2, clamp_to_segment=True)
        f = self.flow
        self._occupied = np.ascontiguousarray(grid.occupied, dtype=np.bool_)
        self._last_t: float | None = None
        self._best_progress = -math.inf
        self._best_at = 0.0
        self._recover_until = -math.inf
        # the path as plain floats, for a tick's arithmetic (FlowController._path_xy): the
        # waypoints, and per segment its start, unit direction, length and the arc length at
        # its start [m]
        wp = np.asarray(path.waypoints, dtype=np.float64).reshape(-1, 2)
        self._waypoint_list = [(float(x), float(y)) for x, y in wp]
        cum = np.concatenate([[0.0], np.cumsum(f.lengths)])
        self._segments = [
            (float(a[0]), float(a[1]), float(d[0]), float(d[1]), float(n), float(c))
            for a, d, n, c in zip(f.starts, f.directions, f.lengths, cum[:-1], strict=True)
        ]
        self._inflated_cache: dict[float, NDArray[np.bool_]] = {}

    # -- 1. peers
    def _peers(self, me: AgentState, peers: Neighbours) -> Neighbours:
        """The peers that act on ``me`` (finite, other ids, within ``neighbour_radius`` after
        extrapolation by their age when ``extrapolate_peers``)."""
        return select_neighbours(
            me, peers, self.params.neighbour_radius, extrapolate=self.params.extrapolate_peers
        )

    # -- 2. path
    def _segment_window(self, me: AgentState) -> tuple[int, int]:
        if not self.params.track_progress:
            return 0, self.flow.n_segments
        return self.progress, self.progress + 2

    def _on_segment(self, k: int) -> None:
        if self.params.track_progress:
            self.progress = int(k)

    def path_progress(self, me: AgentState) -> float:
        """Arc length [m] along the path of the agent's foot point on its current segment."""
        ax, ay, ux, uy, length, at = self._segments[min(self.progress, len(self._segments) - 1)]
        t = (float(me.position[0]) - ax) * ux + (float(me.position[1]) - ay) * uy
        return at + min(max(t, 0.0), length)

    def path_field(self, me: AgentState) -> FloatArray:
        """The path term (2,) [m]: with ``shortcut``, ``k2`` times the unit vector to the
        farthest waypoint ahead that the agent sees (a straight segment free on the map
        inflated by its radius, the goal first); with ``aim_at_corner`` (and
        ``track_progress``), to the end of the current segment when the agent sees it;
        otherwise, or when it sees none, eq. (1) of the tracked segments
        (:meth:`FlowController.path_field`, which also keeps the progress and the terminal
        rule)."""
        return np.array(self._path_xy(me))

    def _path_xy(self, me: AgentState) -> tuple[float, float]:
        """:meth:`path_field` as two floats."""
        base = super()._path_xy(me)
        p = self.params
        corner = p.aim_at_corner and p.track_progress
        if not (p.shortcut or corner) or me.distance_to_goal < p.slow_radius:
            return base
        occ = self._inflated(me.radius)
        ox, oy = self._origin
        px, py = float(me.position[0]), float(me.position[1])
        i = self.progress
        wp = self._waypoint_list
        ahead = wp[:i:-1] if p.shortcut else wp[i + 1 : i + 2]
        for qx, qy in ahead:  # the goal first, down to the segment's end
            dx, dy = qx - px, qy - py
            n = math.hypot(dx, dy)
            if n > 1e-9 and segment_free(occ, ox, oy, self._res, px, py, qx, qy):
                return p.k2 * dx / n, p.k2 * dy / n
        return base

    def _inflated(self, radius: float) -> NDArray[np.bool_]:
        """The map inflated by ``radius`` [m] as a contiguous bool array (cached per radius)."""
        key = float(radius)
        occ = self._inflated_cache.get(key)
        if occ is None:
            occ = np.ascontiguousarray(self.grid.inflate(radius).occupied, dtype=np.bool_)
            self._inflated_cache[key] = occ
        return occ

    # -- 3. peers' field
    def dipole_vector(self, me: AgentState, peers: Neighbours) -> FloatArray:
        """``sum_j`` of the extended pair forces (2,) [-] on ``me``, faded near the goal (the
        compiled :func:`~swarm.control.fields_numba.pair_force_sum`; its reference is
        :func:`~swarm.control.dipole_field.extended_pair_forces`)."""
        near = self._peers(me, peers)
        if len(near) == 0:
            return np.zeros(2)
        hx, hy = _unit_xy(*self._flow_xy(me))
        pos, vel, radii = np.array(near.positions), np.array(near.velocities), np.array(near.radii)
        return np.array(self._dipole_xy(me, pos, vel, radii, hx, hy))

    def _dipole_xy(
        self,
        me: AgentState,
        pos: FloatArray,
        vel: FloatArray,
        radii: FloatArray,
        hx: float,
        hy: float,
    ) -> tuple[float, float]:
        """:meth:`dipole_vector` of the selected peers' arrays and the unit heading
        ``(hx, hy)``, as two floats."""
        p = self.params
        c = p.moment_scale
        ox, oy = self._origin
        moments = c * vel
        if p.conflict_gate and len(pos):
            sp = self.speed(me)
            w = conflict_weights_at(
                float(me.position[0]), float(me.position[1]), sp * hx, sp * hy, me.radius,
                pos, vel, radii, p.conflict_horizon, p.conflict_clearance, p.conflict_near,
            )  # fmt: skip
            moments = moments * w[:, None]
        out = pair_force_sum(
            float(me.position[0]),
            float(me.position[1]),
            c * float(me.velocity[0]),
            c * float(me.velocity[1]),
            me.radius,
            pos,
            moments,
            radii,
            vel,
            p.rho,
            p.bounded_near_field,
            p.no_attraction,
            p.see_stationary,
            p.gap_gain,
            p.gap_influence,
            p.pass_on_right,
            p.pass_gain,
            hx,
            hy,
            self._stack,
            ox,
            oy,
            self._res,
            p.safety_margin,
            p.obstacle_margin,
        )
        fx, fy = float(out[0]), float(out[1])
        if p.fade_near_goal:
            fade = min(1.0, me.distance_to_goal / p.slow_radius)
            fx, fy = fx * fade, fy * fade
        return fx, fy

    def _in_the_open(self, me: AgentState) -> bool:
        """Whether the agent is at least ``steer_only_clearance`` [m] clear of every static
        obstacle (always, for 0)."""
        c = self.params.steer_only_clearance
        if c <= 0.0:
            return True
        x, y = float(me.position[0]), float(me.position[1])
        return self.obstacles.distance_at(x, y) - me.radius >= c

    # -- 5. speed
    def speed(self, me: AgentState) -> float:
        """``v_max`` far from the goal; near it ``sqrt(2 goal_accel d)`` (``goal_braking``)
        or ``v_max d / slow_radius``."""
        p = self.params
        d = me.distance_to_goal
        if p.goal_braking:
            return min(me.max_speed, math.sqrt(2.0 * p.goal_accel * d))
        return me.max_speed * min(1.0, d / p.slow_radius)

    def _period(self, t: float) -> float:
        last, self._last_t = self._last_t, t
        period = self.params.control_period
        if last is not None and 0.0 < t - last < 1.0:
            period = max(period, t - last)
        return period

    # -- 4. deadlock
    def _recovering(self, me: AgentState, t: float) -> bool:
        p = self.params
        if not p.deadlock_recovery:
            return False
        s = self.path_progress(me)
        if s > self._best_progress + p.stuck_progress or self._best_progress == -math.inf:
            self._best_progress = s
            self._best_at = t
        elif t - self._best_at >= p.stuck_time and t >= self._recover_until:
            self._recover_until = t + p.recovery_time
            self._best_at = t + p.recovery_time  # a fresh window after the manoeuvre
        return t < self._recover_until

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        """Velocity command (2,) [m/s, world frame]; zero once arrived, and zero for an own
        state that is not finite (the agent process checks its states, a library caller may
        not: a NaN position made the goal distance NaN and the speed the maximum)."""
        x, y = float(me.position[0]), float(me.position[1])
        vx, vy = float(me.velocity[0]), float(me.velocity[1])
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(vx) and math.isfinite(vy)):
            return np.zeros(2)
        if self.arrived(me):
            return np.zeros(2)
        p = self.params
        period = self._period(t)
        pos, vel, radii, ages = near_arrays(
            me, peers, p.neighbour_radius, extrapolate=p.extrapolate_peers
        )
        # plain floats from here on (FlowController._path_xy says why)
        hx, hy = _unit_xy(*self._flow_xy(me))
        fx, fy = self._dipole_xy(me, pos, vel, radii, hx, hy) if len(pos) else (0.0, 0.0)
        in_the_open = self._in_the_open(me)
        if p.steer_only and in_the_open:
            back = min(fx * hx + fy * hy, 0.0)
            fx, fy = fx - back * hx, fy - back * hy
        ux, uy = hx, hy
        if self._recovering(me, t):
            ux, uy = _unit_xy(hx + hy, hy - hx)
        tx, ty = p.alpha * ux + p.beta * fx, p.alpha * uy + p.beta * fy
        norm = math.hypot(tx, ty)
        if norm < 1e-12:
            vx = vy = 0.0
        else:
            sp, d = self.speed(me), (max(norm, 1.0) if p.speed_from_field else norm)
            vx, vy = sp * tx / d, sp * ty / d
        if p.anticipate and len(pos):
            cx, cy = anticipation_at(
                x, y, vx, vy,
                me.radius, pos, vel, radii, hx, hy,
                p.anticipation_horizon,
                p.anticipation_clearance if in_the_open else p.anticipation_clearance_walls,
                p.anticipation_share,
                p.anticipation_tau,
            )  # fmt: skip
            if cx != 0.0 or cy != 0.0:
                vx, vy = vx + cx, vy + cy
                sp = math.hypot(vx, vy)
                if sp > me.max_speed:
                    vx, vy = vx * (me.max_speed / sp), vy * (me.max_speed / sp)
        if p.safety_filter:
            vx, vy = self._filter_xy(me, pos, radii, ages, vx, vy, period)
        if not (math.isfinite(vx) and math.isfinite(vy)):
            return np.zeros(2)
        return np.array([vx, vy])

    # -- 6. safety
    def _filter_xy(
        self,
        me: AgentState,
        pos: FloatArray,
        radii: FloatArray,
        ages: FloatArray,
        vx: float,
        vy: float,
        period: float,
    ) -> tuple[float, float]:
        """The safety filter of the command ``(vx, vy)``: the compiled ``filter_velocity_kernel``
        and ``obstacle_constraints_kernel`` of :mod:`swarm.control.safety_numba` (references:
        ``filter_velocity`` and ``obstacle_constraints`` of :mod:`swarm.control.safety`)."""
        p = self.params
        ox, oy = self._origin
        px, py = float(me.position[0]), float(me.position[1])
        dist, normals = obstacle_constraints_kernel(
            self._occupied, ox, oy, self._res, px, py, me.radius + 0.8, 8
        )
        out: tuple[float, float] = filter_velocity_kernel(
            vx,
            vy,
            px,
            py,
            me.radius,
            me.max_speed,
            pos,
            radii,
            period + ages,
            dist - me.radius,
            normals,
            period + me.age if p.wall_age else period,
            p.brake_accel,
            p.safety_margin,
            p.obstacle_margin,
            3.0,
            float(me.velocity[0]),
            float(me.velocity[1]),
            0.9 * p.max_accel * period,
            p.stopping_certificate,
        )
        return out


def _unit_xy(x: float, y: float) -> tuple[float, float]:
    n = math.hypot(x, y)
    return (x / n, y / n) if n > 1e-12 else (0.0, 0.0)
