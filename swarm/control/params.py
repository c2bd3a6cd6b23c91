"""Controller parameters: frozen dataclasses, validated on construction.

Every field is a key of the scenario's ``[controller]`` table (see
:func:`swarm.control.registry.params_from_mapping`); out-of-range values raise
:class:`~swarm.core.errors.InputError` naming ``controller.<key>``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from swarm.core.errors import InputError

__all__ = [
    "DEFAULT_NEIGHBOUR_RADIUS",
    "DipoleFlowParams",
    "DipoleParams",
    "FlowParams",
    "OrcaAccelParams",
    "OrcaParams",
    "non_negative",
    "positive",
]

DEFAULT_NEIGHBOUR_RADIUS = 4.0
"""[m, centre to centre] the default ``neighbour_radius``: peers farther than this do not act on
an agent (``dipole-flow``: the head-on dipole force at 4 m is 0.6 % of the flow term, the gap
repulsion and the safety filter act within about 1 m). Here, not in
:mod:`swarm.control.neighbours`, so that reading it loads no numba."""


def positive(obj: object, *names: str) -> None:
    for name in names:
        value = getattr(obj, name)
        if not (math.isfinite(value) and value > 0):
            raise InputError(
                f"must be a positive number, got {value!r}", field=f"controller.{name}"
            )


def non_negative(obj: object, *names: str) -> None:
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
        positive(
            self,
            "k1",
            "k2",
            "obstacle_influence",
            "obstacle_min_distance",
            "goal_tolerance",
            "slow_radius",
        )
        non_negative(self, "obstacle_gain")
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
    neighbour_radius: float = DEFAULT_NEIGHBOUR_RADIUS

    def __post_init__(self) -> None:
        super().__post_init__()
        positive(self, "moment_scale", "neighbour_radius")
        non_negative(self, "alpha", "beta", "rho")


@dataclass(frozen=True)
class DipoleFlowParams(DipoleParams):
    """Parameters of ``"dipole-flow"``: the literal method plus switchable extensions.

    Every extension is a flag (``docs/method.md`` gives the math, the reason and its measured
    effect); the numbers below them are their parameters.

    Attributes:
        rho: dipole strength [m^2] (eq. 2), 0.2 instead of the literal controller's 2.0: the
            head-on repulsion at 1 m/s equals ``alpha`` at ``(6 rho beta / alpha)^(1/4)`` =
            0.96 m (with ``beta`` 0.7) instead of 1.86 m (tuned on the suite and the circles for
            makespan, issue 11; the gap repulsion, the right-hand rotation and the safety
            filter, not an early swerve, keep the robots apart; ``docs/method.md``).
        beta: weight of the summed peer field in eq. (3) [-]: 0.7 (1.0 before issue 11's
            fourth pass): with the anticipation clearing conflicts, a weaker swerve from every
            peer in reach makes random crossings shorter; the circles keep their rotation
            (0.4-0.55 lost it on circle8).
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
        see_stationary: add :func:`~swarm.control.dipole_field.gap_repulsion`, a short-range
            repulsion on the surface gap that sees parked and dead robots.
        gap_gain: its gain [m^3].
        gap_influence: its range [m of surface gap].
        pass_on_right: add :func:`~swarm.control.dipole_field.pass_right`, turning the repulsion
            of peers ahead toward the agent's right (breaks the symmetric head-on deadlock).
        pass_gain: its gain [-] (1 = turned by up to 45 degrees; 2 in issue 11, when the field
            still slowed the agent; 1 with ``steer_only`` and ``anticipate``, issue 11: the
            circles keep their rotation and random crossings take shorter paths).
        speed_from_field: speed ``v_max * min(1, |F|)`` instead of ``v_max`` (eq. (3) before
            normalisation): an agent whose flow is cancelled by repulsion slows down instead of
            darting along a direction that flips every tick.
        goal_braking: the speed within reach of the goal is ``sqrt(2 goal_accel d)`` (stops in
            time with a constant deceleration) instead of ``v_max d / slow_radius``.
        goal_accel: that deceleration [m/s^2] (2.5, the filter's ``brake_accel``; 1.5 before
            issue 11's fourth pass: a robot came to its goal slower than it had to).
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
        stopping_certificate: bound every closing speed so that one manoeuvre, the emergency
            stop along the velocity, keeps every gap at once (``b_S`` of
            :mod:`swarm.control.safety`) instead of each line of centres on its own.
        shortcut: the path term aims at the farthest waypoint ahead the agent sees (a straight
            segment free on the map inflated by its radius; the goal first). It cuts the
            corners of a path that is not taut (an L-shaped path in the open); off.
        aim_at_corner: with ``track_progress``, the path term aims at the end of the current
            segment (the next corner, the goal on the last segment) whenever the agent sees it
            on the map inflated by its radius, instead of eq. (1)'s return to the segment: an
            agent pushed aside by a peer drives on from where it is instead of back to the line
            it left (issue 11: open crossings and circles; ``docs/method.md``).
        wall_age: the obstacle bounds hold the command for the control period plus the age of
            what the agent knows about itself (``AgentState.age``; 0 in lockstep), as the peer
            bounds do with the peers' ages.
        conflict_gate: a peer's moment in eq. (2) (and so its dipole force and the right-hand
            rotation of it) is weighted by how close driving on would bring the two: the agent
            at ``speed * heading``, the peer at its velocity, closest approach within
            ``conflict_horizon``; weight 1 when the surface gap there is below
            ``conflict_clearance``, 0 beyond twice that, 1 whenever the gap now is below
            ``conflict_near`` (:func:`~swarm.control.dipole_field.conflict_weights`).
            Peers that would pass clear no longer push the agent off its line or slow it; the
            gap repulsion and the safety filter are not weighted (issue 11).
        conflict_horizon: [s].
        conflict_clearance: [m of surface gap].
        conflict_near: [m of surface gap].
        steer_only: the part of the peers' summed force (``F_dip``) that opposes the heading is
            dropped: the peers' field turns the agent but never slows it; braking is left to the
            safety filter, which brakes only for a gap that really closes (issue 11: most of the
            field's slow-down came from peers that would have passed; also no zero-velocity
            equilibrium of flow against repulsion, the knots).
        steer_only_clearance: ``steer_only`` acts only where the agent is at least this far
            [m] from every static obstacle (surface to surface; 0 = everywhere). In a door or a
            corridor a swerve has no room and slowing for the stream from the other side is how
            the two take turns: there the field slows as before (doorway: with ``steer_only``
            everywhere 1 of 10 seeds left 4 agents short and the makespan doubled; 1.0 m, the
            default obstacle influence, gave 20.7 s and no deadlock on 4 seeds). It also picks
            the anticipation's clearance (``anticipation_clearance`` where the agent is this
            far, else ``anticipation_clearance_walls``), with or without ``steer_only``.
        anticipate: add :func:`~swarm.control.dipole_field.anticipation` to the
            velocity before the filter: for every peer whose predicted closest approach (both
            at their current intended velocities) leaves less than ``anticipation_clearance``
            of surface gap within ``anticipation_horizon``, the agent's share of the velocity
            change that would make it that wide, spread over the time left (early and small
            instead of late and large; the time-to-collision idea of Karamouzas et al. 2014 and
            the reciprocity of ORCA, as a field term).
        anticipation_horizon: [s].
        anticipation_clearance: [m of surface gap] (0.35; 0.2 before issue 11's fourth pass:
            a conflict cleared to 0.2 m was still close enough for the safety filter to brake
            the pair as they passed; 0.35 m clears it early enough that it does not).
        anticipation_share: the share [-] of a moving peer's conflict the agent takes (0.5:
            the peer takes the other half); a peer at rest is the agent's alone (1).
        anticipation_tau: floor [s] on the time left in that correction (bounds it at
            ``R / tau`` near contact).
        anticipation_clearance_walls: the clearance [m] within ``steer_only_clearance`` of a wall
            (0.2): the wider one asks for room a corridor does not have, and a swerve into
            the wall is left for the filter to stop (a robot passing a robot parked in a
            corridor, ``tests/test_dependable.py``).
    """

    rho: float = 0.2
    beta: float = 0.7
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
    goal_accel: float = 2.5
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
    stopping_certificate: bool = True
    shortcut: bool = False
    aim_at_corner: bool = True
    wall_age: bool = True
    conflict_gate: bool = True
    conflict_horizon: float = 3.0
    conflict_clearance: float = 0.3
    conflict_near: float = 0.2
    steer_only: bool = True
    steer_only_clearance: float = 1.0
    anticipate: bool = True
    anticipation_horizon: float = 4.0
    anticipation_clearance: float = 0.35
    anticipation_share: float = 0.5
    anticipation_tau: float = 0.5
    anticipation_clearance_walls: float = 0.2

    def __post_init__(self) -> None:
        super().__post_init__()
        positive(
            self,
            "conflict_horizon",
            "conflict_clearance",
            "anticipation_horizon",
            "anticipation_tau",
            "gap_influence",
            "goal_accel",
            "brake_accel",
            "max_accel",
            "control_period",
            "stuck_time",
            "stuck_progress",
            "recovery_time",
        )
        non_negative(
            self,
            "gap_gain",
            "pass_gain",
            "safety_margin",
            "obstacle_margin",
            "conflict_near",
            "anticipation_clearance",
            "anticipation_clearance_walls",
            "anticipation_share",
            "steer_only_clearance",
        )


@dataclass(frozen=True)
class OrcaParams(FlowParams):
    """Parameters of ``"orca"`` (the flow-field keys ``k1``, ``k2`` and ``obstacle_*`` are
    accepted for a common interface and unused; ``goal_tolerance`` and ``slow_radius`` are
    used).

    Attributes:
        neighbor_dist: RVO2 ``neighborDist`` [m]: other agents farther are ignored.
        max_neighbors: RVO2 ``maxNeighbors``.
        time_horizon: RVO2 ``timeHorizon`` [s] for other agents.
        time_horizon_obst: RVO2 ``timeHorizonObst`` [s] for obstacles.
        radius_margin: added to every radius [m] (a safety margin).
        nudge: largest random perturbation of the preferred velocity [m/s] (0 = none).
        seed: seeds the nudge (with a hash of the agent's id).
        shortcut: aim at the farthest visible waypoint ahead (the goal, in the open) before the
            carrot ``lookahead`` along the path.
        lookahead: carrot distance along the path [m].
        goal_accel: deceleration [m/s^2] of the goal braking.
        time_step: RVO2 ``timeStep`` [s] (the control period).
    """

    neighbor_dist: float = 5.0
    max_neighbors: float = 10
    time_horizon: float = 4.0
    time_horizon_obst: float = 1.0
    radius_margin: float = 0.05
    nudge: float = 0.2
    seed: float = 0
    shortcut: bool = True
    lookahead: float = 1.5
    goal_accel: float = 1.5
    time_step: float = 0.05

    def __post_init__(self) -> None:
        super().__post_init__()
        positive(
            self,
            "neighbor_dist",
            "max_neighbors",
            "time_horizon",
            "time_horizon_obst",
            "lookahead",
            "goal_accel",
            "time_step",
        )
        non_negative(self, "radius_margin", "nudge", "seed")


@dataclass(frozen=True)
class OrcaAccelParams(OrcaParams):
    """Parameters of ``"orca-accel"`` (those of :class:`OrcaParams` plus two).

    Attributes:
        tracking_error: ``epsilon`` [m], the largest lag behind the holonomic trajectory
            allowed (NH-ORCA): every disc grows by it, and the command stays within
            ``sqrt(2 max_accel epsilon)`` of the current velocity.
        max_accel: the actuator's acceleration bound [m/s^2] (the world's).
        radius_margin: added to every radius on top of ``tracking_error`` [m]: 0.02. An
            empirical margin, not a derived one: on the 100-case random benchmark it grazed
            by 0.8-1.2 mm in 3 of the 200 cases of 32 agents at 0 and by 1.1 mm in one at 0.01
            (dense, infeasible ORCA programs, where ORCA promises nothing); ``docs/results.md``.
    """

    tracking_error: float = 0.05
    max_accel: float = 3.0
    radius_margin: float = 0.02

    def __post_init__(self) -> None:
        super().__post_init__()
        positive(self, "tracking_error", "max_accel")
