"""``swarm agent``'s command line: options that name no agent are bad input (exit 2), a
scenario slot fills start and goal, and identical ``swarm agent --scenario S --slot auto``
processes claim distinct slots of a world running over real Zenoh on loopback."""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest
from conftest import Procs, write_scenario

from swarm.cli import build_parser, main
from swarm.cli.agent import _config
from swarm.scenario.loader import load_scenario

TIMEOUT = 120
TWO = """
[[agents]]
id = "a1"
start = [2.0, 2.0]
goal = [6.0, 2.0]
radius = 0.25
[[agents]]
id = "a2"
start = [2.0, 6.0]
goal = [6.0, 6.0]
max_speed = 0.8
"""


@pytest.fixture
def two(tmp_path: Path) -> Path:
    return write_scenario(tmp_path / "two.toml", TWO)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        ([], "--start/--goal: missing --start and --goal"),
        (["--start", "1,1"], "missing --goal"),
        (["--goal", "1,1"], "missing --start"),
        (["--start", "1,1", "--goal", "2,2", "--slot", "auto"], "--slot needs --scenario"),
        (["--start", "1,1", "--goal", "2,2", "--radius", "0"], "--radius: must be > 0"),
        (["--scenario", "{two}", "--id", "x"], "--id cannot be combined with --scenario"),
        (["--scenario", "{two}", "--slot", "3"], "--slot: slot 3 out of range"),
        (["--scenario", "{two}", "--slot", "zz"], "no agent 'zz'"),
        (["--scenario", "{missing}"], "scenario file not found"),
        (["--scenario", "{empty}"], "the scenario has no agents"),
    ],
)
def test_options_that_name_no_agent_exit_2(
    argv: list[str], message: str, two: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    empty = write_scenario(tmp_path / "empty.toml", "")
    files = {"two": two, "missing": tmp_path / "nope.toml", "empty": empty}
    argv = [a.format(**{k: str(v) for k, v in files.items()}) for a in argv]
    assert main(["agent", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("swarm agent: error:") and message in err, err
    if "{" not in " ".join(argv) and "--scenario" in argv:
        assert str(argv[argv.index("--scenario") + 1]) in err or "slot" not in message


def test_slot_fills_the_agent_and_explicit_options_win(two: Path) -> None:
    sc = load_scenario(two, check_map=False)
    args = build_parser().parse_args(["agent", "--scenario", str(two)])
    c = _config(args, sc.agent("a2"), 5.0)
    assert (c.id, c.start, c.goal, c.radius, c.max_speed) == ("a2", (2.0, 6.0), (6.0, 6.0), 0.3,
                                                              0.8)  # fmt: skip
    assert c.connect_timeout == 5.0 and c.world_timeout == 10.0
    args = build_parser().parse_args(["agent", "--scenario", str(two), "--goal", "7,7",
                                      "--radius", "0.2", "--world-timeout", "4"])  # fmt: skip
    c = _config(args, sc.agent("a1"), 5.0)
    assert (c.id, c.start, c.goal, c.radius, c.max_speed) == ("a1", (2.0, 2.0), (7.0, 7.0), 0.2,
                                                              1.0)  # fmt: skip
    assert c.world_timeout == 4.0


def test_slot_comes_from_the_environment(monkeypatch: pytest.MonkeyPatch, two: Path,
                                         capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    monkeypatch.setenv("SWARM_SLOT", "7")
    assert main(["agent", "--scenario", str(two)]) == 2
    assert "slot 7 out of range" in capsys.readouterr().err
    monkeypatch.setenv("SWARM_NAME", "envworld")
    assert build_parser().parse_args(["agent", "--start", "1,1", "--goal", "2,2"]).name == (
        "envworld"
    )


def test_slot_agent_without_its_router_exits_3(procs: Procs, port: int, two: Path) -> None:
    p = procs.swarm("agent", "--scenario", str(two), "--mode", "client", "--connect",
                    f"tcp/127.0.0.1:{port}", "--connect-timeout", "1")  # fmt: skip
    assert p.wait(TIMEOUT) == 3
    err = p.stderr.read() if p.stderr else ""
    assert "router not reachable" in err and str(port) in err, err
    assert "Traceback" not in err, err


def test_identical_slot_agents_claim_distinct_slots_and_arrive(
    tmp_path: Path, procs: Procs, port: int, two: Path
) -> None:
    """World and agents as clients of a router (the compose topology, where the agents see
    each other's claim tokens): two processes with the same command line each drive their own
    agent of the scenario."""
    ep = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    procs.swarm("router", "--listen", ep)
    client = ["--mode", "client", "--connect", ep]
    world = procs.swarm("world", "--scenario", str(two), "--name", "slotcli", "--out", str(out),
                        *client)  # fmt: skip
    argv = ["agent", "--scenario", str(two), "--slot", "auto", "--name", "slotcli", *client]
    agents = [procs.swarm(*argv) for _ in range(2)]
    outs = []
    for p in agents:
        assert p.wait(TIMEOUT) == 0, p.stderr.read() if p.stderr else ""
        outs.append(p.stdout.read() if p.stdout else "")
    finals = [o.splitlines()[-1] for o in outs]
    assert sorted(finals) == ["swarm agent a1: arrived", "swarm agent a2: arrived"], outs
    if world.poll() is None:
        os.kill(world.pid, signal.SIGTERM)
    assert world.wait(TIMEOUT) == 0, world.stderr.read() if world.stderr else ""
    rep = json.loads((out / "report.json").read_text())
    assert {a["id"]: a["status"] for a in rep["agents"]} == {"a1": "arrived", "a2": "arrived"}
    assert sorted(a["pid"] for a in rep["agents"]) == sorted(p.pid for p in agents)
