"""Controllers: from one snapshot of an agent and its neighbours to a velocity command.

Every controller turns ``(me, peers, t)`` into a velocity command (2,) [m/s, world frame]:

* ``"flow"`` -- :class:`FlowController`: eq. (1) plus the static obstacle repulsion, no dipole
  term (the paper's baseline).
* ``"dipole-flow-paper"`` -- :class:`PaperDipoleFlowController`: eqs. (1)-(3) as the paper
  writes them (no near-field bound, moments from the measured velocities).
* ``"dipole-flow"`` (the default of CONTRACT.md) -- :class:`DipoleFlowController`: the literal
  method plus the minimal safety needed for finite commands; each dependable extension is a
  switchable flag of :class:`DipoleFlowParams`.

Common to all of them (documented in ``docs/method.md``):

* Speed: ``max_speed * min(1, |goal - p| / slow_radius)`` -- full speed (as the paper) far from
  the goal, proportional to the distance within ``slow_radius`` so the agent stops at the goal.
* Terminal rule: within ``slow_radius`` of the goal the path term of the flow is replaced by
  ``k2 * (goal - p)/|goal - p|`` (the literal eq. (1) pushes *past* the last waypoint).
* Arrival: ``|goal - p| <= goal_tolerance``; an arrived agent commands zero velocity.

The module is pure numpy and does not import the planner (any object with ``.waypoints`` will
do as a path).
"""

from __future__ import annotations

import difflib
import importlib
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, ClassVar, Protocol, TypeVar

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from swarm.control.fields import (
    FlowField,
    ObstacleField,
    combine,
    dipole_force,
    dipole_pair_forces,
    flow_at,
    gap_repulsion,
    obstacle_repulsion_at,
    pair_force_sum,
    pass_right,
    without_attraction,
)
from swarm.control.safety import (
    filter_velocity,
    filter_velocity_kernel,
    obstacle_constraints,
    obstacle_constraints_kernel,
)
from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid

__all__ = [
    "CONTROLLERS",
    "AgentState",
    "Controller",
    "DipoleFlowController",
    "DipoleFlowParams",
    "DipoleParams",
    "FlowController",
    "FlowParams",
    "Neighbours",
    "PaperDipoleFlowController",
    "PathLike",
    "available_controllers",
    "commands",
    "make_controller",
    "params_from_mapping",
    "register_controller",
]

FloatArray = NDArray[np.float64]


def _vec2(value: ArrayLike, what: str) -> FloatArray:
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.shape != (2,):
        raise ValueError(f"{what} must be a 2-vector, got shape {np.shape(value)}")
    arr.setflags(write=False)
    return arr


# ----------------------------------------------------------------- state types
@dataclass(frozen=True, eq=False)
class AgentState:
    """What an agent knows about itself at one instant.

    Attributes:
        id: the agent's id.
        position: (2,) [m, world frame].
        velocity: (2,) measured velocity [m/s, world frame].
        radius: disc radius [m].
        max_speed: largest speed it may command [m/s].
        goal: (2,) goal position [m, world frame].
    """

    id: str
    position: FloatArray
    velocity: FloatArray
    radius: float
    max_speed: float
    goal: FloatArray

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec2(self.position, "position"))
        object.__setattr__(self, "velocity", _vec2(self.velocity, "velocity"))
        object.__setattr__(self, "goal", _vec2(self.goal, "goal"))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "max_speed", float(self.max_speed))

    @property
    def distance_to_goal(self) -> float:
        """``|goal - position|`` [m]."""
        return math.hypot(
            float(self.goal[0] - self.position[0]), float(self.goal[1] - self.position[1])
        )


@dataclass(frozen=True, eq=False)
class Neighbours:
    """The latest known state of the other agents (K of them, K may be 0).

    Attributes:
        ids: their ids.
        positions: (K, 2) [m, world frame].
        velocities: (K, 2) [m/s, world frame].
        radii: (K,) [m].
        ages: (K,) how old each peer's data is [s] (0 = measured now).
    """

    ids: tuple[str, ...]
    positions: FloatArray
    velocities: FloatArray
    radii: FloatArray
    ages: FloatArray

    def __post_init__(self) -> None:
        k = len(self.ids)
        object.__setattr__(self, "ids", tuple(self.ids))
        for name, shape in (
            ("positions", (k, 2)),
            ("velocities", (k, 2)),
            ("radii", (k,)),
            ("ages", (k,)),
        ):
            arr = np.array(getattr(self, name), dtype=np.float64).reshape(shape)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return len(self.ids)

    @classmethod
    def empty(cls) -> Neighbours:
        """No neighbours."""
        return cls((), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0))

    def select(self, keep: NDArray[np.bool_]) -> Neighbours:
        """The neighbours where ``keep`` (K,) is true."""
        idx = np.flatnonzero(keep)
        return Neighbours(
            tuple(self.ids[i] for i in idx),
            self.positions[idx],
            self.velocities[idx],
            self.radii[idx],
            self.ages[idx],
        )


class PathLike(Protocol):
    """Anything with ``.waypoints`` (K, 2) [m, world frame], e.g. ``swarm.planning.thetastar.Path``."""

    @property
    def waypoints(self) -> NDArray[np.float64]: ...


class Controller(Protocol):
    """Turns one snapshot into a velocity command. One instance per agent (it may keep state,
    e.g. progress along its path)."""

    name: str

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        """Velocity command (2,) [m/s, world frame] at simulated time ``t`` [s]."""
        ...

    def arrived(self, me: AgentState) -> bool:
        """Whether ``me`` is within the goal tolerance of its goal."""
        ...


# ------------------------------------------------------------------ parameters
def _positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value > 0):
            raise InputError(
                f"must be a positive number, got {value!r}", field=f"controller.{name}"
            )


def _non_negative(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value >= 0):
            raise InputError(f"must be a number >= 0, got {value!r}", field=f"controller.{name}")


@dataclass(frozen=True)
class FlowParams:
    """Parameters of the flow field controller (eq. 1 + obstacle repulsion).

    Attributes:
        k1: decay rate of eq. (1) [1/m]; the path term dominates within ~1/k1 of the path.
        k2: along-path magnitude of eq. (1) [m].
        obstacle_influence: distance [m] beyond which static obstacles do not repel.
        obstacle_gain: Khatib gain [m^3] of the obstacle repulsion.
        obstacle_min_distance: floor [m] on the obstacle distance (bounds the repulsion).
        goal_tolerance: arrival radius [m].
        slow_radius: within this distance [m] of the goal the speed is proportional to the
            distance and the flow seeks the goal directly.
    """

    k1: float = 1.5
    k2: float = 1.0
    obstacle_influence: float = 1.0
    obstacle_gain: float = 0.02
    obstacle_min_distance: float = 0.1
    goal_tolerance: float = 0.1
    slow_radius: float = 1.0

    def __post_init__(self) -> None:
        _positive(
            self,
            "k1",
            "k2",
            "obstacle_influence",
            "obstacle_min_distance",
            "goal_tolerance",
            "slow_radius",
        )
        _non_negative(self, "obstacle_gain")
        if self.obstacle_min_distance >= self.obstacle_influence:
            raise InputError(
                f"must be smaller than obstacle_influence={self.obstacle_influence}, "
                f"got {self.obstacle_min_distance}",
                field="controller.obstacle_min_distance",
            )


@dataclass(frozen=True)
class DipoleParams(FlowParams):
    """Parameters of the literal dipole flow field (eqs. 1-3); also those of :class:`FlowParams`.

    Attributes:
        alpha: weight of the unit flow direction in eq. (3) [-].
        beta: weight of the summed dipole force in eq. (3) [-].
        rho: dipole strength [m^2] (eq. 2); with |m| = 1 m the head-on repulsion
            ``6 rho/d^4`` equals ``alpha`` at ``d = (6 rho beta/alpha)^(1/4)`` = 1.86 m by default.
        moment_scale: ``m = moment_scale * v`` [s], so the moment is in metres.
        neighbour_radius: peers farther than this (centre to centre) [m] are ignored.
    """

    alpha: float = 1.0
    beta: float = 1.0
    rho: float = 2.0
    moment_scale: float = 1.0
    neighbour_radius: float = 4.0

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive(self, "moment_scale", "neighbour_radius")
        _non_negative(self, "alpha", "beta", "rho")


@dataclass(frozen=True)
class DipoleFlowParams(DipoleParams):
    """Parameters of ``"dipole-flow"``: the literal method plus switchable extensions.

    Every extension is a flag (``docs/method.md`` gives the math, the reason and its measured
    effect); the numbers below them are their parameters.

    Attributes:
        rho: dipole strength [m^2] (eq. 2), 0.5 instead of the literal controller's 2.0: the
            head-on repulsion at 1 m/s equals ``alpha`` at ``(6 rho)^(1/4)`` = 1.32 m instead of
            1.86 m (tuned on the suite for makespan; the gap repulsion and the safety filter,
            not an early swerve, keep the robots apart; ``docs/method.md``).
        bounded_near_field: floor the pair distance of eq. (2) at the sum of the two radii, so
            the force cannot exceed its value at touching.
        track_progress: the nearest segment of eq. (1) is searched only among the current
            segment and the next one, and the index never decreases.
        clamp_to_segment: eq. (1)'s return term points to the nearest point *of the
            segment* instead of the foot on its infinite line (an agent pushed back past the
            start of its current segment is pulled to it, not parked beside its extension).
        extrapolate_peers: peers' positions are moved forward by ``velocity * age``.
        no_attraction: the radial part of each pair force that pulls toward the peer is
            dropped (followers in line and antiparallel neighbours no longer attract).
        see_stationary: add :func:`~swarm.control.fields.gap_repulsion`, a short-range repulsion on
            the surface gap that sees parked and dead robots.
        gap_gain: its gain [m^3].
        gap_influence: its range [m of surface gap].
        pass_on_right: add :func:`~swarm.control.fields.pass_right`, turning the repulsion of peers
            ahead toward the agent's right (breaks the symmetric head-on deadlock).
        pass_gain: its gain [-] (1 = turned by up to 45 degrees).
        speed_from_field: speed ``v_max * min(1, |F|)`` instead of ``v_max`` (eq. (3) before
            normalisation): an agent whose flow is cancelled by repulsion slows down instead of
            darting along a direction that flips every tick.
        goal_braking: the speed within reach of the goal is ``sqrt(2 goal_accel d)`` (stops in
            time with a constant deceleration) instead of ``v_max d / slow_radius``.
        goal_accel: that deceleration [m/s^2].
        fade_near_goal: within ``slow_radius`` of the goal the peer terms are scaled by
            ``d / slow_radius``: the goal wins over the repulsion of robots parked next to it
            (the safety filter still keeps the gap).
        safety_filter: the closing-speed filter of :mod:`swarm.control.safety` on the command.
        brake_accel: deceleration [m/s^2] the filter's closing-speed bounds assume (below the
            actuator's bound, so a change of direction keeps some acceleration to spare).
        max_accel: the actuator's acceleration bound [m/s^2] (the world's); the command is
            kept within ``0.9 max_accel T`` of the current velocity.
        safety_margin: gap [m] kept to other robots.
        obstacle_margin: gap [m] kept to static obstacles.
        control_period: smallest command period [s] the filter assumes (the measured interval
            between commands is used when longer); a peer's data age is added per peer.
        deadlock_recovery: after ``stuck_time`` s without ``stuck_progress`` m of progress along
            the path, side-step to the right for ``recovery_time`` s.
        stuck_time: [s].
        stuck_progress: [m].
        recovery_time: [s].
    """

    rho: float = 0.5
    bounded_near_field: bool = True
    track_progress: bool = True
    clamp_to_segment: bool = True
    extrapolate_peers: bool = True
    no_attraction: bool = True
    see_stationary: bool = True
    gap_gain: float = 0.01
    gap_influence: float = 0.8
    pass_on_right: bool = True
    pass_gain: float = 1.0
    speed_from_field: bool = True
    goal_braking: bool = True
    goal_accel: float = 1.5
    fade_near_goal: bool = True
    safety_filter: bool = True
    brake_accel: float = 2.5
    max_accel: float = 3.0
    safety_margin: float = 0.04
    obstacle_margin: float = 0.03
    control_period: float = 0.05
    deadlock_recovery: bool = True
    stuck_time: float = 3.0
    stuck_progress: float = 0.3
    recovery_time: float = 2.0

    def __post_init__(self) -> None:
        super().__post_init__()
        _positive(
            self,
            "gap_influence",
            "goal_accel",
            "brake_accel",
            "max_accel",
            "control_period",
            "stuck_time",
            "stuck_progress",
            "recovery_time",
        )
        _non_negative(self, "gap_gain", "pass_gain", "safety_margin", "obstacle_margin")


P = TypeVar("P", bound=FlowParams)


def params_from_mapping(
    name: str, mapping: Mapping[str, Any] | None, *, source: str | None = None
) -> FlowParams:
    """The parameters of controller ``name`` from a mapping (the scenario's ``[controller]``
    table or ``--controller`` options); missing keys keep their defaults.

    A key ``name`` equal to the controller name is ignored. Unknown keys, wrong types and
    out-of-range values raise :class:`~swarm.core.errors.InputError` naming the field (and the
    closest known key); ``source`` is the file to name in the message.
    """
    cls = _controller_class(name)
    params_type: type[FlowParams] = cls.params_type
    known = {f.name: f for f in fields(params_type)}
    values: dict[str, Any] = {}
    for key, value in (mapping or {}).items():
        if key == "name" and value == name:
            continue
        if key not in known:
            close = difflib.get_close_matches(key, list(known), n=1)
            fix = f"did you mean {close[0]!r}?" if close else f"known: {', '.join(sorted(known))}"
            raise InputError(
                f"unknown parameter {key!r} for controller {name!r}",
                file=source,
                field=f"controller.{key}",
                fix=fix,
            )
        default = known[key].default
        if isinstance(default, bool):
            if not isinstance(value, bool):
                raise InputError(
                    f"must be true or false, got {value!r}", file=source, field=f"controller.{key}"
                )
        elif isinstance(value, bool) or not isinstance(value, int | float):
            raise InputError(
                f"must be a number, got {value!r}", file=source, field=f"controller.{key}"
            )
        else:
            value = float(value)
        values[key] = value
    try:
        return params_type(**values)
    except InputError as exc:
        if source is None:
            raise
        raise InputError(str(exc), file=source) from exc


# ------------------------------------------------------------------ controllers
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
        self._stack = np.ascontiguousarray(self.obstacles._stack)
        self._origin = (float(grid.origin[0]), float(grid.origin[1]))
        self._res = float(grid.resolution)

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
        to_goal = me.goal - me.position
        dist = float(np.linalg.norm(to_goal))
        if dist < self.params.slow_radius:
            out: FloatArray = self.params.k2 * to_goal / max(dist, 1e-12)
            return out
        lo, hi = self._segment_window(me)
        f = self.flow
        px, py = float(me.position[0]), float(me.position[1])
        fx, fy, k = flow_at(
            f.starts, f.directions, f.lengths, f.k1, f.k2, f.clamp_to_segment, px, py, lo, hi
        )
        self._on_segment(k)
        return np.array([fx, fy])

    def _segment_window(self, me: AgentState) -> tuple[int, int]:
        """The segments ``lo <= i < hi`` eq. (1) may use; all of them in the literal form."""
        return 0, self.flow.n_segments

    def _on_segment(self, k: int) -> None:
        """Called with the segment eq. (1) used (progress tracking)."""

    def flow_vector(self, me: AgentState) -> FloatArray:
        """``F_flow = F_a + F_r`` (2,) [m] at the agent's position (:class:`FlowField` and
        :class:`ObstacleField`, evaluated by their compiled one-point kernels)."""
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
        out: FloatArray = self.path_field(me) + np.array([rx, ry])
        return out

    def direction(self, me: AgentState, peers: Neighbours) -> FloatArray:
        """Unit direction (2,) of motion (zero when undefined)."""
        return combine(self.flow_vector(me), np.zeros(2), 1.0, 0.0)

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        """Velocity command (2,) [m/s, world frame]; zero once arrived."""
        if self.arrived(me):
            return np.zeros(2)
        out: FloatArray = self.speed(me) * self.direction(me, peers)
        return out


class PaperDipoleFlowController(FlowController):
    """``"dipole-flow-paper"``: eqs. (1)-(3) literally.

    ``m = moment_scale * v`` from the *measured* velocities, eq. (2) summed over the peers
    within ``neighbour_radius`` without any near-field bound, eq. (3) for the direction. Known
    defects (see ``docs/method.md``): a stationary robot has zero moment (neither feels nor
    exerts a force); in-line followers attract; an exactly symmetric head-on encounter gets no
    sideways force; the force grows as ``1/d^4`` at contact.
    """

    name: str = "dipole-flow-paper"
    params_type: ClassVar[type[FlowParams]] = DipoleParams
    params: DipoleParams

    def _peers(self, me: AgentState, peers: Neighbours) -> Neighbours:
        """The peers that act on ``me``: other ids within ``neighbour_radius``."""
        if len(peers) == 0:
            return peers
        dist = np.linalg.norm(peers.positions - me.position, axis=1)
        ids = np.array(peers.ids, dtype=object)
        return peers.select((dist <= self.params.neighbour_radius) & (ids != me.id))

    def _near_field(self, me: AgentState, peers: Neighbours) -> FloatArray | None:
        """Per-peer floor [m] on the pair distance of eq. (2); ``None`` = literal."""
        return None

    def dipole_vector(self, me: AgentState, peers: Neighbours) -> FloatArray:
        """``sum_j F_dipole(j -> me)`` (2,) [-], eq. (2)."""
        near = self._peers(me, peers)
        if len(near) == 0:
            return np.zeros(2)
        c = self.params.moment_scale
        return dipole_force(
            me.position,
            c * me.velocity,
            near.positions,
            c * near.velocities,
            self.params.rho,
            d_min=self._near_field(me, near),
        )

    def direction(self, me: AgentState, peers: Neighbours) -> FloatArray:
        """Eq. (3): ``unit(alpha unit(F_flow) + beta sum F_dipole)``."""
        p = self.params
        return combine(self.flow_vector(me), self.dipole_vector(me, peers), p.alpha, p.beta)


class DipoleFlowController(PaperDipoleFlowController):
    """``"dipole-flow"``: the dependable dipole flow field (the default).

    The literal method (moments ``m = c v``, eqs. (1)-(3)) plus switchable extensions, each a
    flag of :class:`DipoleFlowParams` (all on by default), applied in this order:

    1. peers: non-finite data dropped (always), positions extrapolated by their age;
    2. path term with progress tracking, plus the obstacle repulsion (``F_flow``);
    3. per peer: eq. (2) with a bounded near field, its attraction removed, plus the gap
       repulsion, plus the pass-on-the-right term; faded near the goal; summed (``F_dip``);
    4. deadlock recovery: a side-step to the right is added to the unit flow while active;
    5. ``F = alpha unit(F_flow) + beta F_dip``; velocity ``speed * F / max(|F|, 1)``;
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
        self._cum = np.concatenate([[0.0], np.cumsum(f.lengths)])  # arc length at a_i [m]
        self._occupied = np.ascontiguousarray(grid.occupied, dtype=np.bool_)
        self._last_t: float | None = None
        self._best_progress = -math.inf
        self._best_at = 0.0
        self._recover_until = -math.inf

    # -- 1. peers
    def _peers(self, me: AgentState, peers: Neighbours) -> Neighbours:
        if len(peers) == 0:
            return peers
        ok = (
            np.all(np.isfinite(peers.positions), axis=1)
            & np.all(np.isfinite(peers.velocities), axis=1)
            & np.isfinite(peers.radii)
        )
        if self.params.extrapolate_peers:
            ages = np.where(np.isfinite(peers.ages), np.maximum(peers.ages, 0.0), 0.0)
            peers = Neighbours(
                peers.ids,
                peers.positions + peers.velocities * ages[:, None],
                peers.velocities,
                peers.radii,
                peers.ages,
            )
        return super()._peers(me, peers.select(ok))

    def _near_field(self, me: AgentState, peers: Neighbours) -> FloatArray | None:
        if not self.params.bounded_near_field:
            return None
        out: FloatArray = np.maximum(me.radius + peers.radii, 1e-3)
        return out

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
        f = self.flow
        i = min(self.progress, f.n_segments - 1)
        t = float(np.dot(me.position - f.starts[i], f.directions[i]))
        return float(self._cum[i] + min(max(t, 0.0), f.lengths[i]))

    # -- 3. peers' field
    def _pair_forces(self, me: AgentState, near: Neighbours, heading: FloatArray) -> FloatArray:
        """Every extended pair force (K, 2) acting on ``me``."""
        p = self.params
        c = p.moment_scale
        f = dipole_pair_forces(
            me.position,
            c * me.velocity,
            near.positions,
            c * near.velocities,
            p.rho,
            d_min=self._near_field(me, near),
        )
        if p.no_attraction:
            f = without_attraction(f, me.position, near.positions)
        if p.see_stationary:
            f = f + gap_repulsion(
                me.position,
                me.radius,
                near.positions,
                near.radii,
                p.gap_gain,
                p.gap_influence,
                min_gap=0.02,
            )
        if p.pass_on_right:
            side = self._passing_side(me, near, heading)
            f = f + pass_right(f, me.position, near.positions, heading, p.pass_gain, side)
        return f

    def _passing_side(self, me: AgentState, near: Neighbours, heading: FloatArray) -> FloatArray:
        """+1 (right) per peer, or -1 (left) for a stationary peer (speed below 0.05 m/s)
        whose right side has no room for ``me`` and whose left side has more: a parked robot
        does not take part in the rule, so the free space decides."""
        side = np.ones(len(near))
        slow = np.hypot(near.velocities[:, 0], near.velocities[:, 1]) < 0.05
        if not slow.any():
            return side
        right = np.array([heading[1], -heading[0]])
        reach = (near.radii[slow] + me.radius + self.params.safety_margin)[:, None]
        pts = np.vstack(
            [near.positions[slow] + reach * right, near.positions[slow] - reach * right]
        )
        room = self.obstacles.distance(pts) - me.radius
        n = int(slow.sum())
        r_room, l_room = room[:n], room[n:]
        side[slow] = np.where((r_room < self.params.obstacle_margin) & (l_room > r_room), -1.0, 1.0)
        return side

    def dipole_vector(self, me: AgentState, peers: Neighbours) -> FloatArray:
        """``sum_j`` of the extended pair forces (2,) [-] on ``me``."""
        near = self._peers(me, peers)
        if len(near) == 0:
            return np.zeros(2)
        return self._dipole_sum(me, near, _unit(self.flow_vector(me)))

    def _dipole_sum(self, me: AgentState, near: Neighbours, heading: FloatArray) -> FloatArray:
        """``sum_j`` of :meth:`_pair_forces` (the compiled :func:`~swarm.control.fields.pair_force_sum`),
        faded near the goal."""
        return self._dipole_sum_arrays(
            me, np.array(near.positions), np.array(near.velocities), np.array(near.radii), heading
        )

    def _dipole_sum_arrays(
        self,
        me: AgentState,
        pos: FloatArray,
        vel: FloatArray,
        radii: FloatArray,
        heading: FloatArray,
    ) -> FloatArray:
        p = self.params
        c = p.moment_scale
        ox, oy = self._origin
        out: FloatArray = pair_force_sum(
            float(me.position[0]),
            float(me.position[1]),
            c * float(me.velocity[0]),
            c * float(me.velocity[1]),
            me.radius,
            pos,
            c * vel,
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
            float(heading[0]),
            float(heading[1]),
            self._stack,
            ox,
            oy,
            self._res,
            p.safety_margin,
            p.obstacle_margin,
        )
        if p.fade_near_goal:
            out = out * min(1.0, me.distance_to_goal / p.slow_radius)
        return out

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
        """Velocity command (2,) [m/s, world frame]; zero once arrived."""
        if self.arrived(me):
            return np.zeros(2)
        p = self.params
        period = self._period(t)
        pos, vel, radii, ages = self._near_arrays(me, peers)
        flow = self.flow_vector(me)
        heading = _unit(flow)
        f_dip = self._dipole_sum_arrays(me, pos, vel, radii, heading) if len(pos) else np.zeros(2)
        unit_flow = heading
        if self._recovering(me, t):
            unit_flow = _unit(heading + np.array([heading[1], -heading[0]]))
        total = p.alpha * unit_flow + p.beta * f_dip
        norm = float(np.hypot(total[0], total[1]))
        if norm < 1e-12:
            v = np.zeros(2)
        elif p.speed_from_field:
            v = self.speed(me) * total / max(norm, 1.0)
        else:
            v = self.speed(me) * total / norm
        if p.safety_filter:
            v = self._filter_arrays(me, pos, radii, ages, v, period)
        if not np.all(np.isfinite(v)):
            return np.zeros(2)
        out: FloatArray = v
        return out

    def _near_arrays(
        self, me: AgentState, peers: Neighbours
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
        """:meth:`_peers` as fresh arrays (positions, velocities, radii, ages; ages >= 0)."""
        if len(peers) == 0:
            return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0)
        own = np.array([i == me.id for i in peers.ids], dtype=np.bool_)
        idx, pos = _select_peers(
            peers.positions,
            peers.velocities,
            peers.radii,
            peers.ages,
            own,
            float(me.position[0]),
            float(me.position[1]),
            self.params.neighbour_radius,
            self.params.extrapolate_peers,
        )
        ages = peers.ages[idx]
        ages = np.where(np.isfinite(ages), np.maximum(ages, 0.0), 0.0)
        return pos, peers.velocities[idx], peers.radii[idx], ages

    # -- 6. safety
    def _filter_arrays(
        self,
        me: AgentState,
        pos: FloatArray,
        radii: FloatArray,
        ages: FloatArray,
        v: FloatArray,
        period: float,
    ) -> FloatArray:
        """The safety filter (the compiled :func:`~swarm.control.safety.filter_velocity_kernel` and
        :func:`~swarm.control.safety.obstacle_constraints_kernel`; the same as :meth:`_filter`)."""
        p = self.params
        ox, oy = self._origin
        px, py = float(me.position[0]), float(me.position[1])
        dist, normals = obstacle_constraints_kernel(
            self._occupied, ox, oy, self._res, px, py, me.radius + 0.8, 8
        )
        vx, vy = filter_velocity_kernel(
            float(v[0]),
            float(v[1]),
            px,
            py,
            me.radius,
            me.max_speed,
            pos,
            radii,
            period + ages,
            dist - me.radius,
            normals,
            period,
            p.brake_accel,
            p.safety_margin,
            p.obstacle_margin,
            3.0,
            float(me.velocity[0]),
            float(me.velocity[1]),
            0.9 * p.max_accel * period,
        )
        return np.array([vx, vy])

    def _filter(self, me: AgentState, near: Neighbours, v: FloatArray, period: float) -> FloatArray:
        """The safety filter with the numpy functions of :mod:`swarm.control.safety` (the reference of
        :meth:`_filter_arrays`)."""
        p = self.params
        dist, normals = obstacle_constraints(self.grid, me.position, me.radius + 0.8)
        ages = np.where(np.isfinite(near.ages), np.maximum(near.ages, 0.0), 0.0)
        return filter_velocity(
            v,
            me.position,
            me.radius,
            me.max_speed,
            peer_positions=near.positions,
            peer_radii=near.radii,
            peer_periods=period + ages,
            obstacle_gaps=dist - me.radius,
            obstacle_normals=normals,
            obstacle_period=period,
            accel=p.brake_accel,
            margin=p.safety_margin,
            obstacle_margin=p.obstacle_margin,
            velocity=me.velocity,
            window=0.9 * p.max_accel * period,
        )


@njit(cache=True, nogil=True)
def _select_peers(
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
    """The peers :meth:`DipoleFlowController._peers` keeps (finite data, not ``own``, within
    ``radius`` [m] of ``(px, py)`` after extrapolation by ``velocity * age``): their indices
    and (extrapolated) positions (K', 2) [m]."""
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


def _unit(v: FloatArray) -> FloatArray:
    n = float(np.hypot(v[0], v[1]))
    out: FloatArray = v / n if n > 1e-12 else np.zeros(2)
    return out


# ------------------------------------------------------------------ registry
class ControllerClass(Protocol):
    """A controller class: its parameter type, and a constructor ``(path, grid, params)``."""

    params_type: type[FlowParams]

    def __call__(self, path: PathLike, grid: OccupancyGrid, params: Any = None) -> Controller: ...


CONTROLLERS: dict[str, ControllerClass] = {
    "flow": FlowController,
    "dipole-flow-paper": PaperDipoleFlowController,
    "dipole-flow": DipoleFlowController,
}


_LAZY: dict[str, str] = {"orca": "swarm.control.orca"}
"""Controllers living in their own modules, imported on first use (heavy optional deps)."""


def register_controller(name: str, cls: ControllerClass) -> None:
    """Add a controller class under ``name`` (e.g. a baseline living in its own module)."""
    CONTROLLERS[name] = cls


def available_controllers() -> tuple[str, ...]:
    """The registered controller names (and those imported on demand), sorted."""
    return tuple(sorted(set(CONTROLLERS) | set(_LAZY)))


def _controller_class(name: str) -> ControllerClass:
    cls = CONTROLLERS.get(name)
    if cls is None and name in _LAZY:
        importlib.import_module(_LAZY[name])
        cls = CONTROLLERS.get(name)
    if cls is None:
        close = difflib.get_close_matches(name, list(available_controllers()), n=1)
        fix = (
            f"did you mean {close[0]!r}?"
            if close
            else (f"available: {', '.join(available_controllers())}")
        )
        raise InputError(f"unknown controller {name!r}", field="controller", fix=fix)
    return cls


def make_controller(
    name: str,
    *,
    path: PathLike,
    grid: OccupancyGrid,
    params: Mapping[str, Any] | None = None,
    source: str | None = None,
) -> Controller:
    """A new controller ``name`` for one agent following ``path`` on ``grid``.

    ``params`` overrides defaults by key (validated by :func:`params_from_mapping`; ``source``
    names the file in errors). Unknown names raise :class:`~swarm.core.errors.InputError`.
    """
    cls = _controller_class(name)
    return cls(path, grid, params_from_mapping(name, params, source=source))


def commands(
    controllers: Sequence[Controller],
    states: Sequence[AgentState],
    t: float,
) -> FloatArray:
    """All commands (N, 2) [m/s] from one snapshot (the in-process two-phase step).

    Agent ``k`` sees every other agent as a neighbour with age 0; each controller applies its
    own neighbour radius. One loop over agents, none over pairs.
    """
    if len(controllers) != len(states):
        raise ValueError(f"{len(controllers)} controllers for {len(states)} states")
    n = len(states)
    out = np.zeros((n, 2))
    if n == 0:
        return out
    ids = tuple(s.id for s in states)
    pos = np.array([s.position for s in states])
    vel = np.array([s.velocity for s in states])
    radii = np.array([s.radius for s in states])
    ages = np.zeros(n)
    for k, (ctrl, me) in enumerate(zip(controllers, states, strict=True)):
        keep = np.arange(n) != k
        peers = Neighbours(
            tuple(i for j, i in enumerate(ids) if j != k),
            pos[keep],
            vel[keep],
            radii[keep],
            ages[keep],
        )
        out[k] = ctrl.command(me, peers, t)
    return out
