"""The in-process runner: the real WorldProcess and AgentProcess over InProcTransport."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from conftest import THREE, write_scenario

from swarm.runtime.inproc import run_inproc
from swarm.scenario.loader import load_scenario


def _by_id(record: object) -> dict[str, object]:
    return {a.id: a for a in record.agents}  # type: ignore[attr-defined]


def test_three_agents_arrive_and_runs_repeat(tmp_path: Path) -> None:
    sc = load_scenario(write_scenario(tmp_path / "three.toml", THREE))
    r1 = run_inproc(sc, seed=3)
    assert {a.id: a.status for a in r1.agents} == {
        "a1": "arrived",
        "a2": "arrived",
        "a3": "arrived",
    }
    assert all(a.pid is None for a in r1.agents)
    assert set(r1.planned_paths) == {"a1", "a2", "a3"}
    assert r1.sim_time < 30.0  # ended when everyone arrived, not at the time limit
    r2 = run_inproc(sc, seed=3)
    np.testing.assert_array_equal(r1.trajectories, r2.trajectories)


def test_spawn_at_and_fail_at(tmp_path: Path) -> None:
    agents = THREE.replace('id = "a2"', 'id = "a2"\nspawn_at = 1.5').replace(
        'id = "a3"', 'id = "a3"\nfail_at = 1.0'
    )
    sc = load_scenario(write_scenario(tmp_path / "sched.toml", agents))
    rec = run_inproc(sc)
    out = _by_id(rec)
    assert out["a1"].status == "arrived"  # type: ignore[attr-defined]
    assert out["a2"].status == "arrived"  # type: ignore[attr-defined]
    assert abs(out["a2"].spawn_time - 1.5) < 1e-9  # type: ignore[attr-defined]
    assert out["a3"].status == "failed"  # type: ignore[attr-defined]
    # the failed robot stays where it stopped: a parked body, not gone
    idx = rec.agent_ids.index("a3")
    rows = rec.trajectories[rec.trajectories[:, 1] == idx]
    assert rows[-1, 0] == rec.sim_time
    assert 2.0 < rows[-1, 2] < 6.0  # stopped on the way
