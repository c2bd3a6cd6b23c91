"""Replanning around robots parked in the way (swarm.agent.parked, swarm.planning.around).

A wall with two doors; a robot parks on its goal in the near door, the only short way of a
robot that starts later. Without the replan the second robot waits behind the first until the
time limit; with it, it goes round through the far door.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from swarm.agent.parked import ParkedWatch, polyline_distance
from swarm.core.grid import OccupancyGrid
from swarm.planning.around import plan_around, stamp_discs
from swarm.planning.thetastar import NoPathError, ThetaStar
from swarm.runtime.inproc import run_inproc
from swarm.scenario.spec import AgentSpec, ControllerSpec, WorldSpec, make_scenario
from swarm.wire.messages import FLAG_ACTIVE, FLAG_PARKED

RES = 0.1


def _two_doors() -> OccupancyGrid:
    """12 m x 8 m; a wall x in [5.8, 6.2] with a near door y in [3.4, 4.6] and a far one y in
    [6.4, 7.6]."""
    occ = np.zeros((80, 120), dtype=bool)
    occ[:, 58:62] = True
    occ[34:46, 58:62] = False
    occ[64:76, 58:62] = False
    return OccupancyGrid(occ, RES, (0.0, 0.0), "<two doors>")


def test_stamped_disc_blocks_every_cell_it_meets() -> None:
    grid = OccupancyGrid(np.zeros((20, 20), dtype=bool), RES)
    occ = stamp_discs(grid, [(1.0, 1.0, 0.3)]).occupied
    assert occ[10, 10] and occ[10, 12] and not occ[10, 13]  # cell 12 meets x = 1.3 - 0.1
    assert not occ[13, 13]  # its corner (1.3, 1.3) is 0.42 m away
    assert not grid.occupied.any()  # a copy


def test_plan_around_takes_the_far_door_and_steps_off_the_disc() -> None:
    grid = _two_doors()
    direct = ThetaStar(grid, 0.3).plan((4.0, 4.0), (10.0, 4.0))
    assert direct.length < 6.5  # through the near door
    parked = (6.0, 4.0, 0.3)
    start = (5.2, 4.0)  # 0.8 m from the parked robot: inside its inflated disc on the grid
    path = plan_around(grid, 0.3, start, (10.0, 4.0), [parked])
    assert path.waypoints[0].tolist() == list(start)
    assert path.waypoints[:, 1].max() > 6.3  # through the far door
    d = polyline_distance(np.array([parked[:2]]), path.waypoints[1:])
    assert d[0] >= 0.6 - 1e-9  # both radii from the parked robot's centre
    # 0.31 m from the door's corner (5.8, 3.4): clear, but in a cell the exact whole-cell
    # inflation blocks (its square is 0.28 m from the wall's)
    corner = (5.8 - 0.31 / 2**0.5, 3.4 + 0.31 / 2**0.5)
    assert not ThetaStar(grid, 0.3).inflated.is_free(np.array(corner))
    assert plan_around(grid, 0.3, corner, (10.0, 4.0), [parked]).waypoints[:, 1].max() > 6.3
    with pytest.raises(NoPathError):
        plan_around(grid, 0.3, start, (10.0, 4.0), [parked, (6.0, 7.0, 0.3)])


def test_watch_looks_only_when_stuck_and_only_at_parked_robots_at_rest() -> None:
    watch = ParkedWatch(0.3, 0.1, stuck_time=3.0, stuck_progress=0.3)
    rest = np.array([[5.2, 4.0], [10.0, 4.0]])
    peers = SimpleNamespace(
        ids=["p", "q", "r"],
        positions=np.array([[6.0, 4.0], [6.5, 4.1], [8.0, 7.0]]),
        velocities=np.zeros((3, 2)),
        radii=np.full(3, 0.3),
        flags=np.array([FLAG_PARKED, FLAG_ACTIVE, FLAG_PARKED], dtype=np.uint8),
    )
    assert watch.blocking(0.0, (5.2, 4.0), rest, peers) == {}
    assert watch.blocking(2.9, (5.2, 4.0), rest, peers) == {}  # not stuck long enough
    # q is running (it may leave), r is parked far from the path
    assert watch.blocking(3.1, (5.2, 4.0), rest, peers) == {"p": (6.0, 4.0, 0.3)}
    assert watch.blocking(3.2, (5.2, 4.0), rest, peers) == {}  # once per window
    watch.discs["p"] = (6.0, 4.0, 0.3)
    assert watch.moved(peers) == []
    peers.positions = peers.positions + np.array([[0.2, 0.0], [0, 0], [0, 0]])
    assert watch.moved(peers) == ["p"] and watch.discs == {}


def test_a_robot_parked_in_the_near_door_is_gone_round() -> None:
    agents = [
        AgentSpec("parker", (3.0, 2.0), (6.0, 4.0)),  # parks in the near door
        AgentSpec("late", (2.0, 4.0), (10.0, 4.0), spawn_at=6.0),
    ]
    sc = make_scenario(
        "two-doors",
        _two_doors(),
        agents,
        world=WorldSpec(time_limit=60.0),
        controller=ControllerSpec("dipole-flow"),
    )
    rec = run_inproc(sc)
    out = {a.id: a for a in rec.agents}
    assert out["parker"].status == "arrived"
    assert out["late"].status == "arrived", out["late"].reason
    assert out["late"].replans >= 1
    assert rec.collisions_agent_agent == 0 and rec.collisions_agent_obstacle == 0
    assert rec.trajectories[rec.trajectories[:, 1] == rec.agent_ids.index("late"), 3].max() > 6.3
