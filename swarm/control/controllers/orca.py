"""The ORCA baseline (RVO2 through ``pyrvo``) as a controller: ``"orca"``.

Each agent computes its own command with a private RVO2 simulator that holds the static
obstacles (the map's merged rectangles and four border walls, as counter-clockwise polygons,
built once) and, every tick, the agent itself plus its neighbours as received (positions,
velocities, radii + ``radius_margin``). One ``doStep`` of that simulator gives the agent's new
velocity, which is the command; the neighbours' own results are discarded. Everyone doing the
same is ORCA's reciprocal, decentralised scheme.

Preferred velocity: toward the farthest waypoint ahead that RVO2 sees from the agent (the goal
first: in the open the goal itself, as RVO2's own examples aim; ``shortcut``), else toward a
carrot on the agent's Theta* path -- the farthest of the points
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
from collections.abc import Callable
from typing import Any, ClassVar

import numpy as np
import pyrvo
from numpy.typing import ArrayLike, NDArray

from swarm.control.neighbours import select_neighbours
from swarm.control.params import FlowParams, OrcaParams
from swarm.control.state import AgentState, Neighbours, PathLike
from swarm.control.static_field import FlowField
from swarm.core.grid import OccupancyGrid
from swarm.core.obstacles import border, rectangles

__all__ = [
    "AgentPool",
    "OrcaController",
    "PathCarrot",
    "obstacle_polygons",
    "preferred_velocity",
    "rvo_simulator",
]

FloatArray = NDArray[np.float64]


def obstacle_polygons(grid: OccupancyGrid) -> list[FloatArray]:
    """The map's static obstacles as counter-clockwise rectangles (4, 2) [m, world frame]:
    the merged blocked-cell rectangles and four walls just outside the map."""
    boxes = np.concatenate([rectangles(grid), border(grid)])
    return [
        np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)
        for x0, y0, x1, y1 in boxes.tolist()
    ]


def rvo_simulator(grid: OccupancyGrid, time_step: float) -> Any:
    """An empty RVO2 simulator holding the map's obstacles (:func:`obstacle_polygons`)."""
    sim = pyrvo.RVOSimulator()
    sim.set_time_step(time_step)
    for poly in obstacle_polygons(grid):
        sim.add_obstacle([(float(x), float(y)) for x, y in poly])
    sim.process_obstacles()
    return sim


class PathCarrot:
    """The point on a planned path that ORCA's preferred velocity aims at.

    With ``shortcut``: the farthest waypoint ahead (the goal first, then back to the end of the
    current segment) that ``visible(here, there, radius)`` confirms -- in the open, the goal
    itself, as RVO2's examples aim; otherwise (or when none is visible) the farthest of the
    points ``lookahead`` m, 2/3, 1/3 of that ahead of the agent's foot point on its path (arc
    length; the segment tracked as ``dipole-flow`` does: the current or the next, never
    backwards) that ``visible`` confirms, else the point ``lookahead / 6`` ahead. Within
    ``slow_radius`` of the goal, the goal.
    """

    def __init__(
        self, waypoints: ArrayLike, lookahead: float, slow_radius: float, shortcut: bool = True
    ) -> None:
        self.flow = FlowField(np.asarray(waypoints, dtype=np.float64), 1.0, 1.0)
        self._cum = np.concatenate([[0.0], np.cumsum(self.flow.lengths)])
        self.waypoints = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
        self.lookahead = float(lookahead)
        self.slow_radius = float(slow_radius)
        self.shortcut = bool(shortcut)
        self.progress = 0

    def at(self, s: float) -> FloatArray:
        """The path point at arc length ``s`` [m] (clamped to the path)."""
        f = self.flow
        s = min(max(s, 0.0), float(self._cum[-1]))
        i = int(np.clip(np.searchsorted(self._cum, s, side="right") - 1, 0, f.n_segments - 1))
        out: FloatArray = f.starts[i] + (s - self._cum[i]) * f.directions[i]
        return out

    def point(
        self,
        position: FloatArray,
        goal: FloatArray,
        radius: float,
        visible: Callable[[tuple[float, float], tuple[float, float], float], bool],
    ) -> FloatArray:
        """The carrot (2,) [m] for an agent at ``position`` going to ``goal``."""
        if float(np.hypot(*(goal - position))) < self.slow_radius:
            return np.asarray(goal, dtype=np.float64)
        f = self.flow
        i, _ = f.nearest_segment(position, progress=self.progress, horizon=2)
        self.progress = int(i[0])
        k = self.progress
        t = float(np.dot(position - f.starts[k], f.directions[k]))
        s0 = float(self._cum[k] + min(max(t, 0.0), f.lengths[k]))
        here = (float(position[0]), float(position[1]))
        if self.shortcut:
            for q in self.waypoints[:k:-1]:  # the goal first, down to the end of segment k
                if visible(here, (float(q[0]), float(q[1])), radius):
                    return np.array(q, dtype=np.float64)
        for frac in (1.0, 2.0 / 3.0, 1.0 / 3.0):
            q = self.at(s0 + frac * self.lookahead)
            if visible(here, (float(q[0]), float(q[1])), radius):
                return q
        return self.at(s0 + self.lookahead / 6.0)


def preferred_velocity(
    position: FloatArray,
    carrot: FloatArray,
    distance_to_goal: float,
    max_speed: float,
    params: OrcaParams,
    rng: np.random.Generator | None,
) -> FloatArray:
    """ORCA's preferred velocity (2,) [m/s]: toward ``carrot`` at ``min(v_max, sqrt(2
    goal_accel d_goal))``, plus a nudge of uniform direction and a radius uniform in ``[0,
    nudge]`` drawn from ``rng`` (none when ``nudge`` is 0)."""
    to = carrot - position
    dist = float(np.hypot(to[0], to[1]))
    speed = min(max_speed, math.sqrt(2.0 * params.goal_accel * distance_to_goal))
    v = to / dist * speed if dist > 1e-9 else np.zeros(2)
    if params.nudge > 0 and rng is not None:
        ang = rng.uniform(0.0, 2.0 * math.pi)
        mag = params.nudge * rng.uniform()
        v = v + mag * np.array([math.cos(ang), math.sin(ang)])
    out: FloatArray = v
    return out


class AgentPool:
    """The agents of a private RVO2 simulator, reused every tick.

    pyrvo's ``clear_agents`` deletes the agents but RVO2's k-d tree keeps pointers to them and
    only appends agents beyond the count it has seen (``KdTree::buildAgentTree``), so the next
    ``do_step`` reads freed memory (a use-after-free: ghost neighbours, and runs that differ
    from one execution to the next). The pool never deletes an agent: it adds agents when more
    are needed and parks the unused ones far apart and far away, beyond every neighbour range.
    """

    PARK = 1.0e5
    """[m] the parked agents' coordinate; they sit ``PARK_STEP`` apart."""
    PARK_STEP = 100.0

    def __init__(self, sim: Any, params: OrcaParams) -> None:
        self.sim = sim
        self.params = params
        self.size = 0
        self.used = 0

    def ensure(self, n: int) -> None:
        """At least ``n`` agents in the simulator."""
        p = self.params
        while self.size < n:
            self.sim.add_agent(
                self._parked(self.size),
                p.neighbor_dist,
                int(p.max_neighbors),
                p.time_horizon,
                p.time_horizon_obst,
                0.1,
                0.0,
                (0.0, 0.0),
            )
            self.size += 1

    def _parked(self, k: int) -> tuple[float, float]:
        return (self.PARK + self.PARK_STEP * k, self.PARK)

    def put(
        self,
        k: int,
        position: ArrayLike,
        velocity: ArrayLike,
        radius: float,
        max_speed: float,
        pref: ArrayLike,
    ) -> None:
        """Agent ``k`` at ``position`` [m] with ``velocity`` and preferred velocity ``pref``
        [m/s], ``radius`` [m] and ``max_speed`` [m/s]."""
        sim = self.sim
        pos, vel, pv = np.asarray(position), np.asarray(velocity), np.asarray(pref)
        sim.set_agent_position(k, (float(pos[0]), float(pos[1])))
        sim.set_agent_velocity(k, (float(vel[0]), float(vel[1])))
        sim.set_agent_pref_velocity(k, (float(pv[0]), float(pv[1])))
        sim.set_agent_radius(k, float(radius))
        sim.set_agent_max_speed(k, float(max_speed))

    def park_from(self, n: int) -> None:
        """Park agents ``n, n+1, ...`` that were in use."""
        for k in range(n, self.used):
            self.sim.set_agent_position(k, self._parked(k))
            self.sim.set_agent_velocity(k, (0.0, 0.0))
            self.sim.set_agent_pref_velocity(k, (0.0, 0.0))
            self.sim.set_agent_max_speed(k, 0.0)
        self.used = n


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
        self._carrot = PathCarrot(path.waypoints, p.lookahead, p.slow_radius, p.shortcut)
        self._rng: np.random.Generator | None = None
        self._sim = rvo_simulator(grid, p.time_step)
        self._pool = AgentPool(self._sim, p)
        self._pref = np.zeros(2)

    @property
    def progress(self) -> int:
        """Index of the path segment the carrot is tracked on."""
        return self._carrot.progress

    @property
    def margin(self) -> float:
        """[m] added to every radius in the private simulator: ``radius_margin``."""
        return self.params.radius_margin

    @property
    def neighbour_radius(self) -> float:
        """RVO2's ``neighbor_dist`` [m]: ORCA ignores agents beyond it."""
        return self.params.neighbor_dist

    def arrived(self, me: AgentState) -> bool:
        """``|goal - p| <= goal_tolerance``."""
        return me.distance_to_goal <= self.params.goal_tolerance

    def carrot(self, me: AgentState) -> FloatArray:
        """The point (2,) [m] the preferred velocity aims at (:class:`PathCarrot`)."""
        return self._carrot.point(me.position, me.goal, me.radius, self._sim.query_visibility)

    def preferred_velocity(self, me: AgentState) -> FloatArray:
        """Toward the carrot at ``min(v_max, sqrt(2 goal_accel d_goal))`` plus the nudge."""
        p = self.params
        if p.nudge > 0 and self._rng is None:
            self._rng = np.random.default_rng([int(p.seed), zlib.crc32(me.id.encode())])
        return preferred_velocity(
            me.position, self.carrot(me), me.distance_to_goal, me.max_speed, p, self._rng
        )

    def _load_sim(self, me: AgentState, peers: Neighbours) -> None:
        """The private simulator holds ``me`` (agent 0, preferred velocity set) and its
        neighbours as received (radii + ``radius_margin``; preferred velocity = velocity); the
        pool's other agents are parked far apart (:class:`AgentPool`)."""
        p = self.params
        margin = self.margin
        near = select_neighbours(me, peers, p.neighbor_dist, extrapolate=False)
        pool = self._pool
        pool.ensure(1 + len(near))
        self._pref = self.preferred_velocity(me)
        pool.put(0, me.position, me.velocity, me.radius + margin, me.max_speed, self._pref)
        for k in range(len(near)):
            vel = near.velocities[k]
            pool.put(k + 1, near.positions[k], vel, float(near.radii[k]) + margin,
                     max(float(np.hypot(vel[0], vel[1])), 1e-3), vel)  # fmt: skip
        pool.park_from(1 + len(near))

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        """Velocity command (2,) [m/s, world frame]: agent 0's velocity after one RVO2 step."""
        if self.arrived(me):
            return np.zeros(2)
        self._load_sim(me, peers)
        sim = self._sim
        sim.do_step()
        v = sim.get_agent_velocity(0)
        out = np.array([v.x, v.y], dtype=np.float64)
        if not np.all(np.isfinite(out)):
            return np.zeros(2)
        return out
