"""The ORCA baseline (RVO2 through ``pyrvo``) as a controller: ``"orca"``.

Each agent computes its own command with a private RVO2 simulator that holds the static
obstacles (the map's merged rectangles and four border walls, as counter-clockwise polygons,
built once) and, every tick, the agent itself plus its neighbours as received (positions,
velocities, radii + ``radius_margin``). One ``doStep`` of that simulator gives the agent's new
velocity, which is the command; the neighbours' own results are discarded. Everyone doing the
same is ORCA's reciprocal, decentralised scheme.

Preferred velocity: toward a carrot on the agent's Theta* path -- the farthest of the points
``lookahead`` m, 2/3, 1/3 and 1/6 of that ahead of its foot point (arc length, progress tracked
as ``dipole-flow`` does) that RVO2 sees from the agent (``queryVisibility`` with the agent's
radius); within ``slow_radius`` straight to the goal. Speed ``min(v_max, sqrt(2 goal_accel
d))`` (the same goal braking as ``dipole-flow``). A seeded random nudge of at most ``nudge``
m/s is added to it each tick (uniform direction, uniform radius): without it symmetric
encounters deadlock in ORCA (a known property of the method).

Defaults: the best set of a sweep over the whole suite (``time_horizon`` in {1, 2, 4} s x
``nudge`` in {0.05, 0.2} m/s x ``radius_margin`` in {0.05, 0.15} m, one set for every scenario;
``docs/method.md``): ``time_horizon`` 4 s, ``nudge`` 0.2 m/s, ``radius_margin`` 0.05 m.

Imported only where used: the registry imports it when ``"orca"`` is asked for.
"""

from __future__ import annotations

import math
import zlib
from typing import ClassVar

import numpy as np
import pyrvo
from numpy.typing import NDArray

from swarm.control.neighbours import select_neighbours
from swarm.control.params import FlowParams, OrcaParams
from swarm.control.state import AgentState, Neighbours, PathLike
from swarm.control.static_field import FlowField
from swarm.core.grid import OccupancyGrid
from swarm.core.obstacles import border, rectangles

__all__ = ["OrcaController", "obstacle_polygons"]

FloatArray = NDArray[np.float64]


def obstacle_polygons(grid: OccupancyGrid) -> list[FloatArray]:
    """The map's static obstacles as counter-clockwise rectangles (4, 2) [m, world frame]:
    the merged blocked-cell rectangles and four walls just outside the map."""
    boxes = np.concatenate([rectangles(grid), border(grid)])
    return [
        np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
        for x0, y0, x1, y1 in boxes.tolist()
    ]


class OrcaController:
    """``"orca"``: ORCA (RVO2) toward a carrot on the Theta* path (module docstring)."""

    name: str = "orca"
    params_type: ClassVar[type[FlowParams]] = OrcaParams

    def __init__(
        self, path: PathLike, grid: OccupancyGrid, params: FlowParams | None = None
    ) -> None:
        p = params if params is not None else OrcaParams()
        if not isinstance(p, OrcaParams):
            raise TypeError(f"orca needs OrcaParams, got {type(params)}")
        self.params: OrcaParams = p
        self.path = path
        self.grid = grid
        self.flow = FlowField(np.asarray(path.waypoints, dtype=np.float64), 1.0, 1.0)
        f = self.flow
        self._cum = np.concatenate([[0.0], np.cumsum(f.lengths)])
        self.progress = 0
        self._rng: np.random.Generator | None = None
        sim = pyrvo.RVOSimulator()
        sim.set_time_step(p.time_step)
        for poly in obstacle_polygons(grid):
            sim.add_obstacle([(float(x), float(y)) for x, y in poly])
        sim.process_obstacles()
        self._sim = sim

    @property
    def neighbour_radius(self) -> float:
        """RVO2's ``neighbor_dist`` [m]: ORCA ignores agents beyond it."""
        return self.params.neighbor_dist

    def arrived(self, me: AgentState) -> bool:
        """``|goal - p| <= goal_tolerance``."""
        return me.distance_to_goal <= self.params.goal_tolerance

    def _point_at(self, s: float) -> FloatArray:
        """The path point at arc length ``s`` [m] (clamped to the path)."""
        f = self.flow
        s = min(max(s, 0.0), float(self._cum[-1]))
        i = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, f.n_segments - 1))
        out: FloatArray = f.starts[i] + (s - self._cum[i]) * f.directions[i]
        return out

    def carrot(self, me: AgentState) -> FloatArray:
        """The point (2,) [m] the preferred velocity aims at."""
        p = self.params
        if me.distance_to_goal < p.slow_radius:
            return me.goal
        f = self.flow
        i, _ = f.nearest_segment(me.position, progress=self.progress, horizon=2)
        self.progress = int(i[0])
        k = self.progress
        t = float(np.dot(me.position - f.starts[k], f.directions[k]))
        s0 = float(self._cum[k] + min(max(t, 0.0), f.lengths[k]))
        here = (float(me.position[0]), float(me.position[1]))
        for frac in (1.0, 2.0 / 3.0, 1.0 / 3.0):
            q = self._point_at(s0 + frac * p.lookahead)
            if self._sim.query_visibility(here, (float(q[0]), float(q[1])), me.radius):
                return q
        return self._point_at(s0 + p.lookahead / 6.0)

    def preferred_velocity(self, me: AgentState) -> FloatArray:
        """Toward the carrot at ``min(v_max, sqrt(2 goal_accel d_goal))`` plus the nudge."""
        p = self.params
        to = self.carrot(me) - me.position
        dist = float(np.hypot(to[0], to[1]))
        speed = min(me.max_speed, math.sqrt(2.0 * p.goal_accel * me.distance_to_goal))
        v = to / dist * speed if dist > 1e-9 else np.zeros(2)
        if p.nudge > 0:
            if self._rng is None:
                self._rng = np.random.default_rng([int(p.seed), zlib.crc32(me.id.encode())])
            ang = self._rng.uniform(0.0, 2.0 * math.pi)
            mag = p.nudge * self._rng.uniform()
            v = v + mag * np.array([math.cos(ang), math.sin(ang)])
        out: FloatArray = v
        return out

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        """Velocity command (2,) [m/s, world frame]: agent 0's velocity after one RVO2 step."""
        if self.arrived(me):
            return np.zeros(2)
        p = self.params
        sim = self._sim
        sim.clear_agents()
        margin = p.radius_margin
        vmax = me.max_speed
        nb = int(p.max_neighbors)
        sim.add_agent(
            (float(me.position[0]), float(me.position[1])),
            p.neighbor_dist,
            nb,
            p.time_horizon,
            p.time_horizon_obst,
            me.radius + margin,
            vmax,
            (float(me.velocity[0]), float(me.velocity[1])),
        )
        pref = self.preferred_velocity(me)
        sim.set_agent_pref_velocity(0, (float(pref[0]), float(pref[1])))
        near = select_neighbours(me, peers, p.neighbor_dist, extrapolate=False)
        for k in range(len(near)):
            pos = near.positions[k]
            vel = near.velocities[k]
            j = sim.add_agent(
                (float(pos[0]), float(pos[1])),
                p.neighbor_dist,
                nb,
                p.time_horizon,
                p.time_horizon_obst,
                float(near.radii[k]) + margin,
                max(float(np.hypot(vel[0], vel[1])), 1e-3),
                (float(vel[0]), float(vel[1])),
            )
            sim.set_agent_pref_velocity(j, (float(vel[0]), float(vel[1])))
        sim.do_step()
        v = sim.get_agent_velocity(0)
        out = np.array([v.x, v.y], dtype=np.float64)
        if not np.all(np.isfinite(out)):
            return np.zeros(2)
        return out
