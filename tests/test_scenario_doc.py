"""docs/scenarios.md cannot drift from the loader: each of its tables lists exactly the keys the
loader accepts in that table, the defaults it states are what the loader fills in, and every
TOML example on the page loads."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import ROOT

from swarm.scenario import changes, loader, movers
from swarm.scenario.groups import _GROUP_COMMON, GROUP_KEYS
from swarm.scenario.loader import load_scenario

DOC = ROOT / "docs" / "scenarios.md"
ROW = re.compile(r"^\| `([a-z_<>]+(?:\.[a-z_<>]+)?)` \| ([^|]*) \| ([^|]*) \| ([^|]*) \|")


def _rows() -> dict[str, tuple[str, str, str]]:
    """``key -> (type, unit, default)`` of every table row on the page."""
    out: dict[str, tuple[str, str, str]] = {}
    for line in DOC.read_text().splitlines():
        if (mt := ROW.match(line)) is not None:
            key = mt.group(1)
            assert key not in out, f"{key} documented twice"
            out[key] = (mt.group(2).strip(), mt.group(3).strip(), mt.group(4).strip())
    return out


def _section(rows: dict[str, tuple[str, str, str]], prefix: str) -> set[str]:
    if prefix == "":
        return {k for k in rows if "." not in k}
    return {k.split(".", 1)[1] for k in rows if k.startswith(prefix + ".")}


def test_every_table_lists_exactly_the_keys_the_loader_accepts() -> None:
    rows = _rows()
    assert _section(rows, "") == set(loader._TOP_KEYS)
    assert _section(rows, "map") == set(loader._MAP_KEYS)
    assert _section(rows, "world") == set(loader._WORLD_KEYS)
    assert _section(rows, "network") == set(loader._NETWORK_KEYS)
    assert _section(rows, "agents") == set(loader._AGENT_KEYS)
    assert _section(rows, "controller") == {"name", "<param>"}
    assert _section(rows, "map_changes") == set(changes._KEYS)
    assert _section(rows, "movers") == set(movers._KEYS)
    assert _section(rows, "groups") == set(_GROUP_COMMON)
    for kind, keys in GROUP_KEYS.items():
        assert _section(rows, kind) == set(keys) - set(_GROUP_COMMON), kind
    for key, (typ, unit, default) in rows.items():
        assert typ and unit and default, f"{key}: type, unit and default must all be stated"


def _default(rows: dict[str, tuple[str, str, str]], key: str) -> float | str:
    text = rows[key][2]
    try:
        return float(text)
    except ValueError:
        return text


def test_the_stated_defaults_are_what_the_loader_fills_in(tmp_path: Path) -> None:
    rows = _rows()
    sc = tmp_path / "min.toml"
    sc.write_text(
        f'[map]\nfile = "{ROOT / "maps" / "open.png"}"\nresolution = 0.1\n'
        "[[agents]]\nstart = [2.0, 2.0]\ngoal = [6.0, 2.0]\n"
        '[[groups]]\nkind = "circle"\ncount = 2\ncenter = [12.0, 12.0]\nradius = 4.0\n'
        '[[groups]]\nkind = "swap"\ncount = 2\nends = [[4.0, 20.0], [20.0, 20.0]]\n'
    )
    s = load_scenario(sc)
    assert s.name == "min" and rows["name"][2] == "the file's stem"
    for key in loader._WORLD_KEYS:
        if key not in ("tile_size", "near_size"):
            assert _default(rows, f"world.{key}") == getattr(s.world, key), key
    assert _default(rows, "world.tile_size") == "none" and s.world.tile_size is None
    assert _default(rows, "world.near_size") == "none" and s.world.near_size is None
    for key in loader._NETWORK_KEYS:
        assert _default(rows, f"network.{key}") == getattr(s.network, key), key
    assert _default(rows, "controller.name") == s.controller.name
    assert _default(rows, "map.subdivide") == "automatic" and s.subdivide is None
    assert s.load_grid().resolution == 0.1  # 0.1 m cells for 0.3 m robots: factor 1
    single, *circle, q1, q2, _b1, _b2 = s.agents
    assert single.id == "a1" and rows["agents.id"][2].startswith("`a<k>`")
    for key in ("radius", "max_speed", "spawn_at"):
        assert _default(rows, f"agents.{key}") == getattr(single, key), key
    assert _default(rows, "agents.fail_at") == "none" and single.fail_at is None
    assert _default(rows, "groups.agent_radius") == circle[0].radius
    assert _default(rows, "groups.max_speed") == circle[0].max_speed
    assert _default(rows, "groups.spawn_at") == circle[0].spawn_at
    assert _default(rows, "circle.phase") == 0.0 and circle[0].start == pytest.approx((16.0, 12))
    assert rows["swap.spacing"][2] == "2 x agent_radius + 0.2"
    radius = _default(rows, "groups.agent_radius")
    assert isinstance(radius, float)
    assert q1.start[0] - q2.start[0] == pytest.approx(2 * radius + 0.2)  # the queue behind A


def test_every_example_on_the_page_loads(tmp_path: Path) -> None:
    blocks = re.findall(r"```toml\n(.*?)```", DOC.read_text(), flags=re.S)
    assert len(blocks) >= 2
    for k, text in enumerate(blocks):
        sc = tmp_path / f"example{k}.toml"
        sc.write_text(text.replace('"../maps/', f'"{ROOT / "maps"}/'))
        assert load_scenario(sc).agents, k
