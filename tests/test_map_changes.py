"""A world that changes: map edits (core, wire, scenario, physics) and the paper's replanning
rule, with the door-closing scenario run as real processes."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm.agent.replan import MapFollower
from swarm.core.edits import MapEdit, apply_edit, check_edit, edit_cells, parse_rect
from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid
from swarm.planning.replan import corridor_touched, remaining_path, segment_rect_distance
from swarm.scenario.loader import load_scenario
from swarm.scenario.spec import Scenario
from swarm.wire import messages as m
from world.edits import MapEditor
from world.physics import World

ROOT = Path(__file__).resolve().parents[1]
DOOR = ROOT / "scenarios" / "door_closes.toml"


def _grid(w: int = 20, h: int = 10, res: float = 0.5) -> OccupancyGrid:
    return OccupancyGrid(np.zeros((h, w), dtype=bool), res, (0.0, 0.0), "test")


# ------------------------------------------------------------------------- edits (core)
def test_an_edit_blocks_the_cells_its_rectangle_overlaps_and_removals_go_first() -> None:
    g = _grid()
    edit = MapEdit(add=((1.2, 0.5, 2.0, 1.01),), remove=((1.0, 0.0, 1.5, 0.5),))
    out = apply_edit(g, edit)
    assert edit_cells(g, (1.2, 0.5, 2.0, 1.01)) == (2, 1, 4, 3)
    assert np.argwhere(out.occupied).tolist() == [[1, 2], [1, 3], [2, 2], [2, 3]]
    back = apply_edit(out, MapEdit(remove=((1.0, 0.5, 2.0, 1.5),)))
    assert not back.occupied.any()
    assert not g.occupied.any()  # the grid is never edited in place


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (MapEdit(), "adds and removes nothing"),
        (MapEdit(add=((1.0, 1.0, 1.0, 2.0),)), "is empty"),
        (MapEdit(add=((8.0, 1.0, 11.0, 2.0),)), "outside the map, which spans x 0..10"),
        (MapEdit(remove=((-1.0, 1.0, 1.0, 2.0),)), "outside the map"),
        (MapEdit(add=((math.nan, 1.0, 1.0, 2.0),)), "NaN or infinite"),
    ],
)
def test_bad_edits_are_refused_with_the_reason(edit: MapEdit, message: str) -> None:
    why = check_edit(_grid(), edit)
    assert why is not None and message in why, why
    with pytest.raises(ValueError, match=message.split(",")[0]):
        apply_edit(_grid(), edit)


def test_parse_rect_says_how_to_write_one() -> None:
    assert parse_rect("1, 2,3,4.5") == (1.0, 2.0, 3.0, 4.5)
    for bad in ("1,2,3", "a,b,c,d", "1,2,3,4,5"):
        with pytest.raises(ValueError, match="X0,Y0,X1,Y1"):
            parse_rect(bad)


# ------------------------------------------------------------------------- corridor rule
coord = st.floats(-5, 5, allow_nan=False)


@given(coord, coord, coord, coord, coord, coord, st.floats(0.1, 3), st.floats(0.1, 3))
def test_segment_rectangle_distance_matches_dense_sampling(
    ax: float, ay: float, bx: float, by: float, x0: float, y0: float, w: float, h: float
) -> None:
    rect = (x0, y0, x0 + w, y0 + h)
    d = segment_rect_distance((ax, ay), (bx, by), rect)
    t = np.linspace(0.0, 1.0, 4001)[:, None]
    pts = np.array([ax, ay]) + t * (np.array([bx, by]) - np.array([ax, ay]))
    dx = np.maximum(np.maximum(rect[0] - pts[:, 0], pts[:, 0] - rect[2]), 0.0)
    dy = np.maximum(np.maximum(rect[1] - pts[:, 1], pts[:, 1] - rect[3]), 0.0)
    sampled = float(np.min(np.hypot(dx, dy)))
    step = math.hypot(bx - ax, by - ay) / 4000
    assert d <= sampled + 1e-9 and d >= sampled - step - 1e-9


def test_only_what_is_left_of_the_path_counts() -> None:
    path = np.array([[0.0, 0.0], [10.0, 0.0], [10.0, 10.0]])
    rest = remaining_path(path, (10.0, 3.0))  # on the second segment
    assert rest.tolist() == [[10.0, 3.0], [10.0, 10.0]]
    behind = [(4.0, -0.5, 5.0, 0.5)]  # on the first segment, already driven
    assert corridor_touched(path, behind, 0.4)
    assert not corridor_touched(rest, behind, 0.4)
    assert corridor_touched(rest, [(10.35, 6.0, 11.0, 7.0)], 0.4)  # 0.35 m from the path
    assert not corridor_touched(rest, [(10.45, 6.0, 11.0, 7.0)], 0.4)


def test_the_follower_applies_the_next_version_ignores_old_ones_and_fetches_after_a_gap() -> None:
    f = MapFollower(_grid(), 0, 0.3)
    add = np.array([[1.0, 1.0, 2.0, 2.0]])
    none = np.zeros((0, 4))
    assert isinstance(f.take(m.MapChange(1, 0.0, add, none)), MapEdit)
    assert f.version == 1 and f.grid.occupied.sum() == 4
    assert f.take(m.MapChange(1, 0.0, add, none)) == "stale"  # repeated
    assert f.take(m.MapChange(3, 0.0, add, none)) == "fetch"  # version 2 was lost
    assert f.take(m.MapChange(2, 0.0, none, none, full=True)) == "fetch"
    assert f.version == 1 and f.ignored == 1


def test_map_change_messages_round_trip_and_bad_ones_are_refused() -> None:
    c = m.MapChange(4, 2.5, np.array([[1.0, 2.0, 3.0, 4.0]]), np.zeros((0, 4)))
    d = m.decode(m.encode(c))
    assert isinstance(d, m.MapChange) and d.version == 4 and d.edit == c.edit
    raw = m.encode(m.EditRequest.of(MapEdit(remove=((0.0, 0.0, 1.0, 1.0),)), "me"))
    e = m.decode(raw)
    assert isinstance(e, m.EditRequest) and e.edit.remove == ((0.0, 0.0, 1.0, 1.0),)
    import msgpack

    bad = msgpack.unpackb(m.encode(c))
    bad["add"] = bad["add"][:-8]
    with pytest.raises(m.MessageError, match="not K x 4"):
        m.decode(msgpack.packb(bad))
    bad = msgpack.unpackb(m.encode(c))
    bad["version"] = 0
    with pytest.raises(m.MessageError, match="version 0"):
        m.decode(msgpack.packb(bad))


# ------------------------------------------------------------------------- scenario
def test_the_scenario_reads_map_changes_in_time_order() -> None:
    sc = load_scenario(DOOR)
    assert [c.at for c in sc.map_changes] == [1.0, 1.5]
    assert sc.map_changes[1].edit.add == ((8.2, 2.0, 8.4, 3.2),)


@pytest.mark.parametrize(
    ("table", "message"),
    [
        ("at = 1.0\n", "map_changes[0]: changes nothing"),
        ("at = -1\nadd = [[1, 1, 2, 2]]\n", "map_changes[0].at: must be simulated seconds >= 0"),
        ("at = 1\nadd = [[1, 1, 2]]\n", "map_changes[0].add[0]: must be four numbers"),
        ("at = 1\nremove = [[2, 1, 1, 2]]\n", "map_changes[0].remove[0]: rectangle"),
        ("at = 1\nadd = [[1, 1, 99, 2]]\n", "map_changes[0]: rectangle (1.0, 1.0, 99.0, 2.0)"),
        ("at = 1\nadd = [[1, 1, 2, 2]]\nwhen = 3\n", "map_changes[0].when: unknown key"),
    ],
)
def test_a_bad_map_change_is_refused_with_file_and_field(
    tmp_path: Path, table: str, message: str
) -> None:
    text = DOOR.read_text().replace('"../maps/', f'"{ROOT}/maps/')
    bad = tmp_path / "bad.toml"
    bad.write_text(text.split("[[map_changes]]")[0] + "[[map_changes]]\n" + table)
    with pytest.raises(InputError) as err:
        load_scenario(bad)
    assert str(bad) in str(err.value) and message in str(err.value), str(err.value)


# ------------------------------------------------------------------------- world
def test_a_new_wall_is_a_real_obstacle_and_a_removed_one_is_gone() -> None:
    g = _grid()
    w = World(g, dt=0.01)
    w.add_agent("a", (1.0, 2.5), 0.3, 1.0)
    editor = MapEditor(w)
    got = editor.live(MapEdit(add=((3.0, 0.0, 3.5, 5.0),)), 0.0, "test")
    assert isinstance(got, m.MapChange) and got.version == 1 and editor.version == 1
    for _ in range(60):  # drive into the new wall
        w.set_command("a", (1.0, 0.0))
        w.step(10)
    assert w.state().positions[0, 0] < 3.0 - 0.3 + 0.01
    assert w.collisions["agent_obstacle"] == 1
    editor.live(MapEdit(remove=((3.0, 0.0, 3.5, 5.0),)), 6.0, "test")
    for _ in range(30):
        w.set_command("a", (1.0, 0.0))
        w.step(10)
    assert w.state().positions[0, 0] > 4.0


def test_a_change_never_puts_a_wall_through_a_body() -> None:
    from swarm.scenario.spec import MapChangeSpec

    w = World(_grid(), dt=0.01)
    w.add_agent("a", (3.2, 2.5), 0.3, 1.0)
    wall = MapEdit(add=((3.0, 0.0, 3.5, 5.0),))
    editor = MapEditor(w, [MapChangeSpec(0.5, wall, "map_changes[0]")])
    why = editor.live(wall, 0.0, "test")
    assert isinstance(why, str) and "body a at (3.20, 2.50) is in the way" in why
    assert editor.due(1.0) == [] and editor.version == 0  # the scheduled one waits
    w.add_agent("b", (8.0, 2.5), 0.3, 1.0)
    for _ in range(40):  # a drives away
        w.set_command("a", (-1.0, 0.0))
        w.step(10)
    changes = editor.due(5.0)
    assert [c.version for c in changes] == [1] and w.grid.occupied.sum() == 10
    assert editor.log[0]["scheduled"] == 0.5 and editor.log[0]["time"] == 5.0


# ------------------------------------------------------------------------- real processes
def _run(sc: Scenario, tmp_path: Path) -> dict[str, Any]:
    from swarm.runtime.run import run_scenario

    out = tmp_path / "run"
    run_scenario(sc, out=out, progress=False)
    rep: dict[str, Any] = json.loads((out / "report.json").read_text())
    return rep


def test_a_door_closing_in_front_of_three_agents_all_replan_through_the_other(
    tmp_path: Path,
) -> None:
    rep = _run(load_scenario(DOOR), tmp_path)
    agents = {a["id"]: a for a in rep["agents"]}
    assert {a["status"] for a in agents.values()} == {"arrived"}, agents
    assert rep["collisions"]["agent_agent"] == 0 and rep["collisions"]["agent_obstacle"] == 0
    # One replan each: the door; the far box (map version 1) cost none.
    assert {i: a["replans"] for i, a in agents.items()} == {"a1": 1, "a2": 1, "a3": 1}
    assert rep["extra"]["map_version"] == 2
    for i in agents:  # the operator is told: each agent's log says why and what it planned
        text = (tmp_path / "run" / "logs" / f"{i}.log").read_text()
        assert "map version 2: a new obstacle cuts the path; replanned" in text, text
    for i, path in rep["extra"]["planned_paths"].items():  # the last plan: through door B
        p = np.array(path)
        k = int(np.argmin(np.abs(p[:, 0] - 8.3)))
        crossing = np.interp(8.3, p[:, 0], p[:, 1]) if np.all(np.diff(p[:, 0]) > 0) else p[k, 1]
        assert 7.4 < crossing < 8.6, (i, path)


def test_an_obstacle_far_from_every_path_costs_no_replan(tmp_path: Path) -> None:
    text = DOOR.read_text().replace('"../maps/', f'"{ROOT}/maps/')
    far = tmp_path / "far_box.toml"
    far.write_text(text.rsplit("[[map_changes]]", 1)[0])  # the far box only
    sc = load_scenario(far)
    assert len(sc.map_changes) == 1
    rep = _run(sc, tmp_path)
    assert {a["status"] for a in rep["agents"]} == {"arrived"}
    assert [a["replans"] for a in rep["agents"]] == [0, 0, 0]
    assert rep["extra"]["map_version"] == 1


class _Reply:
    def __init__(self, payload: bytes) -> None:
        self.payload = payload

    def poll(self) -> list[bytes]:
        return [self.payload]


def test_after_a_lost_change_the_agent_fetches_the_map_and_replans_on_it() -> None:
    from swarm.agent.replan import PathKeeper

    g = _grid()
    wall = MapEdit(add=((4.5, 0.0, 5.5, 3.5),))  # leaves a gap at the top
    current = apply_edit(apply_edit(g, MapEdit(add=((8.0, 4.0, 8.5, 4.5),))), wall)
    fetched: list[int] = []
    plans: list[tuple[float, bool]] = []

    def fetch() -> _Reply:
        fetched.append(1)
        return _Reply(m.encode(m.MapData.from_grid(current, 2)))

    keeper = PathKeeper(
        MapFollower(g, 0, 0.3),
        lambda path, grid: ("controller", grid),
        lambda path, seconds, replan: plans.append((path.length, replan)),
        fetch,
        (9.0, 1.0),
    )
    assert keeper.first((1.0, 1.0)) == "" and plans == [(8.0, False)]
    change = m.MapChange(2, 1.0, np.array(wall.add), np.zeros((0, 4)))  # version 1 was lost
    keeper.follow([change], (2.0, 1.0))  # a gap: ask for the map
    assert fetched == [1] and keeper.follower.version == 0
    keeper.follow([], (2.0, 1.0))  # the reply: the current map, replanned around the wall
    assert keeper.follower.version == 2 and len(plans) == 2 and plans[1][1] is True
    assert (
        plans[1][0] > 8.5 and keeper.replans == 1 and keeper.controller[1] is keeper.follower.grid
    )
    keeper.follow([change], (2.0, 1.0))  # stale now
    assert keeper.follower.ignored == 1 and len(plans) == 2


def test_swarm_edit_refuses_bad_options_before_sending_anything(
    capsys: pytest.CaptureFixture[str],
) -> None:
    from swarm.cli import main

    for argv, words in (
        (["--name", "a/b", "--add", "1,1,2,2"], "argument --name: --name 'a/b' is not valid"),
        (["--add", "1,2,3"], "--add: '1,2,3' has 3 numbers"),
        (["--add", "2,1,1,2"], "--add: '2,1,1,2' is empty"),
        ([], "nothing to change"),
        (["--map", "maps/open.png", "--add", "1,1,2,2"], "either --map or --add/--remove"),
    ):
        assert main(["edit", *argv]) == 2, argv
        err = capsys.readouterr().err
        assert words in err, err
