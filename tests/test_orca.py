"""The ORCA baseline (RVO2 via pyrvo) as a controller, through the real runtime."""

from __future__ import annotations

from typing import Any

import numpy as np
from runtime_cases import Outcome, case, outcome

from swarm.control.controllers.orca import OrcaController, obstacle_polygons
from swarm.control.registry import available_controllers, make_controller
from swarm.control.state import AgentState, Neighbours
from swarm.core.grid import OccupancyGrid
from swarm.scenario.spec import AgentSpec

OPEN = OccupancyGrid(np.zeros((100, 240), dtype=bool), resolution=0.1)  # 24 m x 10 m


def headon(params: dict[str, Any]) -> Outcome:
    agents = [AgentSpec("a1", (2.0, 5.0), (22.0, 5.0)), AgentSpec("a2", (22.0, 5.0), (2.0, 5.0))]
    return outcome(case(OPEN, agents, limit=40.0, controller="orca", params=params))


def test_registered_and_made_on_demand() -> None:
    assert "orca" in available_controllers()
    ctrl = make_controller("orca", path=_Path([[1, 1], [3, 1]]), grid=OPEN)
    assert isinstance(ctrl, OrcaController) and ctrl.name == "orca"


def test_obstacle_polygons_are_counter_clockwise() -> None:
    occ = np.zeros((40, 40), dtype=bool)
    occ[10:20, 15:25] = True
    polys = obstacle_polygons(OccupancyGrid(occ, 0.1))
    assert len(polys) == 5  # the block and four border walls
    for poly in polys:
        x, y = poly[:, 0], poly[:, 1]
        signed_area = 0.5 * np.sum(x * np.roll(y, -1) - np.roll(x, -1) * y)
        assert signed_area > 0


def test_head_on_with_a_nudge_passes_without_collision() -> None:
    r = headon({"nudge": 0.1, "seed": 4})
    assert (r.arrived, r.agent_agent, r.agent_obstacle) == (2, 0, 0)
    assert r.makespan < 26.0


def test_exact_head_on_without_a_nudge_deadlocks() -> None:
    # ORCA's known symmetric deadlock: the two half-planes are collinear, neither turns (with
    # the 4 s default horizon the obstacle-free 20 m swap happens to be broken by round-off)
    for horizon in (1.0, 2.0):
        r = headon({"nudge": 0.0, "time_horizon": horizon})
        assert r.arrived == 0


def test_command_respects_the_speed_limit_and_stops_at_the_goal() -> None:
    ctrl = make_controller("orca", path=_Path([[2, 5], [10, 5]]), grid=OPEN)
    me = AgentState("a", np.array([2.0, 5.0]), np.zeros(2), 0.3, 1.0, np.array([10.0, 5.0]))
    v = ctrl.command(me, Neighbours.empty(), 0.0)
    assert np.hypot(*v) <= 1.0 + 1e-6 and v[0] > 0
    done = AgentState("a", np.array([9.95, 5.0]), np.zeros(2), 0.3, 1.0, np.array([10.0, 5.0]))
    assert np.all(ctrl.command(done, Neighbours.empty(), 0.0) == 0.0)


class _Path:
    def __init__(self, pts: list[list[float]]) -> None:
        self.waypoints = np.array(pts, dtype=float)


def test_neighbours_that_left_are_forgotten() -> None:
    # pyrvo's clear_agents leaves RVO2's k-d tree pointing at the deleted agents (it only
    # appends agents beyond the count it has seen), so a tick with fewer neighbours than the
    # one before read freed memory: ghost neighbours, and runs that differ from one execution
    # to the next. After a crowded tick, the command with one neighbour must be the command a
    # fresh controller gives for the same input.
    path = _Path([[2, 5], [22, 5]])
    me = AgentState("a", np.array([5.0, 5.0]), np.array([1.0, 0.0]), 0.3, 1.0, np.array([22, 5]))
    ang = np.linspace(0.0, 2.0 * np.pi, 8, endpoint=False)
    ring = np.column_stack([5.0 + 0.9 * np.cos(ang), 5.0 + 0.9 * np.sin(ang)])
    crowd = Neighbours(tuple(f"p{k}" for k in range(8)), ring, -0.5 * (ring - [5.0, 5.0]),
                       np.full(8, 0.3), np.zeros(8))  # fmt: skip
    alone = Neighbours(("e",), np.array([[7.0, 5.3]]), np.array([[-1.0, 0.0]]), [0.3], [0.0])
    for _ in range(3):
        used = make_controller("orca", path=path, grid=OPEN, params={"nudge": 0.0})
        used.command(me, crowd, 0.0)
        fresh = make_controller("orca", path=path, grid=OPEN, params={"nudge": 0.0})
        np.testing.assert_array_equal(used.command(me, alone, 0.05), fresh.command(me, alone, 0.05))
