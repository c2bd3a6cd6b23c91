"""``swarm bench random``: the seeded cases and one tiny run of every controller."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from swarm.bench.random import run_case, summarise
from swarm.bench.random_cases import arena_side, random_case, straight_times
from swarm.cli import main as cli_main


@pytest.mark.parametrize("field", ["open", "cluttered"])
def test_cases_are_seeded_crossings_with_room_between_robots(field: str) -> None:
    a, b = random_case(field, 8, 3), random_case(field, 8, 3)
    assert [(x.start, x.goal) for x in a.agents] == [(x.start, x.goal) for x in b.agents]
    assert [x.start for x in random_case(field, 8, 4).agents] != [x.start for x in a.agents]
    side = arena_side(8)
    starts = np.array([x.start for x in a.agents])
    goals = np.array([x.goal for x in a.agents])
    for pts in (starts, goals):
        d = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
        np.fill_diagonal(d, np.inf)
        assert d.min() >= 4 * 0.3 + 0.3 - 1e-9
    assert np.all(np.hypot(*(goals - starts).T) >= side / 2)
    grid = a.load_grid()
    assert grid.inflate(0.3).is_free(starts).all() and grid.inflate(0.3).is_free(goals).all()
    blocked = grid.occupied.mean()
    assert (blocked > 0.02) if field == "cluttered" else (blocked == 0)
    assert all(t >= side / 2 for t in straight_times(a).values())


@pytest.mark.timeout(300)
def test_every_controller_on_one_case(tmp_path: Path) -> None:
    rows = [run_case(("open", 4, 0, c)) for c in ("dipole-flow", "orca-accel", "orca-ideal")]
    for r in rows:
        assert r["arrived"] == 4 and r["success"], r
        assert len(r["extra_time"]) == 4 and min(r["extra_time"]) > -5.0
        assert all(0.97 <= x < 1.5 for x in r["path_ratio"])  # arrival is 0.1 m from the goal
    summary = summarise(rows)
    assert [s["controller"] for s in summary] == ["dipole-flow", "orca-accel", "orca-ideal"]
    assert all(s["success"] == 1.0 and s["collision_rate"] == 0.0 for s in summary)
    out = tmp_path / "r.json"
    code = cli_main(["bench", "random", "--agents", "4", "--cases", "1", "--fields", "open",
                     "--controllers", "orca-ideal", "--json", str(out)])  # fmt: skip
    assert code == 0
    doc = json.loads(out.read_text())
    assert doc["summary"][0]["controller"] == "orca-ideal" and out.with_suffix(".png").is_file()


def test_param_reaches_the_world_controller_and_a_bad_one_is_refused(tmp_path: Path) -> None:
    # --param is for ablations: the same case with the pass-on-the-right turned off drives
    # differently, and a key no World controller has is refused before any run (exit 2)
    base = run_case(("open", 4, 1, "dipole-flow"))
    off = run_case(("open", 4, 1, "dipole-flow", {"pass_on_right": False, "conflict_gate": False}))
    assert base["path_ratio"] != off["path_ratio"]
    code = cli_main(["bench", "random", "--agents", "4", "--cases", "1", "--fields", "open",
                     "--controllers", "dipole-flow", "--param", "no_such_key=1",
                     "--json", str(tmp_path / "r.json")])  # fmt: skip
    assert code == 2 and not (tmp_path / "r.json").exists()
