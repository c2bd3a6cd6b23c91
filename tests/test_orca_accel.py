"""The fair ORCA (``orca-accel``: NH-ORCA's tracking-error discs and trackable velocities)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from runtime_cases import case, outcome

from swarm.control.controllers.orca import rvo_simulator
from swarm.control.controllers.orca_accel import (
    OrcaAccelController,
    orca_half_planes,
    trackable_speed_change,
)
from swarm.control.registry import available_controllers, make_controller
from swarm.control.safety_numba import half_plane_qp_kernel
from swarm.control.state import AgentState, Neighbours
from swarm.core.grid import OccupancyGrid
from swarm.scenario.spec import AgentSpec

OPEN = OccupancyGrid(np.zeros((100, 240), dtype=bool), resolution=0.1)  # 24 m x 10 m


class _Path:
    def __init__(self, pts: list[list[float]]) -> None:
        self.waypoints = np.array(pts, dtype=float)


def test_registered_and_made_on_demand() -> None:
    assert "orca-accel" in available_controllers()
    ctrl = make_controller("orca-accel", path=_Path([[1, 1], [3, 1]]), grid=OPEN)
    assert isinstance(ctrl, OrcaAccelController) and ctrl.name == "orca-accel"
    assert ctrl.margin == pytest.approx(0.07)  # the tracking error and the margin grow every disc


def test_half_planes_read_back_give_rvo2s_own_velocity() -> None:
    # RVO2's answer is the point nearest the preferred velocity in the intersection of its ORCA
    # lines (and its speed disc); the same QP over the lines read back must find it. A sign
    # error in the read-back (the half-plane on the wrong side of a line) fails this.
    rng = np.random.default_rng(3)
    checked = 0
    for _ in range(40):
        sim = rvo_simulator(OPEN, 0.05)
        me = rng.uniform([8, 3], [12, 7])
        sim.add_agent(tuple(me), 5.0, 10, 2.0, 2.0, 0.35, 1.0, tuple(rng.uniform(-1, 1, 2)))
        for _ in range(4):
            q = me + rng.uniform(-2.0, 2.0, 2)
            if np.hypot(*(q - me)) < 0.8:
                continue
            sim.add_agent(tuple(q), 5.0, 10, 2.0, 2.0, 0.35, 1.0, tuple(rng.uniform(-1, 1, 2)))
        pref = np.array([1.0, 0.0])
        sim.set_agent_pref_velocity(0, tuple(pref))
        sim.do_step()
        v = sim.get_agent_velocity(0)
        normals, bounds, n_obst = orca_half_planes(sim)
        assert n_obst == 0 and len(bounds) == sim.get_agent_num_agent_neighbors(0)
        ang = np.arange(64) * (2 * np.pi / 64)
        disc = np.column_stack([np.cos(ang), np.sin(ang)])  # the speed disc, 64-gon
        n = np.ascontiguousarray(np.vstack([normals, disc]))
        b = np.concatenate([bounds, np.ones(64)])
        hard = np.ones(len(b), dtype=np.bool_)
        if np.any(normals @ np.array([v.x, v.y]) > bounds + 1e-4):
            continue  # RVO2 fell back to its least-violation program: not a plain QP answer
        ours = half_plane_qp_kernel(pref[0], pref[1], n, b, hard)
        np.testing.assert_allclose(ours, [v.x, v.y], atol=0.02)
        checked += 1
    assert checked >= 20


def test_command_stays_trackable() -> None:
    # every command is within sqrt(2 a eps) of the current velocity (the trackable disc), below
    # the speed limit, even when the preferred velocity is far outside and peers crowd in
    p = {"tracking_error": 0.05, "max_accel": 3.0, "nudge": 0.0}
    dv = trackable_speed_change(0.05, 3.0)
    assert dv == pytest.approx(math.sqrt(0.3))
    rng = np.random.default_rng(0)
    for _ in range(30):
        ctrl = make_controller("orca-accel", path=_Path([[2, 5], [22, 5]]), grid=OPEN, params=p)
        pos = np.array([8.0, 5.0])
        v0 = rng.uniform(-0.7, 0.7, 2)
        me = AgentState("a", pos, v0, 0.3, 1.0, np.array([22.0, 5.0]))
        ring = pos + rng.uniform(-1.6, 1.6, (3, 2))
        ring = ring[np.hypot(*(ring - pos).T) > 0.9]
        peers = Neighbours(tuple(f"p{k}" for k in range(len(ring))), ring,
                           rng.uniform(-1, 1, (len(ring), 2)), np.full(len(ring), 0.3),
                           np.zeros(len(ring)))  # fmt: skip
        v = ctrl.command(me, peers, 0.0)
        assert np.hypot(*(v - v0)) <= dv + 1e-6
        assert np.hypot(*v) <= 1.0 + 1e-6


def test_crossing_in_the_world_is_clean() -> None:
    # eight agents swap across a circle under the World's 3 m/s^2 bound: all arrive, no contact
    ang = np.arange(8) * (2 * np.pi / 8)
    c, r = np.array([12.0, 5.0]), 4.0
    pts = c + r * np.column_stack([np.cos(ang), np.sin(ang)])
    agents = [AgentSpec(f"a{k}", tuple(pts[k]), tuple(2 * c - pts[k])) for k in range(8)]
    res = outcome(case(OPEN, agents, limit=40.0, controller="orca-accel", params={"seed": 1}))
    assert (res.arrived, res.agent_agent, res.agent_obstacle) == (8, 0, 0)
