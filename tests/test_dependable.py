"""The dependable ``dipole-flow`` through the real runtime (world and agent code over the
in-process bus): each defect of the literal method is fixed, and switching the fixing flag off
brings the defect back."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
from runtime_cases import Outcome, case, outcome

from swarm.bench.scenarios import perturbed_scenario
from swarm.control.controllers.dipole_flow import DipoleFlowController
from swarm.control.registry import make_controller
from swarm.control.state import AgentState, Neighbours
from swarm.core.grid import OccupancyGrid
from swarm.core.maps import load_map
from swarm.scenario.loader import load_scenario
from swarm.scenario.overrides import perturb_starts
from swarm.scenario.spec import AgentSpec

ROOT = Path(__file__).resolve().parent.parent
CORRIDOR = load_map(ROOT / "maps/corridor.png", resolution=0.1)  # 20 m x 2.4 m, walls 0.2 m
OPEN = OccupancyGrid(np.zeros((100, 240), dtype=bool), resolution=0.1)  # 24 m x 10 m


def run(
    grid: OccupancyGrid,
    agents: list[AgentSpec],
    *,
    limit: float = 40.0,
    params: dict[str, Any] | None = None,
) -> Outcome:
    return outcome(case(grid, agents, limit=limit, params=params))


def headon() -> list[AgentSpec]:
    return [
        AgentSpec("a1", (1.5, 1.2), (18.9, 1.2)),
        AgentSpec("a2", (18.9, 1.2), (1.5, 1.2)),
    ]


# ------------------------------------------------------------------ exact head-on
def test_exact_head_on_in_a_corridor_both_arrive_without_contact() -> None:
    r = run(CORRIDOR, headon())
    assert (r.arrived, r.agent_agent, r.agent_obstacle) == (2, 0, 0)
    assert r.makespan < 21.0  # 17.4 m at 1 m/s: the detour costs little, no livelock


def test_head_on_without_symmetry_breaking_never_passes() -> None:
    # pass-on-the-right, the side-step of the deadlock recovery and the dead-on rule of the
    # anticipation (turn right) are the symmetry breakers; without them the encounter stays on
    # the centre line and the safety filter holds them face to face (the literal livelock, now
    # without contact). Rounding noise lets them slide past eventually (after ~28 s here), far
    # beyond the 21 s of the default.
    r = run(
        CORRIDOR,
        headon(),
        limit=24.0,
        params={"pass_on_right": False, "deadlock_recovery": False, "anticipate": False},
    )
    assert r.arrived == 0
    assert (r.agent_agent, r.agent_obstacle) == (0, 0)


# ------------------------------------------------------------------ a parked robot
def parked_on_path() -> list[AgentSpec]:
    return [
        AgentSpec("parked", (10.0, 1.2), (12.0, 1.2), fail_at=0.05),  # parked at once
        AgentSpec("a1", (1.5, 1.2), (18.9, 1.2)),
    ]


def test_parked_robot_on_the_path_is_passed_without_contact() -> None:
    r = run(CORRIDOR, parked_on_path())
    assert (r.arrived, r.total, r.agent_agent, r.agent_obstacle) == (1, 1, 0, 0)
    assert r.min_separation > 0.0


def test_parked_robot_is_hit_without_the_gap_term_and_the_filter() -> None:
    # zero velocity = zero moment: eq. (2) cannot see it; without the gap repulsion, the
    # anticipation and the safety filter the agent drives into it
    off = {"see_stationary": False, "safety_filter": False, "anticipate": False}
    r = run(CORRIDOR, parked_on_path(), params=off)
    assert r.agent_agent >= 1


def test_the_anticipation_alone_passes_a_parked_robot() -> None:
    # the same without the gap repulsion and the filter, but with the anticipation: the predicted
    # miss of a robot at rest is the agent's alone to widen, early enough to pass it clean
    off = {"see_stationary": False, "safety_filter": False, "anticipate": True}
    r = run(CORRIDOR, parked_on_path(), params=off)
    assert (r.arrived, r.total, r.agent_agent, r.agent_obstacle) == (1, 1, 0, 0)


# ------------------------------------------------------------------ followers
def test_follower_is_not_pulled_into_its_leader() -> None:
    # the conflict gate off in both: a leader at the follower's own velocity is no conflict, so
    # the gate alone would already silence the pair; this is the test of no_attraction
    ctrl = make_controller(
        "dipole-flow", path=_Path([[2, 5], [18, 5]]), grid=OPEN, params={"conflict_gate": False}
    )
    literal = make_controller(
        "dipole-flow",
        path=_Path([[2, 5], [18, 5]]),
        grid=OPEN,
        params={"no_attraction": False, "conflict_gate": False},
    )
    assert isinstance(ctrl, DipoleFlowController) and isinstance(literal, DipoleFlowController)
    follower = AgentState(
        "f", np.array([8.0, 5.0]), np.array([1.0, 0.0]), 0.3, 1.0, np.array([18.0, 5.0])
    )
    leader = Neighbours(
        ("l",), np.array([[9.5, 5.0]]), np.array([[1.0, 0.0]]), np.array([0.3]), np.zeros(1)
    )
    pull = literal.dipole_vector(follower, leader)[0]  # pulled forward, into the leader:
    assert pull > 0.0 and np.isclose(pull, 6 * literal.params.rho / 1.5**4)  # eq. (2), -2 factor
    assert ctrl.dipole_vector(follower, leader)[0] <= 0.0  # no pull along the line of travel


def test_faster_follower_behind_a_slow_leader_never_touches_it() -> None:
    agents = [
        AgentSpec("leader", (3.0, 1.2), (10.5, 1.2), max_speed=0.5),
        AgentSpec("follower", (1.5, 1.2), (9.0, 1.2), max_speed=1.0),
    ]
    r = run(CORRIDOR, agents, limit=20.0)
    assert (r.arrived, r.agent_agent, r.agent_obstacle) == (2, 0, 0)


# ------------------------------------------------------------------ many agents
def test_circle_of_eight_all_arrive_without_contact() -> None:
    sc = perturbed_scenario(load_scenario(ROOT / "scenarios/circle8.toml"), 3, "dipole-flow")
    r = outcome(sc, seed=3)
    assert (r.arrived, r.total, r.agent_agent, r.agent_obstacle) == (8, 8, 0, 0)


def test_seeds_change_the_run() -> None:
    sc = case(CORRIDOR, headon(), limit=6.0)
    a = outcome(perturb_starts(sc, 1))
    b = outcome(perturb_starts(sc, 1))
    c = outcome(perturb_starts(sc, 2))
    assert a.arrival_times == b.arrival_times and a.min_separation == b.min_separation
    assert a.min_separation != c.min_separation  # the start perturbation differs


class _Path:
    def __init__(self, pts: list[list[float]]) -> None:
        self.waypoints = np.array(pts, dtype=float)


class _Waypoints:
    def __init__(self, pts: list[list[float]]) -> None:
        self.waypoints = np.array(pts, dtype=float)


def test_old_own_state_slows_the_approach_to_a_wall() -> None:
    # a path that runs into the top border wall (y = 10) at a shallow angle; 0.2 m from it the
    # safety filter bounds the closing speed toward the wall as if the command were held for
    # the control period plus the age of the agent's own state (wall_age), so 0.4 s old data
    # gives a smaller speed toward the wall than fresh data, and wall_age=false ignores the age
    path = _Waypoints([[2.0, 9.2], [22.0, 11.0]])
    v = {}
    for age, wall_age in ((0.0, True), (0.4, True), (0.4, False)):
        ctrl = make_controller("dipole-flow", path=path, grid=OPEN, params={"wall_age": wall_age})
        me = AgentState("a", np.array([6.0, 9.5]), np.array([0.9, 0.1]), 0.3, 1.0,
                        np.array([22.0, 9.6]), age)  # fmt: skip
        v[(age, wall_age)] = ctrl.command(me, Neighbours.empty(), 0.0)
    assert v[(0.4, True)][1] < v[(0.0, True)][1] - 0.03
    np.testing.assert_allclose(v[(0.4, False)], v[(0.0, True)])
