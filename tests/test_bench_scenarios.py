"""``swarm bench scenarios``: a tiny real run (inproc runtime) gives every metric with sane
values; the seeded start perturbation and the deadlock metric on hand-made inputs."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest

from swarm.bench.scenarios import (
    START_JITTER,
    combine,
    deadlocked_agents,
    perturbed_scenario,
    run_bench,
)
from swarm.results.record import AgentOutcome, RunRecord
from swarm.scenario.loader import load_scenario

ROOT = Path(__file__).resolve().parent.parent
HEADON = str(ROOT / "scenarios/headon_corridor.toml")
KEYS = {
    "scenario", "controller", "transport", "seed", "arrived", "total", "agent_agent",
    "agent_obstacle", "min_separation", "makespan", "mean_time_to_goal", "path_ratio",
    "deadlocks", "deadlocked", "sim_time", "wall_time", "statuses", "success", "file",
    "bench_wall",
}  # fmt: skip


def test_seed_moves_every_start_by_at_most_the_jitter_and_is_deterministic() -> None:
    sc = load_scenario(ROOT / "scenarios/circle8.toml")
    a = perturbed_scenario(sc, 1, "dipole-flow")
    b = perturbed_scenario(sc, 1, "dipole-flow")
    c = perturbed_scenario(sc, 2, "orca")
    assert [x.start for x in a.agents] == [x.start for x in b.agents]
    moves = [math.dist(x.start, y.start) for x, y in zip(sc.agents, a.agents, strict=True)]
    assert all(0 < d <= START_JITTER for d in moves)
    assert [x.start for x in a.agents] != [x.start for x in c.agents]
    assert c.controller.name == "orca" and c.controller.params["seed"] == 2
    assert [x.goal for x in a.agents] == [x.goal for x in sc.agents]


def _record(stall: bool) -> RunRecord:
    """One agent driving along x at 1 m/s for 30 s; with ``stall`` it stands still 10-22 s."""
    t = np.arange(0.0, 30.0, 0.05)
    x = np.where(t < 10, t, np.where(t < 22, 10.0, t - 12.0)) if stall else t
    traj = np.column_stack([t, np.zeros_like(t), x, np.zeros_like(t), np.ones_like(t), 0 * t])
    return RunRecord(
        "s", "c", "inproc", 0, "lockstep", sim_time=30.0,
        agents=[AgentOutcome("a1", status="timeout")], trajectories=traj, agent_ids=["a1"],
        planned_paths={"a1": np.array([[0.0, 0.0], [40.0, 0.0]])},
    )  # fmt: skip


def test_deadlock_metric_counts_an_agent_without_progress_only() -> None:
    assert deadlocked_agents(_record(stall=True), 10.0) == ["a1"]
    assert deadlocked_agents(_record(stall=False), 10.0) == []
    assert deadlocked_agents(_record(stall=True), 13.0) == []  # a 12 s stall < 13 s window


@pytest.mark.timeout(300)
def test_tiny_bench_run_writes_every_metric(tmp_path: Path) -> None:
    result = run_bench([HEADON], ["dipole-flow", "flow"], {"dipole-flow": 1, "flow": 1},
                       out=tmp_path, progress=False)  # fmt: skip
    json.dumps(result)  # serialisable as written to scenarios.json
    runs = {r["controller"]: r for r in result["runs"]}
    assert set(runs) == {"dipole-flow", "flow"}
    for r in runs.values():
        assert set(r) >= KEYS
        assert r["transport"] == "inproc" and r["total"] == 2 and r["seed"] == 0
        assert 0 <= r["arrived"] <= r["total"] and r["deadlocks"] >= 0
        assert r["sim_time"] > 0
    df = runs["dipole-flow"]
    assert df["success"] and df["arrived"] == 2 and df["deadlocks"] == 0
    assert df["agent_agent"] == 0 and df["agent_obstacle"] == 0 and df["min_separation"] > 0
    # two agents swapping ends of a 17.4 m corridor at 1 m/s: no sooner than 17 s
    assert 17.0 < df["makespan"] < 30.0 and df["mean_time_to_goal"] <= df["makespan"]
    assert 1.0 <= df["path_ratio"] < 1.3
    assert runs["flow"]["agent_agent"] > 0  # the flow field alone drives into the other
    assert (tmp_path / "headon_corridor.png").stat().st_size > 0
    rows = {r["controller"]: r for r in result["summary"]}
    assert rows["dipole-flow"]["success"] == 1 and rows["dipole-flow"]["ratio"] is None
    # --combine: two files of runs (here the same split in two) give the same summary
    for c in ("dipole-flow", "flow"):
        part = {"command": c, "runs": [r for r in result["runs"] if r["controller"] == c]}
        (tmp_path / f"{c}.json").write_text(json.dumps(part))
    merged = combine([tmp_path / "dipole-flow.json", tmp_path / "flow.json"], tmp_path / "m", False)
    assert merged["summary"] == result["summary"]
    again = combine([tmp_path / "flow.json", tmp_path / "flow.json"], tmp_path / "m2", False)
    assert len(again["runs"]) == 1  # a later file's run replaces the same one, no duplicate
    assert json.loads((tmp_path / "m/scenarios.json").read_text())["summary"] == result["summary"]


@pytest.mark.timeout(300)
def test_orca_ideal_runs_beside_the_world_and_every_ratio_names_its_orca(tmp_path: Path) -> None:
    circle = str(ROOT / "scenarios/circle8.toml")
    result = run_bench([circle], ["dipole-flow", "orca-ideal"], {"dipole-flow": 1, "orca-ideal": 2},
                       out=tmp_path, progress=False, plots=False)  # fmt: skip
    json.dumps(result)
    ideal = [r for r in result["runs"] if r["controller"] == "orca-ideal"]
    assert [r["seed"] for r in ideal] == [0, 1]
    for r in ideal:
        assert set(r) >= KEYS and r["transport"] == "rvo2"
        assert r["arrived"] == r["total"] == 8 and r["agent_obstacle"] == 0
        # 18 m across at 1 m/s with the same goal braking: no sooner than 18 s
        assert 18.0 < r["makespan"] < 40.0
    assert ideal[0]["arrival_times"] != ideal[1]["arrival_times"]  # the seed moves the starts
    rows = {r["controller"]: r for r in result["summary"]}
    df, ref = rows["dipole-flow"], rows["orca-ideal"]
    assert ref["success"] == ref["runs"]  # RVO2 is clean on 8 agents (it grazes on 16)
    assert df["ratios"] == {"orca-ideal": pytest.approx(df["makespan"] / ref["makespan"])}
    assert ref["ratios"] == {} and df["ratio"] is None  # no plain orca in this run
