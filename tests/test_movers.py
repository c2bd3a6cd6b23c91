"""People and other non-cooperative movers: the scenario table, the world driving them, the
contact kind, and how an agent accounts for a body that yields to no one."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from swarm.control.movers import inverse_bound, noncooperative_radii
from swarm.control.safety import closing_speed_bound
from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid
from swarm.scenario.loader import load_scenario
from swarm.scenario.spec import MoverSpec
from world.movers import Movers
from world.physics import World

ROOT = Path(__file__).resolve().parents[1]
PEOPLE = ROOT / "scenarios" / "people_crossing.toml"


def _grid() -> OccupancyGrid:
    return OccupancyGrid(np.zeros((40, 40), dtype=bool), 0.5, (0.0, 0.0), "test")


def test_the_scenario_reads_movers() -> None:
    sc = load_scenario(PEOPLE)
    assert [(mv.id, mv.speed, mv.loop) for mv in sc.movers] == [
        ("walker1", 1.0, True),
        ("walker2", 0.8, True),
    ]
    assert sc.movers[0].path == ((10.0, 3.0), (10.0, 21.0))


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ('id = "a1"\npath = [[1, 1], [2, 2]]\n', "movers[0].id: id 'a1' is already used"),
        ("path = [[1, 1]]\n", "movers[0].path: must be a list of at least two points"),
        ("path = [[1, 1], [1, 1]]\n", "movers[0].path: two consecutive points are equal"),
        ("path = [[1, 1], [2, 2]]\nspeed = 0\n", "movers[0].speed: must be m/s > 0"),
        ("path = [[1, 1], [2, 2]]\nloop = 1\n", "movers[0].loop: must be true or false"),
        ("path = [[1, 1], [30, 2]]\n", "movers[0].path[1]: point (30, 2) is outside the map"),
        ("path = [[1, 1], [2, 2]]\nwalks = 1\n", "movers[0].walks: unknown key"),
    ],
)
def test_a_bad_mover_is_refused_with_file_and_field(
    tmp_path: Path, table: str, message: str
) -> None:
    text = PEOPLE.read_text().replace('"../maps/', f'"{ROOT}/maps/')
    bad = tmp_path / "bad.toml"
    bad.write_text(text.split("[[movers]]")[0] + "[[movers]]\n" + table)
    with pytest.raises(InputError) as err:
        load_scenario(bad)
    assert str(bad) in str(err.value) and message in str(err.value), str(err.value)


def test_the_world_walks_a_mover_back_and_forth_and_counts_agent_mover_contacts() -> None:
    w = World(_grid(), dt=0.01)
    spec = MoverSpec("p", ((2.0, 10.0), (16.0, 10.0)), 0.3, 1.0, loop=True)
    movers = Movers([spec])
    assert movers.spawn_due(w, 0.0) == ["p"]
    w.add_agent("a", (9.0, 10.0), 0.3, 1.0)  # stands in the way, driving nowhere
    xs = []
    for _ in range(20 * 40):  # 40 s at 20 Hz
        ids, vel = movers.commands(w, 0.05)
        w.set_commands([*ids, "a"], np.vstack([vel, [[0.0, 0.0]]]))
        w.step(5)
        xs.append(float(w.state().positions[0, 0]))
    assert max(xs) > 15.5 and xs[-1] < 15.0  # reached the far end and turned back
    assert w.collisions["agent_mover"] >= 1 and w.collisions["agent_agent"] == 0
    assert w.agent_collisions("a") == w.collisions["agent_mover"]


def test_a_mover_that_does_not_loop_stops_at_its_end() -> None:
    w = World(_grid(), dt=0.01)
    movers = Movers([MoverSpec("p", ((2.0, 2.0), (6.0, 2.0)), 0.3, 1.0)])
    movers.spawn_due(w, 0.0)
    for _ in range(200):
        ids, vel = movers.commands(w, 0.05)
        if ids:
            w.set_commands(ids, vel)
        w.step(5)
    p = w.state().positions[0]
    assert abs(p[0] - 6.0) < 0.1 and w.is_parked("p")


def test_a_person_gets_the_radius_that_makes_the_reciprocal_bound_the_noncooperative_one() -> None:
    me, r = np.array([0.0, 0.0]), 0.3
    peers = np.array([[1.2, 0.0], [0.0, 3.0], [-3.0, 0.0]])
    vel = np.array([[-1.0, 0.0], [1.0, 0.0], [0.0, 0.0]])  # approaching, crossing, standing
    radii = np.full(3, 0.3)
    a, t, m = 2.5, 0.05, 0.04
    movers = np.array([True, True, False])
    out = noncooperative_radii(me, r, peers, vel, radii, movers, accel=a, period=t, margin=m)
    assert out[2] == 0.3  # a robot keeps its radius
    dist = np.hypot(*peers.T)
    reciprocal = closing_speed_bound(0.5 * (dist - r - out - m), a, t)
    gap = dist - r - radii
    n = peers / dist[:, None]
    wanted = closing_speed_bound(gap - m, a, t) + np.einsum("ij,ij->i", n, vel)
    assert out[0] > 0.3  # the approaching person looks larger ...
    assert reciprocal[0] == pytest.approx(wanted[0])  # ... exactly as much as its approach needs
    # the crossing person far away: the reciprocal bound is the stricter one, kept
    assert out[1] == 0.3 and reciprocal[1] <= wanted[1]
    s = np.array([-1.0, 0.0, 0.5, 3.0])
    assert inverse_bound(closing_speed_bound(s, a, t), a, np.full(4, t)) == pytest.approx(s)


def test_people_crossing_lanes_as_processes_no_contact(tmp_path: Path) -> None:
    from swarm.runtime.run import run_scenario

    run_scenario(load_scenario(PEOPLE), out=tmp_path / "run", progress=False)
    rep = json.loads((tmp_path / "run" / "report.json").read_text())
    assert {a["status"] for a in rep["agents"]} == {"arrived"}
    assert rep["collisions"] == {"agent_agent": 0, "agent_obstacle": 0, "agent_mover": 0}
    assert rep["extra"]["movers"] == ["walker1", "walker2"]
    ids = set(np.loadtxt(tmp_path / "run" / "trajectories.csv", delimiter=",", skiprows=1,
                         usecols=1, dtype=str))  # fmt: skip
    assert {"walker1", "walker2"} <= ids  # broadcast and recorded with the agents
