"""Coarse grids just work: the automatic subdivision (``swarm.core.grid.auto_subdivision``) and
the MovingAI room map at 0.5 m per cell with robots of radius 0.2 m."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from runtime_cases import outcome

from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid, auto_subdivision, subdivision_matters
from swarm.scenario.loader import check_positions, load_scenario
from swarm.scenario.overrides import scenario_with

ROOT = Path(__file__).resolve().parent.parent
ROOM = ROOT / "maps" / "room-32-32-4.map"
SCEN = ROOT / "maps" / "room-32-32-4-random-1.scen"


def test_factor_keeps_the_over_approximation_within_a_tenth_of_the_radius() -> None:
    assert auto_subdivision(0.1, 240 * 240, 0.3) == 1  # the project's maps stay as they are
    assert auto_subdivision(0.5, 32 * 32, 0.2) == 25  # 2 cm cells for a 0.2 m robot
    assert auto_subdivision(0.5, 32 * 32, 0.0) == 1
    for res, r in ((0.5, 0.2), (1.0, 0.3), (0.3, 0.25), (2.0, 0.3)):
        k = auto_subdivision(res, 100, r)
        assert res / k <= 0.1 * r + 1e-12 < res / (k - 1)  # the smallest factor that does it
    # bounded in memory: a big coarse map gets the largest factor within the cell budget
    k = auto_subdivision(0.5, 400 * 400, 0.2, max_cells=1_000_000)
    assert 400 * 400 * k * k <= 1_000_000 < 400 * 400 * (k + 1) ** 2


def test_a_straight_wall_costs_at_most_a_tenth_of_the_radius() -> None:
    # a one-cell door (0.5 m) in a wall, robot radius 0.2 m: on the coarse grid every cell
    # touching the wall is blocked, so the door is closed; on the subdivided one the free band
    # in the door is 0.5 - 2 r minus at most 2 x 10 % of r
    occ = np.zeros((9, 9), dtype=bool)
    occ[:, 4] = True
    occ[4, 4] = False  # the door
    coarse = OccupancyGrid(occ, 0.5)
    r = 0.2
    assert coarse.inflate(r).occupied[:, 4].all()
    fine = coarse.subdivide(auto_subdivision(0.5, occ.size, r))
    inf = fine.inflate(r)
    column = inf.occupied[:, round(4.5 * 0.5 / fine.resolution)]  # the door's centre line
    free_band = (~column).sum() * fine.resolution
    assert 0.5 - 2 * r - 2 * 0.1 * r - 1e-9 <= free_band <= 0.5 - 2 * r + 1e-9


def test_subdivision_only_where_it_opens_something() -> None:
    # An open hall of 0.2 m cells with 0.3 m robots: the cells are coarse for the radius, but a
    # finer grid joins nothing and frees no start: the hall stays as it is (60 x 40 m at 0.05 m
    # would be a million cells to inflate and plan on in every agent).
    hall = np.zeros((200, 300), dtype=bool)
    hall[[0, -1], :] = True
    hall[:, [0, -1]] = True
    grid = OccupancyGrid(hall, 0.2)
    k = auto_subdivision(0.2, hall.size, 0.3)
    assert k > 1 and not subdivision_matters(grid, k, 0.3, [(4.0, 13.25), (56.0, 26.75)])
    # The same hall split by a wall with a door of three cells (0.6 m) for robots of radius
    # 0.22 m: the whole cells close it (its middle cell is 0.2 m from the wall), 4 cm cells
    # leave a lane.
    split = hall.copy()
    split[:, 150] = True
    split[99:102, 150] = False
    assert OccupancyGrid(split, 0.2).inflate(0.22).occupied[:, 150].all()
    assert subdivision_matters(OccupancyGrid(split, 0.2), 5, 0.22)
    # A door too narrow for the robot at any resolution, and a wall without one: nothing opens.
    assert not subdivision_matters(OccupancyGrid(split, 0.2), 5, 0.31)
    split[99:102, 150] = True
    assert not subdivision_matters(OccupancyGrid(split, 0.2), 5, 0.22)
    # A start in a cell that touches the wall, but clear of it by more than the radius.
    assert subdivision_matters(grid, 4, 0.3, [(0.2 + 0.31, 20.0)])
    assert not subdivision_matters(grid, 4, 0.3, [(0.2 + 0.29, 20.0)])  # blocked either way


def _room_scenario(tmp_path: Path, n: int, subdivide: str = "") -> Path:
    """The first ``n`` agents of MovingAI's ``room-32-32-4-random-1.scen`` at 0.5 m per cell
    (cell centres; the scen counts rows from the top), radius 0.2 m."""
    rows = [line.split("\t") for line in SCEN.read_text().splitlines()[1:] if line.strip()]
    h = 32
    lines = [f'name = "room-{n}"', "[map]", f'file = "{ROOM}"', "resolution = 0.5", subdivide,
             "[world]", "time_limit = 120"]  # fmt: skip
    for k, row in enumerate(rows[:n]):
        sx, sy, gx, gy = (int(v) for v in row[4:8])
        start = (0.5 * (sx + 0.5), 0.5 * (h - sy - 0.5))
        goal = (0.5 * (gx + 0.5), 0.5 * (h - gy - 0.5))
        lines += ["[[agents]]", f'id = "a{k}"', f"start = [{start[0]}, {start[1]}]",
                  f"goal = [{goal[0]}, {goal[1]}]", "radius = 0.2"]  # fmt: skip
    path = tmp_path / "room.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def test_room_map_is_refused_without_subdivision_and_accepted_with_it(tmp_path: Path) -> None:
    with pytest.raises(InputError, match="closer than the agent's radius"):
        load_scenario(_room_scenario(tmp_path, 10, "subdivide = 1"))
    scenario = load_scenario(_room_scenario(tmp_path, 10))
    assert scenario.subdivide is None and scenario.load_grid().resolution == pytest.approx(0.02)
    check_positions(scenario)
    assert scenario_with(scenario, subdivide=1).load_grid().resolution == 0.5  # the override


@pytest.mark.timeout(600)
def test_ten_agents_cross_the_room_map_without_contact(tmp_path: Path) -> None:
    scenario = load_scenario(_room_scenario(tmp_path, 10))
    res = outcome(scenario)
    assert (res.arrived, res.agent_agent, res.agent_obstacle) == (10, 0, 0)


def test_the_grid_cache_follows_the_points_that_decide_the_subdivision(tmp_path: Path) -> None:
    # A hall of 0.2 m cells with 0.3 m robots: a start 0.35 m from the wall is blocked on the
    # whole cells, free on the subdivided grid, so the first scenario is subdivided; the same
    # map with the start in the open is not, and must not inherit the first one's grid.
    from dataclasses import replace

    from PIL import Image

    occ = np.zeros((40, 60), dtype=bool)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    Image.fromarray(np.where(occ, 0, 255).astype(np.uint8)).save(tmp_path / "hall.png")
    (tmp_path / "s.toml").write_text(
        'name = "near-wall"\n[map]\nfile = "hall.png"\nresolution = 0.2\n'
        '[[agents]]\nid = "a"\nstart = [0.55, 4.0]\ngoal = [6.0, 4.0]\nradius = 0.3\n'
    )
    near = load_scenario(tmp_path / "s.toml")
    assert near.load_grid().resolution < 0.2
    open_start = scenario_with(near, agents=(replace(near.agents[0], start=(3.0, 4.0)),))
    assert open_start.load_grid().resolution == 0.2
