"""Integration: real world and agent processes over real Zenoh on loopback.

Every process is started through the ``procs`` fixture and ended by its pid at teardown.
"""

from __future__ import annotations

import json
import os
import signal
import socket
from pathlib import Path
from typing import Any

from conftest import OPEN_MAP, THREE, Procs, stop_process, wait_for, write_scenario

TIMEOUT = 120


def _report(folder: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((folder / "report.json").read_text())
    return data


def test_world_and_three_agent_processes(tmp_path: Path, procs: Procs, port: int) -> None:
    sc = write_scenario(tmp_path / "three.toml", THREE)
    ep = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    world = procs.swarm("world", "--scenario", str(sc), "--name", "t3", "--listen", ep,
                        "--out", str(out))  # fmt: skip
    agents = {}
    for line in THREE.split("[[agents]]")[1:]:
        vals = dict(kv.split(" = ") for kv in line.strip().splitlines())
        start = vals["start"].strip("[]").replace(" ", "")
        goal = vals["goal"].strip("[]").replace(" ", "")
        aid = vals["id"].strip('"')
        agents[aid] = procs.swarm("agent", "--id", aid, "--start", start, "--goal", goal,
                                  "--name", "t3", "--connect", ep)  # fmt: skip
    for aid, p in agents.items():
        assert p.wait(TIMEOUT) == 0, (aid, p.stderr.read() if p.stderr else "")
    assert world.wait(TIMEOUT) == 0, world.stderr.read() if world.stderr else ""
    rep = _report(out)
    assert rep["arrived"] == 3 and rep["transport"] == "zenoh"
    assert {a["id"]: a["pid"] for a in rep["agents"]} == {k: p.pid for k, p in agents.items()}
    host = socket.gethostname()  # every process here ran on this host
    assert rep["host"] == host and {a["host"] for a in rep["agents"]} == {host}
    assert (out / "trajectories.csv").exists() and (out / "trajectories.png").exists()


def test_agent_injected_into_running_world(tmp_path: Path, procs: Procs, port: int) -> None:
    ep = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "inj"
    world = procs.swarm("world", "--map", str(OPEN_MAP), "--resolution", "0.1", "--name", "inj",
                        "--listen", ep, "--out", str(out))  # fmt: skip
    agent = procs.swarm("agent", "--id", "late", "--start", "3,3", "--goal", "6,4",
                        "--controller", "flow", "--name", "inj", "--connect", ep)  # fmt: skip
    assert agent.wait(TIMEOUT) == 0, agent.stderr.read() if agent.stderr else ""
    refused = procs.swarm("agent", "--id", "bad", "--start", "0.1,0.1", "--goal", "6,4",
                          "--name", "inj", "--connect", ep)  # fmt: skip
    assert refused.wait(TIMEOUT) == 2  # a start in the wall around the map: bad input
    assert "refused" in (refused.stderr.read() if refused.stderr else "")
    os.kill(world.pid, signal.SIGTERM)  # a world without a scenario serves until stopped
    assert world.wait(TIMEOUT) == 0
    rep = _report(out)
    late = next(a for a in rep["agents"] if a["id"] == "late")
    assert late["status"] == "arrived" and late["pid"] == agent.pid


def test_agent_without_world_exits_3(procs: Procs, port: int) -> None:
    p = procs.swarm("agent", "--start", "1,1", "--goal", "2,2", "--name", "nobody",
                    "--connect", f"tcp/127.0.0.1:{port}", "--connect-timeout", "1")  # fmt: skip
    assert p.wait(TIMEOUT) == 3
    assert "not found" in (p.stderr.read() if p.stderr else "")


def test_run_with_spawn_at_and_fail_at(tmp_path: Path, procs: Procs) -> None:
    agents = THREE.replace('id = "a2"', 'id = "a2"\nspawn_at = 1.5').replace(
        'id = "a3"', 'id = "a3"\nfail_at = 1.0'
    )
    sc = write_scenario(tmp_path / "sched.toml", agents)
    out = tmp_path / "sched"
    run = procs.swarm("run", str(sc), "--out", str(out), "--no-progress")
    assert run.wait(TIMEOUT) == 0, run.stderr.read() if run.stderr else ""
    rep = _report(out)
    status = {a["id"]: a["status"] for a in rep["agents"]}
    assert status == {"a1": "arrived", "a2": "arrived", "a3": "failed"}
    a2 = next(a for a in rep["agents"] if a["id"] == "a2")
    assert abs(a2["spawn_time"] - 1.5) < 1e-9
    assert all(isinstance(a["pid"], int) for a in rep["agents"])
    # the processes said what happened: logs/ holds it (issue 14)
    world = (out / "logs" / "world.log").read_text()
    for words in ("up (peer, listening on tcp/127.0.0.1:", "map ", "spawned agent a1 at (2.0, 2.0)",
                  "spawned agent a2", "agent a1 arrived at t = ", "agent a3 failed at t = 1.00 s",
                  "run ended at t = ", "2 of 3 agents arrived"):  # fmt: skip
        assert words in world, (words, world)
    a1 = (out / "logs" / "a1.log").read_text()
    for words in ("waiting for world", "spawned at (2.0, 2.0)", "planned 4.00 m", "arrived in "):
        assert words in a1, (words, a1)
    assert "INFO" in a1 and "Traceback" not in world + a1


def test_lockstep_repeats_and_matches_inproc(tmp_path: Path, procs: Procs) -> None:
    sc = write_scenario(
        tmp_path / "rep.toml", THREE.replace("6.0, 5.0", "2.0, 8.0").replace("6.0, 8.0", "2.0, 5.0")
    )  # a2 and a3 swap places: they interact
    csv = []
    for k, transport in enumerate(("zenoh", "zenoh", "inproc")):
        out = tmp_path / f"r{k}"
        run = procs.swarm("run", str(sc), "--out", str(out), "--seed", "5",
                          "--transport", transport, "--no-progress")  # fmt: skip
        assert run.wait(TIMEOUT) == 0, run.stderr.read() if run.stderr else ""
        csv.append((out / "trajectories.csv").read_text())
    assert len(csv[0].splitlines()) > 50
    assert csv[0] == csv[1], "two lockstep runs with the same seed differ"
    assert csv[0] == csv[2], "inproc and zenoh lockstep differ"


def test_bad_scenario_exits_2(tmp_path: Path, procs: Procs) -> None:
    bad = write_scenario(
        tmp_path / "bad.toml", THREE.replace("start = [2.0, 2.0]", "strat = [2.0, 2.0]")
    )
    run = procs.swarm("run", str(bad), "--out", str(tmp_path / "x"), "--no-progress")
    assert run.wait(TIMEOUT) == 2
    err = run.stderr.read() if run.stderr else ""
    assert "bad.toml" in err and "strat" in err
    missing = procs.swarm("run", str(tmp_path / "nope.toml"), "--no-progress")
    assert missing.wait(TIMEOUT) == 2
    wait_for(lambda: not (tmp_path / "x").exists(), 1, "no run folder for a bad scenario")


def test_sigusr1_prints_every_threads_stack_and_the_process_goes_on(
    procs: Procs, port: int
) -> None:
    world = procs.swarm("world", "--map", str(OPEN_MAP), "--resolution", "0.1",
                        "--listen", f"tcp/127.0.0.1:{port}", "--clock", "realtime")  # fmt: skip

    def listening() -> bool:
        with socket.socket() as s:
            return s.connect_ex(("127.0.0.1", port)) == 0

    wait_for(listening, TIMEOUT, "the world to listen")
    os.kill(world.pid, signal.SIGUSR1)  # what an operator does to a process that seems hung
    wait_for(lambda: world.poll() is None and listening(), 5.0, "the world to go on")
    err = stop_process(world, TIMEOUT)
    assert world.returncode == 0, err
    assert "(most recent call first)" in err, err
    # the main thread's stack, wherever it was (the port opens before the world is built)
    assert 'swarm/cli/__init__.py", line' in err and 'swarm/cli/world.py", line' in err, err
