"""``dipole-flow``'s conflict gate (issue 11): a peer's dipole moment acts only when driving on
would bring the two discs close within the horizon."""

from __future__ import annotations

import numpy as np

from swarm.control.dipole_field import conflict_weights
from swarm.control.registry import make_controller
from swarm.control.state import AgentState, Neighbours
from swarm.core.grid import OccupancyGrid

OPEN = OccupancyGrid(np.zeros((100, 240), dtype=bool), resolution=0.1)  # 24 m x 10 m


class _Waypoints:
    def __init__(self, pts: list[list[float]]) -> None:
        self.waypoints = np.array(pts, dtype=float)


def _weights(pos: list[list[float]], vel: list[list[float]]) -> np.ndarray:
    k = len(pos)
    return conflict_weights(np.zeros(2), np.array([1.0, 0.0]), 0.3, np.array(pos, dtype=float),
                            np.array(vel, dtype=float), np.full(k, 0.3), 3.0, 0.2, 0.2)  # fmt: skip


def test_weights_follow_the_predicted_miss_distance() -> None:
    w = _weights(
        [[4.0, 0.0],  # head-on, 4 m ahead: meets at t = 2 s
         [0.0, -3.0],  # crossing, passes 3 m behind
         [0.0, 1.6],  # parallel lane, same velocity: gap stays 1.0 m
         [-2.0, 0.0],  # behind and slower: never closer
         [9.0, 0.0],  # head-on but 4.5 s away: beyond the 3 s horizon
         [0.0, 0.65],  # parallel, gap 0.05 m now: the near field always counts
         [3.0, 0.9]],  # passes with a gap of 0.3 m: halfway down the fade (0.2 .. 0.4 m)
        [[-1.0, 0.0], [0.0, -1.0], [1.0, 0.0], [0.5, 0.0], [-1.0, 0.0], [1.0, 0.0], [0.0, 0.0]],
    )  # fmt: skip
    np.testing.assert_allclose(w, [1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.5], atol=1e-9)


def _pair_force(gate: bool, peer_pos: list[float], peer_vel: list[float]) -> np.ndarray:
    ctrl = make_controller("dipole-flow", path=_Waypoints([[2.0, 5.0], [22.0, 5.0]]), grid=OPEN,
                           params={"conflict_gate": gate})  # fmt: skip
    me = AgentState("a", np.array([6.0, 5.0]), np.array([1.0, 0.0]), 0.3, 1.0,
                    np.array([22.0, 5.0]))  # fmt: skip
    peers = Neighbours(("b",), np.array([peer_pos]), np.array([peer_vel]), np.array([0.3]),
                       np.zeros(1))  # fmt: skip
    out: np.ndarray = ctrl.dipole_vector(me, peers)
    return out


def test_a_peer_on_a_parallel_lane_no_longer_pushes_the_agent_aside() -> None:
    # 1.7 m to the side, same velocity (gap 1.1 m, beyond the gap repulsion's 0.8 m): without
    # the gate eq. (2) pushes the agent off its lane; with it nothing does
    lane = _pair_force(False, [6.0, 6.7], [1.0, 0.0])
    assert np.hypot(*lane) > 1e-3
    np.testing.assert_allclose(_pair_force(True, [6.0, 6.7], [1.0, 0.0]), 0.0, atol=1e-12)


def test_a_peer_on_a_collision_course_acts_in_full() -> None:
    # head-on, 3 m ahead: the gate changes nothing
    off = _pair_force(False, [9.0, 5.05], [-1.0, 0.0])
    on = _pair_force(True, [9.0, 5.05], [-1.0, 0.0])
    assert np.hypot(*off) > 1e-3
    np.testing.assert_allclose(on, off, rtol=1e-12, atol=1e-15)
