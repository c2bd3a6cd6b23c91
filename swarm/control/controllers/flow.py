"""``"flow"``: the flow field alone, the paper's baseline.

Common to every controller derived from it (documented in ``docs/method.md``):

* Speed: ``max_speed * min(1, |goal - p| / slow_radius)`` -- full speed (as the paper) far from
  the goal, proportional to the distance within ``slow_radius`` so the agent stops at the goal.
* Terminal rule: within ``slow_radius`` of the goal the path term of the flow is replaced by
  ``k2 * (goal - p)/|goal - p|`` (the literal eq. (1) pushes *past* the last waypoint).
* Arrival: ``|goal - p| <= goal_tolerance``; an arrived agent commands zero velocity.

It does not import the planner (any object with ``.waypoints`` will do as a path).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from swarm.control.dipole_field import combine
from swarm.control.kernels import flow_at, obstacle_repulsion_at
from swarm.control.params import FlowParams
from swarm.control.state import AgentState, FloatArray, Neighbours, PathLike
from swarm.control.static_field import FlowField, ObstacleField
from swarm.core.grid import OccupancyGrid

__all__ = ["FlowController"]


class FlowController:
    """``"flow"``: the flow field alone (eq. 1 + static obstacle repulsion), no dipole term.

    Direction: ``unit(F_a(p) + F_r(p))`` with ``F_a`` eq. (1) (or the terminal goal pull within
    ``slow_radius``) and ``F_r`` the obstacle repulsion; speed as in the module docstring.
    """

    name: str = "flow"
    params_type: ClassVar[type[FlowParams]] = FlowParams

    def __init__(
        self, path: PathLike, grid: OccupancyGrid, params: FlowParams | None = None
    ) -> None:
        self.params: FlowParams = params if params is not None else self.params_type()
        if not isinstance(self.params, self.params_type):
            raise TypeError(f"{self.name} needs {self.params_type.__name__}, got {type(params)}")
        p = self.params
        self.path = path
        self.grid = grid
        self.flow = FlowField(np.asarray(path.waypoints, dtype=np.float64), p.k1, p.k2)
        self.obstacles = ObstacleField(
            grid, p.obstacle_influence, p.obstacle_gain, min_distance=p.obstacle_min_distance
        )
        self.progress = 0  # index of the current segment (used when progress is tracked)
        # per-map arrays for the compiled kernels (built once per controller)
        self._stack = self.obstacles.stack
        self._origin = (float(grid.origin[0]), float(grid.origin[1]))
        self._res = float(grid.resolution)
        # A subclass that overrides the public path_field / flow_vector (and not their float
        # forms) keeps being called where the controllers use the float forms.
        self._own_path = _overrides(type(self), "path_field", "_path_xy")
        self._own_flow = _overrides(type(self), "flow_vector", "_flow_xy")

    @property
    def neighbour_radius(self) -> float:
        """0: the flow field does not react to other agents."""
        return 0.0

    # -- pieces every controller shares
    def arrived(self, me: AgentState) -> bool:
        """``|goal - p| <= goal_tolerance``."""
        return me.distance_to_goal <= self.params.goal_tolerance

    def speed(self, me: AgentState) -> float:
        """Commanded speed [m/s]: ``max_speed * min(1, |goal - p| / slow_radius)``."""
        return me.max_speed * min(1.0, me.distance_to_goal / self.params.slow_radius)

    def path_field(self, me: AgentState) -> FloatArray:
        """The attractive path term (2,) [m]: eq. (1), or ``k2 * unit(goal - p)`` within
        ``slow_radius`` of the goal (terminal rule)."""
        return np.array(self._path_xy(me))

    def _path_xy(self, me: AgentState) -> tuple[float, float]:
        """:meth:`path_field` as two floats (a tick's arithmetic on plain floats: on the
        agent's cold caches each numpy call on a 2-vector costs it tens of us,
        ``docs/runtime.md``)."""
        px, py = float(me.position[0]), float(me.position[1])
        dx, dy = float(me.goal[0]) - px, float(me.goal[1]) - py
        dist = math.sqrt(dx * dx + dy * dy)
        if dist < self.params.slow_radius:
            k2, d = self.params.k2, max(dist, 1e-12)
            return k2 * dx / d, k2 * dy / d
        lo, hi = self._segment_window(me)
        f = self.flow
        fx, fy, k = flow_at(
            f.starts, f.directions, f.lengths, f.k1, f.k2, f.clamp_to_segment, px, py, lo, hi
        )
        self._on_segment(k)
        return fx, fy

    def _segment_window(self, me: AgentState) -> tuple[int, int]:
        """The segments ``lo <= i < hi`` eq. (1) may use; all of them in the literal form."""
        return 0, self.flow.n_segments

    def _on_segment(self, k: int) -> None:
        """Called with the segment eq. (1) used (progress tracking)."""

    def flow_vector(self, me: AgentState) -> FloatArray:
        """``F_flow = F_a + F_r`` (2,) [m] at the agent's position (:class:`FlowField` and
        :class:`ObstacleField`, evaluated by their compiled one-point kernels)."""
        return np.array(self._flow_xy(me))

    def _flow_xy(self, me: AgentState) -> tuple[float, float]:
        """:meth:`flow_vector` as two floats."""
        if self._own_flow:
            v = self.flow_vector(me)
            return float(v[0]), float(v[1])
        p = self.params
        ox, oy = self._origin
        rx, ry = obstacle_repulsion_at(
            self._stack,
            ox,
            oy,
            self._res,
            float(me.position[0]),
            float(me.position[1]),
            p.obstacle_gain,
            p.obstacle_influence,
            p.obstacle_min_distance,
        )
        if self._own_path:
            f = self.path_field(me)
            fx, fy = float(f[0]), float(f[1])
        else:
            fx, fy = self._path_xy(me)
        return fx + rx, fy + ry

    def direction(self, me: AgentState, peers: Neighbours) -> FloatArray:
        """Unit direction (2,) of motion (zero when undefined)."""
        return combine(self.flow_vector(me), np.zeros(2), 1.0, 0.0)

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        """Velocity command (2,) [m/s, world frame]; zero once arrived."""
        if self.arrived(me):
            return np.zeros(2)
        out: FloatArray = self.speed(me) * self.direction(me, peers)
        return out


def _overrides(cls: type, public: str, private: str) -> bool:
    """Whether ``cls`` defines ``public`` in a class more derived than the one defining its
    float form ``private`` (a subclass written against the public method alone)."""
    mro = cls.__mro__

    def depth(name: str) -> int:
        return next(i for i, k in enumerate(mro) if name in vars(k))

    return depth(public) < depth(private)
