"""replay.html: its data (decimation, positions, statuses) and that the page is self-contained."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from swarm.core.grid import OccupancyGrid
from swarm.results.record import AgentOutcome, RunRecord
from swarm.results.replay import replay_data, write_replay


def _record(n_agents: int = 3, seconds: float = 20.0, rate: float = 20.0) -> RunRecord:
    """Agents on circles, one arrived at 10 s, one lost at 5 s, one spawned late at 2 s."""
    rows = []
    ids = [f"a{k + 1}" for k in range(n_agents)]
    for tick in range(int(seconds * rate) + 1):
        t = tick / rate
        for k in range(n_agents):
            if k == 2 and t < 2.0:
                continue
            x = 5.0 + 2.0 * np.cos(0.3 * t + k)
            y = 5.0 + 2.0 * np.sin(0.3 * t + k)
            rows.append([t, k, x, y, 0.1, 0.2])
    agents = [
        AgentOutcome("a1", status="arrived", spawn_time=0.0, end_time=10.0, time_to_goal=10.0),
        AgentOutcome("a2", status="lost", spawn_time=0.0, end_time=5.0, reason="gone"),
    ]
    agents += [AgentOutcome(i, status="timeout", spawn_time=2.0, end_time=seconds)
               for i in ids[2:]]  # fmt: skip
    return RunRecord(
        scenario="circle </script> test", controller="dipole-flow", transport="inproc", seed=0,
        mode="lockstep", sim_time=seconds, agents=agents, trajectories=np.array(rows),
        agent_ids=ids, planned_paths={"a1": np.array([[1.0, 1.0], [9.0, 9.0]])},
        extra={"radii": {i: 0.25 for i in ids}, "goals": {"a1": [9.0, 9.0]},
               "contacts": [{"kind": "agent_agent", "t": 3.0, "x": 4.0, "y": 4.5}]},
    )  # fmt: skip


def _decoded(agent: dict[str, object], scale: float) -> np.ndarray:
    return np.column_stack(
        [np.cumsum(agent["x"]) / scale, np.cumsum(agent["y"]) / scale]  # type: ignore[arg-type]
    )


def test_positions_round_trip_to_a_centimetre_at_the_frame_times() -> None:
    rec = _record()
    data = replay_data(rec, None)
    assert data["dt"] == pytest.approx(0.1)  # 20 Hz broadcasts -> 10 frames per second
    assert data["frames"] == 201
    a3 = data["agents"][2]
    assert a3["first"] == 20  # spawned at 2.0 s
    got = _decoded(a3, data["scale"])
    t = data["t0"] + data["dt"] * (a3["first"] + np.arange(len(got)))
    want = np.column_stack([5 + 2 * np.cos(0.3 * t + 2), 5 + 2 * np.sin(0.3 * t + 2)])
    assert np.max(np.abs(got - want)) <= 0.005 + 1e-9
    assert [s[1] for s in data["agents"][0]["status"]] == ["running", "arrived"]
    assert data["agents"][0]["status"][1][0] == pytest.approx(10.0)
    assert data["agents"][1]["status"][1] == [5.0, "lost"]
    assert data["contacts"] == [[3.0, 4.0, 4.5, "agent_agent"]]
    assert data["agents"][0]["path"] == [[1.0, 1.0], [9.0, 9.0]]


def test_long_runs_are_decimated_to_the_sample_budget() -> None:
    rec = _record(n_agents=10, seconds=120.0)
    data = replay_data(rec, None, max_samples=2000)
    assert data["frames"] * 10 <= 2000 + 10
    assert data["dt"] == pytest.approx(120.0 * 10 / 2000)
    # every agent's samples fit the frames
    for a in data["agents"]:
        assert a["first"] + len(a["x"]) <= data["frames"]


def test_the_page_is_one_self_contained_file(tmp_path: Path) -> None:
    occ = np.zeros((100, 100), dtype=bool)
    occ[40:60, 40:60] = True
    grid = OccupancyGrid(occ, resolution=0.1)
    page = write_replay(tmp_path / "replay.html", _record(), grid).read_text()
    assert page.count("<script") == 3  # error hook, data, code: all inline
    assert not re.search(r"<script[^>]+src=|<link[^>]+href=|https?://", page)
    assert "{{" not in page  # every placeholder filled
    # the scenario name cannot end the data script early
    blob = page.split('id="swarm-data">', 1)[1].split("</script>", 1)[0]
    data = json.loads(blob)
    assert data["title"].startswith("circle </script> test")
    assert data["map"]["png"].startswith("data:image/png;base64,")
    assert data["bounds"] == [0.0, 0.0, 10.0, 10.0]
