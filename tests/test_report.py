"""The run folder: report.json keys and semantics, trajectories.csv, summary table."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid
from swarm.results.folder import write_run_folder
from swarm.results.record import AgentOutcome, RunRecord, driven_lengths
from swarm.results.report import load_report, report_dict, summary_table

TOP_KEYS: dict[str, type | tuple[type, ...]] = {
    "scenario": str,
    "controller": str,
    "transport": str,
    "seed": int,
    "sim_time": float,
    "wall_time": float,
    "success": bool,
    "arrived": int,
    "total": int,
    "collisions": dict,
    "min_separation": (float, type(None)),
    "makespan": (float, type(None)),
    "agents": list,
}
AGENT_KEYS: dict[str, type | tuple[type, ...]] = {
    "id": str,
    "pid": (int, type(None)),
    "arrived": bool,
    "time_to_goal": (float, type(None)),
    "path_length": float,
    "planned_length": (float, type(None)),
    "collisions": int,
    "status": str,
}


def _record(**changes: object) -> RunRecord:
    """Three agents over 11 broadcasts at 10 Hz: a1 drives 5 m east and arrives, a2 drives 3 m
    north after spawning at 1 s and arrives, a3 is killed on purpose while standing still."""
    t = np.linspace(0.0, 1.0, 11)
    rows = []
    for k, tk in enumerate(t):
        rows.append((tk, 0, 1.0 + 5.0 * tk, 1.0, 5.0, 0.0))
        rows.append((tk + 1.0, 1, 6.0, 1.0 + 3.0 * tk, 0.0, 3.0))
        if k < 4:
            rows.append((tk, 2, 3.0, 4.0, 0.0, 0.0))
    record = RunRecord(
        scenario="synthetic",
        controller="dipole-flow",
        transport="zenoh",
        seed=7,
        mode="lockstep",
        sim_time=2.1,
        wall_time=3.5,
        agents=[
            AgentOutcome(
                "a1",
                pid=101,
                status="arrived",
                time_to_goal=1.0,
                spawn_time=0.0,
                planned_length=4.0,
            ),
            AgentOutcome(
                "a2",
                pid=102,
                status="arrived",
                time_to_goal=1.0,
                spawn_time=1.0,
                planned_length=3.0,
                path_length=3.3,
            ),
            AgentOutcome("a3", pid=103, status="failed", spawn_time=0.0, reason="fail_at 0.3 s"),
        ],
        min_separation=0.42,
        trajectories=np.array(rows, dtype=np.float64),
        agent_ids=["a1", "a2", "a3"],
        planned_paths={"a1": np.array([[1.0, 1.0], [5.0, 1.0]])},
        extra={"collision_points": np.array([[2.0, 2.0]]), "note": object()},
    )
    for key, value in changes.items():
        setattr(record, key, value)
    return record


def test_report_json_has_every_contract_key_with_its_type(tmp_path: Path) -> None:
    out = write_run_folder(tmp_path / "run", _record(), None, plot=False)
    data = json.loads((out / "report.json").read_text())
    for key, kind in TOP_KEYS.items():
        assert key in data, key
        assert isinstance(data[key], kind), (key, data[key])
    assert set(data["collisions"]) >= {"agent_agent", "agent_obstacle"}
    assert all(isinstance(v, int) for v in data["collisions"].values())
    assert len(data["agents"]) == 3
    for agent in data["agents"]:
        for key, kind in AGENT_KEYS.items():
            assert key in agent, key
            assert isinstance(agent[key], kind), (key, agent[key])
    assert data["seed"] == 7 and data["transport"] == "zenoh" and data["mode"] == "lockstep"
    assert load_report(out) == data
    assert load_report(out / "report.json") == data


def test_values_and_extras() -> None:
    data = report_dict(_record())
    assert (data["arrived"], data["total"]) == (2, 3)
    assert data["min_separation"] == pytest.approx(0.42)
    assert data["makespan"] == pytest.approx(2.0)  # a2: spawned at 1 s, 1 s to its goal
    assert data["mean_time_to_goal"] == pytest.approx(1.0)
    a1, a2, a3 = data["agents"]
    assert a1["path_length"] == pytest.approx(5.0)  # from the trajectory: the world gave none
    assert a2["path_length"] == pytest.approx(3.3)  # the world's own value wins
    assert a1["path_ratio"] == pytest.approx(5.0 / 4.0)
    assert data["path_ratio"] == pytest.approx((5.0 / 4.0 + 3.3 / 3.0) / 2)
    assert a3["time_to_goal"] is None and a3["arrived"] is False and a3["status"] == "failed"
    assert data["reasons"] == {"a3": "fail_at 0.3 s"}
    assert data["statuses"] == {"arrived": 2, "failed": 1}
    assert data["extra"]["collision_points"] == [[2.0, 2.0]]
    assert "note" not in data["extra"]  # not serialisable: left out, not a crash


def test_a_failed_on_purpose_agent_does_not_spoil_success() -> None:
    assert report_dict(_record())["success"] is True


def test_a_collision_spoils_success() -> None:
    assert report_dict(_record(collisions_agent_agent=1))["success"] is False
    assert report_dict(_record(collisions_agent_obstacle=2))["success"] is False


@pytest.mark.parametrize("status", ["timeout", "lost", "no_path", "refused", "running"])
def test_an_agent_that_did_not_arrive_spoils_success(status: str) -> None:
    record = _record()
    record.agents[1].status = status  # type: ignore[assignment]
    data = report_dict(record)
    assert data["success"] is False
    assert data["arrived"] == 1
    assert data["makespan"] == pytest.approx(1.0)  # only a1 arrived


def test_nulls_for_what_was_never_measured(tmp_path: Path) -> None:
    record = RunRecord("empty", "flow", "inproc", 0, "lockstep")
    out = write_run_folder(tmp_path, record, None, plot=False)
    text = (out / "report.json").read_text()
    assert "Infinity" not in text and "NaN" not in text
    data = json.loads(text)
    assert data["min_separation"] is None  # fewer than two agents ever
    assert data["makespan"] is None and data["mean_time_to_goal"] is None
    assert data["success"] is True and data["total"] == 0
    lines = (out / "trajectories.csv").read_text().splitlines()
    assert lines == ["t,id,x,y,vx,vy"]


def test_trajectories_csv(tmp_path: Path) -> None:
    record = _record()
    out = write_run_folder(tmp_path, record, None, plot=False)
    with (out / "trajectories.csv").open() as fh:
        rows = list(csv.reader(fh))
    assert rows[0] == ["t", "id", "x", "y", "vx", "vy"]
    assert len(rows) - 1 == len(record.trajectories) == 11 + 11 + 4
    assert {r[1] for r in rows[1:]} == {"a1", "a2", "a3"}
    times = [float(r[0]) for r in rows[1:]]
    assert times == sorted(times)
    last_a1 = [r for r in rows[1:] if r[1] == "a1"][-1]
    assert [float(v) for v in last_a1[2:]] == pytest.approx([6.0, 1.0, 5.0, 0.0])


def test_driven_lengths_ignore_row_order() -> None:
    record = _record()
    shuffled = _record(trajectories=np.random.default_rng(0).permutation(record.trajectories))
    lengths = driven_lengths(shuffled)
    assert lengths == pytest.approx({"a1": 5.0, "a2": 3.0, "a3": 0.0})


def test_plot_is_written_with_the_folder(tmp_path: Path) -> None:
    grid = OccupancyGrid(np.zeros((60, 80), dtype=bool), resolution=0.1)
    out = write_run_folder(tmp_path / "run", _record(), grid)
    png = out / "trajectories.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_summary_table_from_record_and_from_report(tmp_path: Path) -> None:
    from rich.console import Console

    for source in (_record(), report_dict(_record())):
        console = Console(record=True, width=140)
        console.print(summary_table(source))
        text = console.export_text()
        assert "a1" in text and "a3" in text and "failed" in text
        assert "arrived 2/3" in text and "success" in text


def test_load_report_errors_name_the_file(tmp_path: Path) -> None:
    with pytest.raises(InputError, match=r"report\.json"):
        load_report(tmp_path)
    (tmp_path / "report.json").write_text("[1, 2]")
    with pytest.raises(InputError, match="not a JSON object"):
        load_report(tmp_path)
