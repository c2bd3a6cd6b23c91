"""The scenario loader: every bundled scenario validates; bad files give errors naming the file,
the field and the fix; the group generators put agents where the docs say."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from swarm.core.errors import InputError
from swarm.planning.thetastar import ThetaStar
from swarm.scenario.groups import circle_positions, swap_positions
from swarm.scenario.loader import load_scenario
from swarm.scenario.overrides import apply_overrides, scenario_with
from swarm.scenario.spec import AgentSpec

ROOT = Path(__file__).resolve().parents[1]
BUNDLED = sorted((ROOT / "scenarios").glob("*.toml"))


# ----------------------------------------------------------------------------- bundled suite


def test_the_suite_is_there() -> None:
    names = {p.stem for p in BUNDLED}
    assert {"paper_fig2", "headon_corridor", "circle8", "circle16", "circle32", "doorway"} <= names


@pytest.mark.parametrize("path", BUNDLED, ids=[p.stem for p in BUNDLED])
def test_bundled_scenario_validates_and_every_goal_is_reachable(path: Path) -> None:
    scenario = load_scenario(path)  # includes the start/goal-in-free-space check
    assert scenario.name
    assert scenario.map_file.is_file()
    grid = scenario.load_grid()
    assert scenario.load_grid() is grid  # cached
    ids = [a.id for a in scenario.agents]
    assert len(set(ids)) == len(ids)
    planners: dict[float, ThetaStar] = {}
    for a in scenario.agents:
        planner = planners.setdefault(a.radius, ThetaStar(grid, a.radius))
        path_ = planner.plan(a.start, a.goal)  # raises NoPathError when unreachable
        straight = math.dist(a.start, a.goal)
        assert path_.length >= straight - 1e-9
        # Enough simulated time to drive the planned path at full speed after spawning.
        assert a.spawn_at + path_.length / a.max_speed < scenario.world.time_limit


def test_paper_fig2_is_the_three_agent_experiment() -> None:
    scenario = load_scenario(ROOT / "scenarios" / "paper_fig2.toml")
    assert [a.id for a in scenario.agents] == ["a1", "a2", "a3"]
    assert scenario.resolution == 0.1


def test_warehouse_needs_the_subdivision() -> None:
    """At 1 m/cell the one-cell aisles are closed for any radius > 0; subdivide = 5 opens them."""
    scenario = load_scenario(ROOT / "scenarios" / "warehouse20.toml")
    assert len(scenario.agents) >= 20
    assert scenario.subdivide == 5
    from swarm.scenario.loader import check_positions

    with pytest.raises(InputError, match=r"agents\[\d+\]\.(start|goal)"):
        check_positions(scenario_with(scenario, subdivide=1))


# ------------------------------------------------------------------------------ fixtures


def _write_map(folder: Path) -> Path:
    """A 10 m x 5 m map at 0.1 m/cell: free, with a blocked square [4, 6] x [1, 3] m."""
    occ = np.zeros((50, 100), dtype=bool)
    occ[10:30, 40:60] = True  # world frame, row 0 at the bottom
    img = np.where(np.flipud(occ), 0, 255).astype(np.uint8)
    path = folder / "room.png"
    Image.fromarray(img, mode="L").save(path)
    return path


def _scenario(tmp_path: Path, body: str, *, header: str | None = None) -> Path:
    _write_map(tmp_path)
    if header is None:
        header = '[map]\nfile = "room.png"\nresolution = 0.1\n'
    path = tmp_path / "case.toml"
    path.write_text(header + "\n" + body, encoding="utf-8")
    return path


AGENT = "[[agents]]\nstart = [1.0, 1.0]\ngoal = [9.0, 4.0]\n"


def _error(tmp_path: Path, body: str, **kw: str) -> str:
    path = _scenario(tmp_path, body, **kw)
    with pytest.raises(InputError) as info:
        load_scenario(path)
    message = str(info.value)
    assert "case.toml" in message  # every error names the file
    return message


# --------------------------------------------------------------------------- good files


def test_defaults_and_relative_map(tmp_path: Path) -> None:
    scenario = load_scenario(_scenario(tmp_path, AGENT))
    assert scenario.name == "case"  # file stem
    assert scenario.map_file == (tmp_path / "room.png").resolve()
    assert scenario.world.mode == "lockstep" and scenario.world.rate == 20.0
    assert scenario.controller.name == "dipole-flow" and scenario.controller.params == {}
    (a,) = scenario.agents
    assert a == AgentSpec(id="a1", start=(1.0, 1.0), goal=(9.0, 4.0))
    grid = scenario.load_grid()
    assert (grid.width, grid.height, grid.resolution) == (100, 50, 0.1)


def test_empty_agent_list_is_valid(tmp_path: Path) -> None:
    header = 'name = "waiting"\n[map]\nfile = "room.png"\nresolution = 0.1\n'
    scenario = load_scenario(_scenario(tmp_path, "", header=header))
    assert scenario.agents == ()
    assert scenario.name == "waiting"


def test_every_field_is_read(tmp_path: Path) -> None:
    body = """
[world]
dt = 0.02
rate = 10
time_limit = 30
mode = "realtime"
realtime_factor = 2.0
overload_grace = 4.5
[controller]
name = "dipole-flow"
k1 = 2
pass_on_right = false
[network]
delay_ms = 20
jitter_ms = 5
loss = 0.1
[[agents]]
id = "x"
start = [1.0, 4.0]
goal = [9.0, 4.0]
radius = 0.25
max_speed = 0.5
spawn_at = 1.0
fail_at = 3.5
"""
    header = 'name = "all"\n[map]\nfile = "room.png"\nresolution = 0.1\n'
    scenario = load_scenario(_scenario(tmp_path, body, header=header))
    assert scenario.name == "all"
    assert scenario.world.dt == 0.02 and scenario.world.mode == "realtime"
    assert scenario.world.realtime_factor == 2.0 and scenario.world.overload_grace == 4.5
    assert scenario.controller.name == "dipole-flow"
    assert scenario.controller.params == {"k1": 2.0, "pass_on_right": False}
    assert scenario.network.delay_ms == 20 and scenario.network.loss == 0.1
    (a,) = scenario.agents
    assert (a.id, a.radius, a.max_speed, a.spawn_at, a.fail_at) == ("x", 0.25, 0.5, 1.0, 3.5)


def test_default_ids_count_explicit_agents_first_then_groups(tmp_path: Path) -> None:
    body = """
[[groups]]
kind = "line"
count = 2
starts = [[1.0, 4.5], [3.0, 4.5]]
goals = [[7.0, 4.5], [9.0, 4.5]]
[[agents]]
start = [1.0, 0.5]
goal = [9.0, 0.5]
[[agents]]
id = "named"
start = [1.0, 3.5]
goal = [9.0, 3.5]
"""
    scenario = load_scenario(_scenario(tmp_path, body))
    assert [a.id for a in scenario.agents] == ["a1", "named", "a3", "a4"]
    assert [a.start for a in scenario.agents[2:]] == [(1.0, 4.5), (3.0, 4.5)]
    assert [a.goal for a in scenario.agents[2:]] == [(7.0, 4.5), (9.0, 4.5)]


# ----------------------------------------------------------------------------- the errors


@pytest.mark.parametrize(
    ("body", "field", "hint"),
    [
        ("[[agents]]\nstrat = [1.0, 1.0]\ngoal = [9.0, 4.0]\n", "agents[0].strat", "'start'"),
        (
            AGENT * 2 + "[[agents]]\nstart = [1, 4]\ngoal = [9, 4]\nradious = 0.2\n",
            "agents[2].radious",
            "'radius'",
        ),
        ("[wrld]\ndt = 0.01\n", "wrld", "'world'"),
        ("[world]\ntime_limt = 10\n", "world.time_limt", "'time_limit'"),
        ("[network]\ndelay = 10\n", "network.delay", "'delay_ms'"),
        (
            AGENT + "[[groups]]\nkind = 'circle'\ncount = 2\ncenter = [2.0, 4.0]\nradius = 1.0\n"
            "agent_radus = 0.2\n",
            "groups[0].agent_radus",
            "'agent_radius'",
        ),
    ],
)
def test_unknown_key_names_field_and_suggests(
    tmp_path: Path, body: str, field: str, hint: str
) -> None:
    message = _error(tmp_path, body)
    assert f"{field}: unknown key" in message
    assert "did you mean" in message and hint in message


def test_unknown_map_key(tmp_path: Path) -> None:
    message = _error(tmp_path, AGENT, header='[map]\nfile = "room.png"\nresolutoin = 0.1\n')
    assert "map.resolutoin" in message and "'resolution'" in message


@pytest.mark.parametrize(
    ("body", "field", "fix"),
    [
        ("[world]\ndt = -0.01\n", "world.dt", "seconds > 0"),
        ("[world]\nrate = 0\n", "world.rate", "Hz > 0"),
        ("[world]\noverload_grace = -1\n", "world.overload_grace", "seconds >= 0"),
        ("[world]\noverload_grace = inf\n", "world.overload_grace", "must be finite"),
        ("[world]\ndt = 'fast'\n", "world.dt", "must be seconds > 0"),
        ("[world]\nmode = 'lockstop'\n", "world.mode", "did you mean 'lockstep'"),
        ("[network]\nloss = 1.5\n", "network.loss", "probability in [0, 1]"),
        ("[network]\njitter_ms = -1\n", "network.jitter_ms", ">= 0"),
        ("[controller]\nk1 = 'big'\n", "controller.k1", "numbers or booleans"),
        (
            "[[agents]]\nstart = [1, 1]\ngoal = [9, 4]\nradius = -0.3\n",
            "agents[0].radius",
            "metres > 0",
        ),
        (
            "[[agents]]\nstart = [1, 1]\ngoal = [9, 4]\nspawn_at = 5\nfail_at = 2\n",
            "agents[0].fail_at",
            "later than spawn_at",
        ),
        ("[[agents]]\nstart = [1, 1]\ngoal = [1, 1]\n", "agents[0].goal", "move the goal"),
        ("[[agents]]\nstart = [1, 1, 0]\ngoal = [9, 4]\n", "agents[0].start", "[x, y]"),
        ("[[agents]]\ngoal = [9, 4]\n", "agents[0].start", "add start"),
        (
            '[[agents]]\nid = "r"\nstart = [1, 1]\ngoal = [9, 4]\n'
            '[[agents]]\nid = "r"\nstart = [1, 4]\ngoal = [9, 1]\n',
            "agents[1].id",
            "unique id",
        ),
        (
            "[[agents]]\nstart = [1, 1]\ngoal = [9, 4]\n[[agents]]\nstart = [1.3, 1.2]\n"
            "goal = [9, 1]\n",
            "agents[1].start",
            "apart",
        ),
        (
            "[[agents]]\nstart = [1, 1]\ngoal = [9, 4]\n[[agents]]\nstart = [1, 4]\n"
            "goal = [9.2, 4.1]\n",
            "agents[1].goal",
            "apart",
        ),
        ("[agents]\nstart = [1, 1]\n", "agents", "[[agents]]"),
        ("[[groups]]\nkind = 'cirle'\ncount = 3\n", "groups[0].kind", "did you mean 'circle'"),
        (
            "[[groups]]\nkind = 'circle'\ncount = 0\ncenter = [5, 2]\nradius = 1\n",
            "groups[0].count",
            "integer",
        ),
        (
            "[[groups]]\nkind = 'circle'\ncount = 40\ncenter = [2, 2]\nradius = 1.0\n",
            "groups[0].radius",
            "use radius >=",
        ),
    ],
)
def test_bad_value_names_field_and_fix(tmp_path: Path, body: str, field: str, fix: str) -> None:
    message = _error(tmp_path, body)
    assert field in message
    assert fix in message


def test_toml_syntax_error_names_the_line(tmp_path: Path) -> None:
    message = _error(tmp_path, "[world]\ndt = = 0.1\n")
    assert "line 6" in message  # 3 header lines, a blank one, [world], then the bad line


def test_missing_map_file_names_map_file(tmp_path: Path) -> None:
    message = _error(tmp_path, AGENT, header='[map]\nfile = "nowhere.png"\nresolution = 0.1\n')
    assert "map.file" in message and "nowhere.png" in message
    assert "relative to the scenario file" in message


def test_missing_map_table(tmp_path: Path) -> None:
    message = _error(tmp_path, AGENT, header="")
    assert "map" in message and "add a [map] table" in message


def test_resolution_with_a_ros_yaml_is_an_error(tmp_path: Path) -> None:
    (tmp_path / "m.yaml").write_text("image: room.png\nresolution: 0.1\norigin: [0, 0, 0]\n")
    message = _error(tmp_path, AGENT, header='[map]\nfile = "m.yaml"\nresolution = 0.1\n')
    assert "map.resolution" in message and "drop map.resolution" in message


@pytest.mark.parametrize(
    ("agent", "field", "what"),
    [
        ("start = [5.0, 2.0]\ngoal = [9.0, 4.0]", "agents[0].start", "inside an obstacle"),
        ("start = [1.0, 1.0]\ngoal = [6.1, 2.0]", "agents[0].goal", "inside an obstacle"),
        ("start = [1.0, 1.0]\ngoal = [12.0, 2.0]", "agents[0].goal", "outside the map"),
        ("start = [0.1, 1.0]\ngoal = [9.0, 4.0]", "agents[0].start", "closer than"),
    ],
)
def test_start_or_goal_blocked_after_inflation(
    tmp_path: Path, agent: str, field: str, what: str
) -> None:
    message = _error(tmp_path, f"[[agents]]\n{agent}\n")
    assert field in message and what in message
    assert "nearest free point" in message


def test_group_agent_in_obstacle_names_the_group(tmp_path: Path) -> None:
    body = "[[groups]]\nkind = 'circle'\ncount = 4\ncenter = [5.0, 2.0]\nradius = 0.8\n"
    message = _error(tmp_path, body)
    assert "groups[0]" in message and "inside an obstacle" in message


def test_check_map_false_skips_the_map(tmp_path: Path) -> None:
    path = _scenario(tmp_path, "[[agents]]\nstart = [5.0, 2.0]\ngoal = [9.0, 4.0]\n")
    scenario = load_scenario(path, check_map=False)
    assert scenario.agents[0].start == (5.0, 2.0)


# --------------------------------------------------------------------------- generators


@pytest.mark.parametrize(("count", "phase"), [(1, 0.0), (7, 0.0), (16, 0.3)])
def test_circle_generator_geometry(count: int, phase: float) -> None:
    centre = (12.0, 10.0)
    starts, goals = circle_positions(count, centre, 8.0, phase)
    c = np.asarray(centre)
    np.testing.assert_allclose(np.linalg.norm(starts - c, axis=1), 8.0)
    np.testing.assert_allclose(goals, 2 * c - starts)  # antipodal
    angles = np.arctan2(starts[:, 1] - c[1], starts[:, 0] - c[0])
    np.testing.assert_allclose(angles[0], phase, atol=1e-12)
    if count > 1:
        steps = np.mod(np.diff(angles), 2 * np.pi)
        np.testing.assert_allclose(steps, 2 * np.pi / count)  # evenly spaced, counter-clockwise


def test_circle_group_in_a_file(tmp_path: Path) -> None:
    body = (
        "[[groups]]\nkind = 'circle'\ncount = 6\ncenter = [2.0, 2.5]\nradius = 1.5\n"
        "agent_radius = 0.2\nmax_speed = 0.7\n"
    )
    scenario = load_scenario(_scenario(tmp_path, body))
    assert [a.id for a in scenario.agents] == [f"a{k}" for k in range(1, 7)]
    assert all(a.radius == 0.2 and a.max_speed == 0.7 for a in scenario.agents)
    starts = np.array([a.start for a in scenario.agents])
    gap = np.linalg.norm(starts[1] - starts[0])
    assert gap == pytest.approx(2 * 1.5 * math.sin(math.pi / 6))


def test_swap_generator_keeps_queue_order() -> None:
    starts, goals = swap_positions((2.0, 1.0), (8.0, 1.0), 3, 0.8)
    np.testing.assert_allclose(starts[:3, 0], [2.0, 1.2, 0.4])  # queue behind a
    np.testing.assert_allclose(starts[3:, 0], [8.0, 8.8, 9.6])  # queue behind b
    np.testing.assert_allclose(goals[:3, 0], [9.6, 8.8, 8.0])  # front agent -> deepest slot
    np.testing.assert_allclose(goals[3:, 0], [0.4, 1.2, 2.0])
    np.testing.assert_allclose(starts[:, 1], 1.0)
    # Every agent of a queue drives the same distance, so the queue moves as a block.
    np.testing.assert_allclose(np.linalg.norm(goals - starts, axis=1), 6.0 + 2 * 0.8)


def test_swap_spacing_must_fit_the_agents(tmp_path: Path) -> None:
    body = "[[groups]]\nkind = 'swap'\nends = [[2.0, 4.0], [8.0, 4.0]]\ncount = 2\nspacing = 0.5\n"
    message = _error(tmp_path, body)
    assert "groups[0].spacing" in message and "2*agent_radius" in message


def test_line_group_with_one_agent_uses_the_midpoint(tmp_path: Path) -> None:
    body = (
        "[[groups]]\nkind = 'line'\ncount = 1\nstarts = [[1.0, 4.0], [3.0, 4.0]]\n"
        "goals = [[7.0, 4.0], [9.0, 4.0]]\n"
    )
    (a,) = load_scenario(_scenario(tmp_path, body)).agents
    assert a.start == (2.0, 4.0) and a.goal == (8.0, 4.0)


# ---------------------------------------------------------------------- helpers and extras


def test_subdivide_keeps_geometry(tmp_path: Path) -> None:
    header = '[map]\nfile = "room.png"\nresolution = 0.1\nsubdivide = 2\n'
    scenario = load_scenario(_scenario(tmp_path, AGENT, header=header))
    fine = scenario.load_grid()
    assert (fine.width, fine.height, fine.resolution) == (200, 100, 0.05)
    coarse = scenario_with(scenario, subdivide=1).load_grid()
    assert fine.extent == pytest.approx(coarse.extent)
    assert fine.occupied.mean() == pytest.approx(coarse.occupied.mean())
    assert coarse.subdivide(1) is coarse


def test_apply_overrides(tmp_path: Path) -> None:
    scenario = load_scenario(_scenario(tmp_path, "[controller]\nk1 = 3\n" + AGENT))
    same = apply_overrides(scenario)
    assert same == scenario
    new = apply_overrides(scenario, controller="flow", mode="realtime", delay_ms=10, loss=0.2)
    assert new.controller.name == "flow" and new.controller.params == {}
    assert new.world.mode == "realtime"
    assert (new.network.delay_ms, new.network.loss) == (10.0, 0.2)
    assert new.load_grid() is scenario.load_grid()  # same map: cache shared
    with pytest.raises(InputError, match=r"--net-loss.*\[0, 1\]"):
        apply_overrides(scenario, loss=2.0)
    with pytest.raises(InputError, match=r"--mode.*lockstep"):
        apply_overrides(scenario, mode="fast")


@pytest.mark.parametrize(
    ("table", "field"),
    [
        ('name = "dipole-flo"', r"controller\.name: unknown controller 'dipole-flo'.*dipole-flow"),
        ("rhoo = 2", r"controller\.rhoo: unknown parameter 'rhoo'.*did you mean 'rho'"),
        ("rho = -1", r"controller\.rho"),
        ('name = "flow"\nrho = 1', r"controller\.rho: unknown parameter 'rho' for .*'flow'"),
    ],
)
def test_a_bad_controller_table_is_refused_at_load(tmp_path: Path, table: str, field: str) -> None:
    # refused here, with the file and the key, not later in every agent process
    path = _scenario(tmp_path, f"[controller]\n{table}\n" + AGENT)
    with pytest.raises(InputError, match=field) as err:
        load_scenario(path)
    assert str(path) in str(err.value)


def test_an_unknown_controller_override_is_refused(tmp_path: Path) -> None:
    scenario = load_scenario(_scenario(tmp_path, AGENT))
    with pytest.raises(InputError, match=r"--controller: unknown controller 'orc'.*'orca'"):
        apply_overrides(scenario, controller="orc")
