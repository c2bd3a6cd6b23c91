"""Nothing lost when the world dies: SIGKILL the world of a `swarm run` mid-run and look."""

from __future__ import annotations

import itertools
import json
import math
import os
import signal
import time
from pathlib import Path

import pytest
from conftest import Procs, wait_for, write_scenario
from mcapcheck import read_mcap

SIX = "\n".join(
    f'[[agents]]\nid = "a{k + 1}"\nstart = [2.0, {2.0 + 3 * k}]\ngoal = [21.0, {2.5 + 3 * k}]\n'
    "max_speed = 0.5\n"
    for k in range(6)
)


def _children(pid: int) -> list[tuple[int, str]]:
    """(pid, command line) of the processes whose parent is ``pid``."""
    out = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            stat = (entry / "stat").read_text()
            ppid = int(stat.rsplit(")", 1)[1].split()[1])
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
        except (OSError, ValueError, IndexError):
            continue
        if ppid == pid:
            out.append((int(entry.name), cmd))
    return out


def _csv_time(path: Path) -> float:
    try:
        lines = path.read_text().splitlines()
        return float(lines[-1].split(",")[0]) if len(lines) > 1 else -1.0
    except (OSError, ValueError, IndexError):
        return -1.0


def test_a_world_killed_by_sigkill_leaves_its_record_up_to_the_last_second(
    tmp_path: Path, procs: Procs
) -> None:
    sc = write_scenario(tmp_path / "six.toml", SIX, time_limit=120, mode="realtime")
    out = tmp_path / "run"
    run = procs.swarm("run", str(sc), "--out", str(out), "--no-progress")
    csv = out / "trajectories.csv"
    seen: list[tuple[float, float]] = []  # (wall, newest simulated time on disk)
    checked: list[tuple[float, float]] = []  # (wall, simulated time of the report checkpoint)

    def far_enough() -> bool:  # every agent has driven for 4 s (the checkpoint says when)
        seen.append((time.monotonic(), _csv_time(csv)))
        try:
            checkpoint = json.loads((out / "report.json").read_text())
            spawns = [a["spawn_time"] for a in checkpoint["agents"]]
        except (OSError, ValueError, KeyError):
            return False
        checked.append((time.monotonic(), float(checkpoint.get("sim_time") or 0.0)))
        return len(spawns) == 6 and None not in spawns and seen[-1][1] >= max(spawns) + 4.0

    wait_for(far_enough, 180, "every agent driving for 4 s, on disk")
    worlds = [p for p, cmd in _children(run.pid) if " world " in cmd]
    assert len(worlds) == 1, _children(run.pid)
    killed_at = time.monotonic()
    os.kill(worlds[0], signal.SIGKILL)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 1, err
    assert "killed by SIGKILL" in err and "marked incomplete" in err
    rep = json.loads((out / "report.json").read_text())
    assert rep["complete"] is False
    assert rep["incomplete_reason"] == "the world process was killed by SIGKILL"
    assert rep["sim_time"] >= seen[-1][1] - 1e-9
    assert rep["total"] == 6
    assert {a["status"] for a in rep["agents"]} <= {"timeout", "arrived"}
    rows = [line.split(",") for line in csv.read_text().splitlines()[1:]]
    for a in rep["agents"]:  # driven lengths from the whole CSV, not the older checkpoint
        xy = [(float(r[2]), float(r[3])) for r in rows if r[1] == a["id"]]
        driven = sum(math.dist(p, q) for p, q in itertools.pairwise(xy))
        assert a["path_length"] == pytest.approx(driven, abs=1e-6) and driven > 0.1
    assert _csv_time(csv) >= seen[-1][1]
    got = read_mcap(out / "run.mcap")  # rewritten complete: any MCAP tool opens it
    assert got.schemas["/world/bodies"] == "foxglove.SceneUpdate"
    # The MCAP is flushed just before each checkpoint (once a second, as the world polls: a
    # starved world polls late), so it holds what the checkpoint 1.5 s before the kill said
    # (less its bodies' 10 Hz step), and that checkpoint is not far behind the CSV then (it is
    # written every tick): checkpoints keep coming while the world runs.
    before = max(t for w, t in seen if w <= killed_at - 1.5)
    early = [t for w, t in checked if w <= killed_at - 1.5]
    assert early, "no checkpoint read 1.5 s before the kill"
    flushed = max(early)
    assert flushed >= before - 3.0, (flushed, before)
    assert got.end >= flushed - 0.1 - 1e-9, (got.end, flushed)
    for a in rep["agents"]:  # one message per agent per simulated second, up to then
        want = set(range(math.ceil(a["spawn_time"]), int(flushed)))
        assert got.per_agent_second[a["id"]] >= want, a["id"]
    for name in ("replay.html", "trajectories.png", "logs/world.log"):
        assert (out / name).is_file(), name
    assert "incomplete" in (out / "replay.html").read_text().lower()


def test_a_finished_run_folder_is_complete(tmp_path: Path, procs: Procs) -> None:
    sc = write_scenario(tmp_path / "one.toml", SIX.split("[[agents]]")[1].join(["[[agents]]", ""]),
                        time_limit=60)  # fmt: skip
    out = tmp_path / "run"
    run = procs.swarm("run", str(sc), "--out", str(out), "--no-progress")
    _, err = run.communicate(timeout=120)
    assert run.returncode == 0, err
    rep = json.loads((out / "report.json").read_text())
    assert rep["complete"] is True and "incomplete_reason" not in rep
    got = read_mcap(out / "run.mcap")
    assert got.start == 0.0 and got.end == pytest.approx(rep["sim_time"])
    assert got.per_agent_second["a1"] >= set(range(int(rep["sim_time"])))
    assert got.statuses["a1"] >= {"running", "arrived"}
    assert any(line.startswith("arrived a1") for line in got.logs)
