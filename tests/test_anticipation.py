"""``dipole-flow``'s anticipation and steer-only field (issue 11): predicted conflicts are
resolved early by a small share of the needed velocity change, and the peers' field turns the
agent but does not slow it."""

from __future__ import annotations

import numpy as np

from swarm.control.dipole_field import anticipation
from swarm.control.registry import make_controller
from swarm.control.state import AgentState, Neighbours
from swarm.core.grid import OccupancyGrid

OPEN = OccupancyGrid(np.zeros((100, 240), dtype=bool), resolution=0.1)  # 24 m x 10 m
HEADING = np.array([1.0, 0.0])


def _correction(peer: list[float], v_peer: list[float], share: float = 0.5) -> np.ndarray:
    out: np.ndarray = anticipation(
        np.zeros(2), np.array([1.0, 0.0]), 0.3, np.array([peer], dtype=float),
        np.array([v_peer], dtype=float), np.array([0.3]), HEADING, 4.0, 0.2, share, 0.5,
    )  # fmt: skip
    return out


def test_the_correction_is_the_share_of_the_missing_clearance_over_the_time_left() -> None:
    # head-on, 0.3 m off the line, 4 m ahead: closest approach at t = 2 s with a miss of 0.3 m,
    # R = 0.8 m: the agent's half of (0.8 - 0.3) / 2 s, straight away from the peer's line
    np.testing.assert_allclose(_correction([4.0, 0.3], [-1.0, 0.0]), [0.0, -0.125], atol=1e-12)
    # a peer at rest is the agent's alone: (0.8 - 0.3) / 4 s in full
    np.testing.assert_allclose(_correction([4.0, 0.3], [0.0, 0.0]), [0.0, -0.125], atol=1e-12)
    np.testing.assert_allclose(
        _correction([2.0, 0.3], [0.0, 0.0], share=0.5), [0.0, -0.25], atol=1e-12
    )


def test_dead_on_conflicts_turn_right_and_clear_ones_give_nothing() -> None:
    # exactly head-on: no miss direction, the pass-on-the-right rule (right of +x is -y)
    c = _correction([4.0, 0.0], [-1.0, 0.0])
    assert c[1] < 0.0 and abs(c[0]) < 1e-12
    # the same pair seen from the peer turns it to its own right (+y): they part
    other = anticipation(
        np.array([4.0, 0.0]), np.array([-1.0, 0.0]), 0.3, np.zeros((1, 2)),
        np.array([[1.0, 0.0]]), np.array([0.3]), np.array([-1.0, 0.0]), 4.0, 0.2, 0.5, 0.5,
    )  # fmt: skip
    assert other[1] > 0.0
    np.testing.assert_allclose(_correction([4.0, 1.0], [-1.0, 0.0]), 0.0)  # passes 1 m apart
    np.testing.assert_allclose(_correction([-2.0, 0.0], [0.5, 0.0]), 0.0)  # behind, slower
    np.testing.assert_allclose(_correction([12.0, 0.0], [-1.0, 0.0]), 0.0)  # 6 s away


def _wall_above() -> OccupancyGrid:
    occ = np.zeros((100, 240), dtype=bool)
    occ[56:58, :] = True  # a wall at y in [5.6, 5.8]: 0.3 m of clearance for the agent at y = 5
    return OccupancyGrid(occ, resolution=0.1)


def _command(
    params: dict[str, float | bool],
    peer: list[float],
    v_peer: list[float],
    grid: OccupancyGrid = OPEN,
) -> np.ndarray:
    ctrl = make_controller("dipole-flow", path=_Waypoints([[2.0, 5.0], [22.0, 5.0]]), grid=grid,
                           params=params)  # fmt: skip
    me = AgentState("a", np.array([6.0, 5.0]), np.array([1.0, 0.0]), 0.3, 1.0,
                    np.array([22.0, 5.0]))  # fmt: skip
    peers = Neighbours(("b",), np.array([peer]), np.array([v_peer]), np.array([0.3]),
                       np.zeros(1))  # fmt: skip
    out: np.ndarray = ctrl.command(me, peers, 0.0)
    return out


class _Waypoints:
    def __init__(self, pts: list[list[float]]) -> None:
        self.waypoints = np.array(pts, dtype=float)


def test_steer_only_keeps_the_speed_that_the_peers_field_took() -> None:
    # a peer at rest just ahead, a little to the left, 0.31 m of gap: its gap repulsion points
    # back against the heading; without steer_only it slows the agent to about 0.84 m/s, with
    # it the agent keeps its full speed and only turns away (right, -y)
    base = {"anticipate": False, "safety_filter": False}
    slowed = _command({**base, "steer_only": False}, [6.9, 5.1], [0.0, 0.0])
    kept = _command({**base, "steer_only": True}, [6.9, 5.1], [0.0, 0.0])
    assert np.hypot(*slowed) < 0.9
    np.testing.assert_allclose(np.hypot(*kept), 1.0, atol=1e-9)
    assert kept[1] < -0.1 and kept[0] > slowed[0]


def test_near_a_wall_the_field_slows_as_before() -> None:
    # the same peer with a wall 0.3 m beside the agent: within steer_only_clearance (1 m) the
    # opposing part of the field is kept, as without steer_only (a door: the streams take turns)
    walled = _wall_above()
    base = {"anticipate": False, "safety_filter": False}
    near = _command({**base, "steer_only": True}, [6.9, 5.1], [0.0, 0.0], walled)
    literal = _command({**base, "steer_only": False}, [6.9, 5.1], [0.0, 0.0], walled)
    np.testing.assert_allclose(near, literal, atol=1e-12)
    assert np.hypot(*near) < 0.95
    everywhere = _command(
        {**base, "steer_only": True, "steer_only_clearance": 0.0}, [6.9, 5.1], [0.0, 0.0], walled
    )
    np.testing.assert_allclose(np.hypot(*everywhere), 1.0, atol=1e-9)
