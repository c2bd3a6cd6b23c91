"""Controllers pinned by behaviour: a lone agent arrives and stops; the head-on encounters of the
flow field and of the literal dipole flow field; the literal form's known defects; parameters."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pytest
from kinematic import commands
from numpy.typing import ArrayLike

from swarm.control.controllers.dipole_flow import DipoleFlowController
from swarm.control.controllers.dipole_paper import PaperDipoleFlowController
from swarm.control.params import DipoleFlowParams, FlowParams
from swarm.control.registry import (
    available_controllers,
    controller_class,
    make_controller,
    params_from_mapping,
)
from swarm.control.state import AgentState, Controller, Neighbours
from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid

OPEN = OccupancyGrid(np.zeros((100, 200), dtype=bool), resolution=0.1)  # 20 m x 10 m, no walls
R = 0.3
NAMES = ("flow", "dipole-flow-paper", "dipole-flow")


@dataclass(frozen=True)
class StraightPath:
    waypoints: np.ndarray


def path(*pts: Sequence[float]) -> StraightPath:
    return StraightPath(np.array(pts, dtype=float))


def state(ident: str, position: ArrayLike, velocity: ArrayLike, goal: ArrayLike) -> AgentState:
    """An agent of radius R and max speed 1 m/s."""
    return AgentState(
        ident,
        np.array(position, dtype=float),
        np.array(velocity, dtype=float),
        R,
        1.0,
        np.array(goal, dtype=float),
    )


def peers(
    ids: tuple[str, ...],
    positions: ArrayLike,
    velocities: ArrayLike,
    radii: ArrayLike,
    ages: ArrayLike,
) -> Neighbours:
    return Neighbours(
        ids,
        np.array(positions, dtype=float),
        np.array(velocities, dtype=float),
        np.array(radii, dtype=float),
        np.array(ages, dtype=float),
    )


@dataclass
class Run:
    pos: np.ndarray  # (T+1, N, 2)
    arrived: list[bool]
    final_speed: np.ndarray  # (N,)

    def min_distance(self) -> float:
        return float(np.linalg.norm(self.pos[:, 0] - self.pos[:, 1], axis=1).min())


def simulate(
    name: str,
    starts: Sequence[Sequence[float]],
    goals: Sequence[Sequence[float]],
    *,
    waypoints: Sequence[np.ndarray] | None = None,
    t_end: float = 40.0,
    dt: float = 0.05,
    params: dict[str, float] | None = None,
) -> Run:
    """Kinematic Euler loop (velocity = command), two phases: all commands, then all moves."""
    n = len(starts)
    wps = waypoints or [np.array([s, g], dtype=float) for s, g in zip(starts, goals, strict=True)]
    ctrls: list[Controller] = [
        make_controller(name, path=StraightPath(w), grid=OPEN, params=params) for w in wps
    ]
    pos = np.array(starts, dtype=float)
    vel = np.zeros((n, 2))
    trace = [pos.copy()]

    def states() -> list[AgentState]:
        return [state(f"a{i}", pos[i], vel[i], goals[i]) for i in range(n)]

    for step in range(round(t_end / dt)):
        vel = commands(ctrls, states(), step * dt)
        pos = pos + dt * vel
        trace.append(pos.copy())
    return Run(
        np.array(trace),
        [c.arrived(s) for c, s in zip(ctrls, states(), strict=True)],
        np.linalg.norm(commands(ctrls, states(), t_end), axis=1),
    )


# ------------------------------------------------------------------ a lone agent
@pytest.mark.parametrize("name", NAMES)
def test_lone_agent_reaches_goal_and_stops(name: str) -> None:
    run = simulate(name, [(2.0, 5.0)], [(18.0, 5.0)], t_end=25.0)
    assert run.arrived == [True]
    final = run.pos[-1, 0]
    assert np.linalg.norm(final - [18.0, 5.0]) <= FlowParams().goal_tolerance
    assert run.final_speed[0] == 0.0
    # it does not overshoot: x never passes the goal, and it stays put once arrived
    assert run.pos[:, 0, 0].max() <= 18.0
    np.testing.assert_array_equal(run.pos[-1], run.pos[-20])


@pytest.mark.parametrize("name", NAMES)
def test_lone_agent_follows_an_l_shaped_path(name: str) -> None:
    wp = np.array([[2.0, 2.0], [12.0, 2.0], [12.0, 8.0]])
    run = simulate(name, [(2.0, 2.0)], [(12.0, 8.0)], waypoints=[wp], t_end=30.0)
    assert run.arrived == [True]
    # it stays near its path the whole time (corner cut < 0.5 m)
    xy = run.pos[:, 0]
    dist_to_path = np.minimum(
        np.abs(xy[:, 1] - 2.0) + np.maximum(xy[:, 0] - 12.0, 0),
        np.abs(xy[:, 0] - 12.0) + np.maximum(2.0 - xy[:, 1], 0),
    )
    assert dist_to_path.max() < 0.5


def test_speed_is_proportional_to_distance_near_goal() -> None:
    ctrl = make_controller("flow", path=path((0, 5), (10, 5)), grid=OPEN)
    for x, want in ((2.0, 1.0), (9.0, 1.0), (9.5, 0.5), (9.8, 0.2), (9.95, 0.0)):
        me = state("a", (x, 5.0), (0, 0), (10.0, 5.0))
        np.testing.assert_allclose(
            np.linalg.norm(ctrl.command(me, Neighbours.empty(), 0.0)), want, rtol=1e-9, atol=1e-12
        )


# ------------------------------------------------------------------ head-on encounters
def test_flow_head_on_collides() -> None:
    run = simulate("flow", [(2.0, 5.0), (18.0, 5.0)], [(18.0, 5.0), (2.0, 5.0)], t_end=30.0)
    assert run.min_distance() < 2 * R  # they drive through each other (no dipole term)


@pytest.mark.parametrize("name", ["dipole-flow-paper"])
def test_literal_dipole_symmetric_head_on_has_no_sideways_force_and_deadlocks(name: str) -> None:
    # (the dependable "dipole-flow" passes: tests/test_dependable.py)
    run = simulate(name, [(2.0, 5.0), (18.0, 5.0)], [(18.0, 5.0), (2.0, 5.0)], t_end=40.0)
    # the dipole force is along the line of centres only: not one step leaves the line y = 5
    assert np.all(run.pos[:, :, 1] == 5.0)
    # the head-on repulsion 6 rho/d^4 stops them before contact, and then they never pass
    assert run.min_distance() > 2 * R
    assert run.arrived == [False, False]


def test_literal_head_on_dipole_vector_is_along_the_line() -> None:
    ctrl = make_controller("dipole-flow-paper", path=path((2, 5), (18, 5)), grid=OPEN)
    assert isinstance(ctrl, PaperDipoleFlowController)
    me = state("a1", (8.0, 5.0), (1.0, 0.0), (18.0, 5.0))
    peer = peers(("a2",), [[10.0, 5.0]], [[-1.0, 0.0]], [R], [0.0])
    f = ctrl.dipole_vector(me, peer)
    np.testing.assert_allclose(f, [-6 * 2.0 / 2.0**4, 0.0])  # -0.75: repelled back, no y
    assert f[1] == 0.0


@pytest.mark.parametrize("name", ["dipole-flow-paper", "dipole-flow"])
def test_dipole_offset_head_on_passes_without_collision(name: str) -> None:
    run = simulate(name, [(2.0, 5.0), (18.0, 5.2)], [(18.0, 5.0), (2.0, 5.2)], t_end=40.0)
    assert run.arrived == [True, True]
    assert run.min_distance() > 2 * R
    flow = simulate("flow", [(2.0, 5.0), (18.0, 5.2)], [(18.0, 5.0), (2.0, 5.2)], t_end=40.0)
    assert flow.min_distance() < 2 * R


# ------------------------------------------------------------------ known defects, pinned
def test_stationary_robot_is_invisible_to_the_literal_form() -> None:
    ctrl = make_controller("dipole-flow-paper", path=path((2, 5), (18, 5)), grid=OPEN)
    assert isinstance(ctrl, PaperDipoleFlowController)
    moving = state("a1", (8.0, 5.0), (1.0, 0.0), (18.0, 5.0))
    parked = peers(("a2",), [[9.0, 5.0]], [[0.0, 0.0]], [R], [0.0])
    assert np.all(ctrl.dipole_vector(moving, parked) == 0.0)  # zero moment, zero force
    np.testing.assert_allclose(ctrl.command(moving, parked, 0.0), [1.0, 0.0])  # drives into it
    starting = state("a1", (8.0, 5.0), (0.0, 0.0), (18.0, 5.0))
    oncoming = peers(("a2",), [[9.0, 5.0]], [[-1.0, 0.0]], [R], [0.0])
    assert np.all(ctrl.dipole_vector(starting, oncoming) == 0.0)  # it feels nothing either


def test_follower_is_attracted_to_its_leader() -> None:
    ctrl = make_controller("dipole-flow-paper", path=path((2, 5), (18, 5)), grid=OPEN)
    assert isinstance(ctrl, PaperDipoleFlowController)
    follower = state("a1", (8.0, 5.0), (1.0, 0.0), (18.0, 5.0))
    leader = peers(("a2",), [[9.5, 5.0]], [[1.0, 0.0]], [R], [0.0])
    np.testing.assert_allclose(ctrl.dipole_vector(follower, leader), [6 * 2.0 / 1.5**4, 0.0])


def test_near_field_explodes_in_literal_form_and_is_bounded_in_dipole_flow() -> None:
    me = state("a1", (8.0, 5.0), (1.0, 0.0), (18.0, 5.0))
    peer = peers(("a2",), [[8.2, 5.0]], [[-1.0, 0.0]], [R], [0.0])
    lit = make_controller("dipole-flow-paper", path=path((2, 5), (18, 5)), grid=OPEN)
    only_bound = {  # the bounded near field alone, the other extensions off
        "no_attraction": False,
        "see_stationary": False,
        "pass_on_right": False,
        "fade_near_goal": False,
    }
    safe = make_controller("dipole-flow", path=path((2, 5), (18, 5)), grid=OPEN, params=only_bound)
    assert isinstance(lit, PaperDipoleFlowController)
    assert isinstance(safe, DipoleFlowController)
    np.testing.assert_allclose(np.abs(lit.dipole_vector(me, peer)[0]), 6 * 2.0 / 0.2**4)  # 7500
    rho = safe.params.rho  # 0.5 for dipole-flow (2.0 literal)
    np.testing.assert_allclose(np.abs(safe.dipole_vector(me, peer)[0]), 6 * rho / 0.6**4)  # 23.1
    same = peers(("a2",), [[8.0, 5.0]], [[-1.0, 0.0]], [R], [0.0])
    for ctrl in (lit, safe):
        assert np.all(np.isfinite(ctrl.command(me, same, 0.0)))


def test_dipole_flow_drops_non_finite_peers_and_ignores_far_and_self() -> None:
    ctrl = make_controller("dipole-flow", path=path((2, 5), (18, 5)), grid=OPEN)
    assert isinstance(ctrl, DipoleFlowController)
    me = state("a1", (8.0, 5.0), (1.0, 0.0), (18.0, 5.0))
    crowd = peers(
        ("a2", "a3", "a1"),
        [[np.nan, 5.0], [12.5, 5.0], [9.0, 5.0]],
        [[-1.0, 0.0], [-1.0, 0.0], [-1.0, 0.0]],
        [R, R, R],
        [0.0, 0.0, 0.0],
    )
    assert np.all(ctrl.dipole_vector(me, crowd) == 0.0)  # NaN dropped, 4.5 m > 4 m, own id
    np.testing.assert_allclose(ctrl.command(me, crowd, 0.0), [1.0, 0.0])


@pytest.mark.parametrize("bad", ["position", "velocity"])
def test_dipole_flow_stops_on_a_non_finite_own_state(bad: str) -> None:
    """A NaN in the agent's own state gives a zero command (it gave full speed along x for a
    NaN position: the goal distance was NaN, the speed limit v_max)."""
    ctrl = make_controller("dipole-flow", path=path((2, 5), (18, 5)), grid=OPEN)
    crowd = peers(("a2",), [[12.5, 5.0]], [[-1.0, 0.0]], [R], [0.0])
    for value in (np.nan, np.inf):
        pos = (value, 5.0) if bad == "position" else (8.0, 5.0)
        vel = (value, 0.0) if bad == "velocity" else (1.0, 0.0)
        me = state("a1", pos, vel, (18.0, 5.0))
        np.testing.assert_array_equal(ctrl.command(me, crowd, 0.0), [0.0, 0.0])


@pytest.mark.parametrize("public", ["path_field", "flow_vector"])
def test_a_subclass_overriding_the_public_field_still_steers(public: str) -> None:
    """The controllers compute on floats (``_path_xy``, ``_flow_xy``); a subclass written
    against the public ``path_field`` or ``flow_vector`` alone still steers the command."""

    def north(self: DipoleFlowController, me: AgentState) -> np.ndarray:
        return np.array([0.0, 1.0])

    north_bound = type("NorthBound", (DipoleFlowController,), {public: north})
    me = state("a1", (8.0, 5.0), (0.0, 0.0), (18.0, 5.0))
    plain = DipoleFlowController(path((2, 5), (18, 5)), OPEN).command(me, Neighbours.empty(), 0.0)
    turned = north_bound(path((2, 5), (18, 5)), OPEN).command(me, Neighbours.empty(), 0.0)
    assert plain[0] > 0.1 and abs(plain[1]) < 1e-9  # along the path, east (from rest)
    assert turned[1] > 0.1 and abs(turned[0]) < 0.2 * turned[1]  # the subclass's field, north


def test_extrapolate_peers_flag_moves_stale_peers() -> None:
    me = state("a1", (8.0, 5.0), (1.0, 0.0), (18.0, 5.0))
    stale = peers(("a2",), [[13.0, 5.0]], [[-1.0, 0.0]], [R], [2.0])  # now at 11 m
    plain = make_controller(
        "dipole-flow", path=path((2, 5), (18, 5)), grid=OPEN, params={"extrapolate_peers": False}
    )
    extra = make_controller(
        "dipole-flow",
        path=path((2, 5), (18, 5)),
        grid=OPEN,
        params={
            "extrapolate_peers": True,
            "no_attraction": False,
            "see_stationary": False,
            "pass_on_right": False,
        },
    )
    assert isinstance(plain, DipoleFlowController) and isinstance(extra, DipoleFlowController)
    assert np.all(plain.dipole_vector(me, stale) == 0.0)  # 5 m: beyond the neighbour radius
    np.testing.assert_allclose(
        extra.dipole_vector(me, stale), [-6 * extra.params.rho / 3.0**4, 0.0]
    )


def test_track_progress_flag_resists_a_doubling_back_path() -> None:
    wp = path((0, 2), (10, 2), (10, 3), (0, 3))
    me = state("a1", (2.0, 2.6), (1.0, 0.0), (0.0, 3.0))  # nearer the return leg
    # (the safety filter off: it would keep the command within one tick's acceleration)
    literal = make_controller(
        "dipole-flow", path=wp, grid=OPEN, params={"track_progress": False, "safety_filter": False}
    )
    tracked = make_controller(
        "dipole-flow", path=wp, grid=OPEN, params={"track_progress": True, "safety_filter": False}
    )
    assert literal.command(me, Neighbours.empty(), 0.0)[0] < 0  # captured by the later segment
    assert tracked.command(me, Neighbours.empty(), 0.0)[0] > 0  # stays on segment 0


# ------------------------------------------------------------------ registry and parameters
def test_registry() -> None:
    assert set(NAMES) | {"orca"} <= set(available_controllers())
    assert controller_class("dipole-flow") is DipoleFlowController
    for name in NAMES:
        ctrl = make_controller(name, path=path((1, 1), (3, 1)), grid=OPEN)
        assert ctrl.name == name


def test_unknown_controller_suggests_the_closest() -> None:
    with pytest.raises(InputError, match="did you mean 'dipole-flow'"):
        make_controller("dipole_flow", path=path((1, 1), (3, 1)), grid=OPEN)


def test_params_from_mapping() -> None:
    p = params_from_mapping(
        "dipole-flow", {"name": "dipole-flow", "k1": 2, "rho": 1.5, "track_progress": True}
    )
    assert isinstance(p, DipoleFlowParams)
    assert (p.k1, p.rho, p.track_progress) == (2.0, 1.5, True)
    with pytest.raises(InputError, match=r"controller\.kk1.*did you mean 'k1'"):
        params_from_mapping("flow", {"kk1": 1.0})
    with pytest.raises(InputError, match=r"scen\.toml: controller\.rho"):
        params_from_mapping("flow", {"rho": 1.0}, source="scen.toml")  # not a flow parameter
    with pytest.raises(InputError, match=r"controller\.k2.*number"):
        params_from_mapping("flow", {"k2": "big"})
    with pytest.raises(InputError, match=r"controller\.track_progress.*true or false"):
        params_from_mapping("dipole-flow", {"track_progress": 1})
    with pytest.raises(InputError, match=r"controller\.k1.*positive"):
        params_from_mapping("flow", {"k1": -1.0})
    with pytest.raises(InputError, match=r"controller\.beta"):
        params_from_mapping("dipole-flow-paper", {"beta": float("nan")})
