"""Dropout and restarts with real processes over Zenoh on loopback.

An agent killed (SIGKILL) or frozen (SIGSTOP) mid-run, a world killed and restarted, and spawn
requests the world must refuse. Every process is started through the ``procs`` fixture, ended by
its pid, and checked to be gone at the end. The test itself listens to the world's events and
states over its own Zenoh session.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import OPEN_MAP, ROOT, Procs, stop_process, wait_for

from swarm.transport.zenoh import ZenohOptions, ZenohTransport, open_transport
from swarm.wire import keys
from swarm.wire import messages as m

TIMEOUT = 90
CLK_TCK = os.sysconf("SC_CLK_TCK")


class Listener:
    """The test's own Zenoh session on a world's events and states."""

    def __init__(self, endpoint: str, world: str) -> None:
        self.t: ZenohTransport = open_transport(ZenohOptions(connect=(endpoint,)), "agent")
        self.world = world
        self._events = self.t.subscribe(keys.events_key(world), capacity=10_000)
        self._states = self.t.subscribe(keys.state_key(world), capacity=4)
        self.events: list[tuple[float, m.Event]] = []  # (wall time received, event)
        self.state: m.State | None = None

    def pump(self) -> None:
        now = time.monotonic()
        for item in self._events.drain():
            ev = m.decode(item.payload)
            if isinstance(ev, m.Event):
                self.events.append((now, ev))
        for item in self._states.drain():
            st = m.decode(item.payload)
            if isinstance(st, m.State) and (self.state is None or st.tick >= self.state.tick):
                self.state = st

    def first(self, kind: str, agent: str) -> float | None:
        self.pump()
        for t, ev in self.events:
            if ev.kind == kind and ev.agent == agent:
                return t
        return None

    def position(self, agent: str) -> np.ndarray | None:
        self.pump()
        st = self.state
        if st is None or agent not in st.ids:
            return None
        return np.asarray(st.positions[st.ids.index(agent)])

    def close(self) -> None:
        self.t.close()


@pytest.fixture
def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def _world(procs: Procs, endpoint: str, name: str, out: Path, *extra: str) -> subprocess.Popen[str]:
    return procs.swarm("world", "--map", str(OPEN_MAP), "--resolution", "0.1", "--name", name,
                       "--listen", endpoint, "--out", str(out), "--clock", "realtime",
                       "--controller", "dipole-flow", *extra)  # fmt: skip


def _agent(procs: Procs, endpoint: str, name: str, aid: str, start: str, goal: str,
           *extra: str) -> subprocess.Popen[str]:  # fmt: skip
    return procs.swarm("agent", "--id", aid, "--start", start, "--goal", goal, "--name", name,
                       "--connect", endpoint, *extra)  # fmt: skip


@pytest.fixture
def listener_factory() -> Iterator[Any]:
    made: list[Listener] = []

    def make(endpoint: str, world: str) -> Listener:
        lst = Listener(endpoint, world)
        made.append(lst)
        return lst

    try:
        yield make
    finally:
        for lst in made:
            lst.close()


def _moving(lst: Listener, agent: str, start: tuple[float, float], by: float = 0.5) -> bool:
    p = lst.position(agent)
    return p is not None and float(np.hypot(p[0] - start[0], p[1] - start[1])) > by


def _stop_world(world: subprocess.Popen[str]) -> None:
    err = stop_process(world, TIMEOUT)
    assert world.returncode == 0, err


def _all_gone(procs: Procs) -> None:
    """Every process the test started has exited (none left behind, none hung)."""
    for p in procs.procs:
        try:
            p.wait(15)
        except subprocess.TimeoutExpired:
            pytest.fail(f"process {p.pid} ({p.args!r}) still running at the end")


def _report(out: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((out / "report.json").read_text())
    return data


def _victim_lost_the_others_arrived(world: subprocess.Popen[str], out: Path, procs: Procs) -> None:
    """Stop the world and check its report: a1 and a2 arrived, v lost, no contact; every
    process gone."""
    _stop_world(world)
    rep = _report(out)
    status = {a["id"]: a["status"] for a in rep["agents"]}
    assert status == {"a1": "arrived", "a2": "arrived", "v": "lost"}
    assert rep["collisions"] == {"agent_agent": 0, "agent_obstacle": 0, "agent_mover": 0}
    _all_gone(procs)


def _cpu_seconds(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / CLK_TCK  # utime + stime


TWO = {"a1": ((3.0, 3.0), (9.0, 3.0)), "a2": ((3.0, 6.0), (9.0, 6.0))}
VICTIM = ((3.0, 12.0), (12.0, 12.0))


def _fmt(p: tuple[float, float]) -> str:
    return f"{p[0]},{p[1]}"


def _start_three(
    procs: Procs, endpoint: str, name: str
) -> tuple[dict[str, subprocess.Popen[str]], subprocess.Popen[str]]:
    others = {a: _agent(procs, endpoint, name, a, _fmt(s), _fmt(g)) for a, (s, g) in TWO.items()}
    victim = _agent(procs, endpoint, name, "v", _fmt(VICTIM[0]), _fmt(VICTIM[1]),
                    "--max-speed", "0.5")  # fmt: skip
    return others, victim


def test_killed_agent_is_lost_within_a_second(
    tmp_path: Path, procs: Procs, endpoint: str, listener_factory: Any
) -> None:
    out = tmp_path / "kill"
    # No grace while the world itself is starved (tests/test_overload.py checks the grace): on a
    # loaded CI machine it would hold the lost event for 10 s, which is not what is measured.
    world = _world(procs, endpoint, "kill", out, "--overload-grace", "0")
    lst = listener_factory(endpoint, "kill")
    others, victim = _start_three(procs, endpoint, "kill")
    wait_for(lambda: _moving(lst, "v", VICTIM[0]), TIMEOUT, "the victim to move")
    t_kill = time.monotonic()
    os.kill(victim.pid, signal.SIGKILL)
    wait_for(lambda: lst.first("lost", "v") is not None, 10, "a lost event for the victim")
    latency = (lst.first("lost", "v") or 0.0) - t_kill
    print(f"SIGKILL -> lost event: {latency * 1e3:.0f} ms")
    assert latency < 1.0
    for aid, p in others.items():
        assert p.wait(TIMEOUT) == 0, (aid, p.stderr.read() if p.stderr else "")
    _victim_lost_the_others_arrived(world, out, procs)


def test_frozen_agent_is_lost_within_the_lease_and_exits_3_when_resumed(
    tmp_path: Path, procs: Procs, endpoint: str, listener_factory: Any
) -> None:
    out = tmp_path / "freeze"
    world = _world(procs, endpoint, "freeze", out, "--overload-grace", "0")  # as in the kill test
    lst = listener_factory(endpoint, "freeze")
    others, victim = _start_three(procs, endpoint, "freeze")
    wait_for(lambda: _moving(lst, "v", VICTIM[0]), TIMEOUT, "the victim to move")
    t_stop = time.monotonic()
    os.kill(victim.pid, signal.SIGSTOP)
    try:
        wait_for(lambda: lst.first("lost", "v") is not None, 10, "a lost event for the victim")
        latency = (lst.first("lost", "v") or 0.0) - t_stop
        print(f"SIGSTOP -> lost event: {latency * 1e3:.0f} ms")
        assert latency < 2.0 + 0.5  # the 2 s lease, plus scheduling slack on a loaded host
        p_lost = lst.position("v")
    finally:
        os.kill(victim.pid, signal.SIGCONT)
    assert victim.wait(TIMEOUT) == 3
    err = victim.stderr.read() if victim.stderr else ""
    assert "declared lost" in err, err
    for aid, p in others.items():
        assert p.wait(TIMEOUT) == 0, (aid, p.stderr.read() if p.stderr else "")
    p_end = lst.position("v")
    assert p_lost is not None and p_end is not None
    assert float(np.hypot(*(p_end - p_lost))) < 0.5  # braked and parked, not driven again
    _victim_lost_the_others_arrived(world, out, procs)


@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["killed", "stopped"])
def test_world_killed_and_restarted_agents_wait_quietly_then_respawn_and_arrive(
    tmp_path: Path, procs: Procs, endpoint: str, listener_factory: Any, sig: int
) -> None:
    """The world dies (SIGKILL) or is stopped (SIGTERM, as ``docker compose restart world``
    does): either way its agents wait, then re-spawn in the new world and arrive."""
    world = _world(procs, endpoint, "phoenix", tmp_path / "w1")
    lst = listener_factory(endpoint, "phoenix")
    agents = {
        a: _agent(
            procs, endpoint, "phoenix", a, _fmt(s), _fmt((g[0] + 6, g[1])), "--max-speed", "0.6"
        )
        for a, (s, g) in TWO.items()
    }
    wait_for(lambda: all(_moving(lst, a, TWO[a][0]) for a in TWO), TIMEOUT, "agents to move")
    os.kill(world.pid, sig)
    world.wait(TIMEOUT)
    # The agents now wait for a world: measure their CPU over a few seconds.
    cpu0 = {a: _cpu_seconds(p.pid) for a, p in agents.items()}
    t0 = time.monotonic()
    time.sleep(3.0)  # a measurement window, not a wait for a condition
    span = time.monotonic() - t0
    cpu = {a: (_cpu_seconds(p.pid) - cpu0[a]) / span for a, p in agents.items()}
    print(f"CPU of waiting agents [share of a core]: {cpu}")
    assert all(p.poll() is None for p in agents.values())  # still waiting, not given up
    assert all(c < 0.2 for c in cpu.values()), cpu
    out = tmp_path / "w2"
    world2 = _world(procs, endpoint, "phoenix", out)
    for aid, p in agents.items():
        assert p.wait(TIMEOUT) == 0, (aid, p.stderr.read() if p.stderr else "")
        err = p.stderr.read() if p.stderr else ""
        assert "re-spawning" in err, err
    _stop_world(world2)
    rep = _report(out)
    assert {a["id"]: a["status"] for a in rep["agents"]} == {"a1": "arrived", "a2": "arrived"}
    for a in rep["agents"]:  # re-spawned where they were, not at their original start
        start = rep["extra"]["starts"][a["id"]]
        assert float(np.hypot(start[0] - TWO[a["id"]][0][0], start[1] - TWO[a["id"]][0][1])) > 0.5
    _all_gone(procs)


def test_agent_gives_up_when_the_world_does_not_come_back(
    tmp_path: Path, procs: Procs, endpoint: str, listener_factory: Any
) -> None:
    world = _world(procs, endpoint, "gone", tmp_path / "w")
    lst = listener_factory(endpoint, "gone")
    agent = _agent(procs, endpoint, "gone", "a1", "3,3", "20,3", "--world-gone-timeout", "2")
    wait_for(lambda: _moving(lst, "a1", (3.0, 3.0), 0.2), TIMEOUT, "the agent to move")
    os.kill(world.pid, signal.SIGKILL)
    assert agent.wait(TIMEOUT) == 3
    err = agent.stderr.read() if agent.stderr else ""
    assert "world gone" in err, err
    _all_gone(procs)


def test_bad_spawn_requests_are_refused_with_the_reason(
    tmp_path: Path, procs: Procs, endpoint: str
) -> None:
    doorway = ROOT / "maps" / "doorway.png"
    world = procs.swarm("world", "--map", str(doorway), "--resolution", "0.1", "--name", "gate",
                        "--listen", endpoint, "--max-agents", "2", "--clock", "realtime",
                        "--controller", "flow")  # fmt: skip
    first = _agent(procs, endpoint, "gate", "a1", "2,2", "3,2")
    assert first.wait(TIMEOUT) == 0, first.stderr.read() if first.stderr else ""
    cases = {  # bad input (start or goal off the map or in a wall) exits 2, as swarm plan does
        "outside": (("a2", "40,40", "3,3"), 2, "start (40, 40) is outside the map"),
        "obstacle": (("a3", "8.35,3.75", "3,3"), 2, "start (8.35, 3.75) is inside an obstacle"),
        "goal outside": (("a7", "3,6", "3,60"), 2, "goal (3, 60) is outside the map"),
        "overlap": (("a4", "3.1,2", "3,6"), 3, "overlaps agent 'a1'"),
        "duplicate": (("a1", "2,6", "3,6"), 3, "'a1'"),
    }
    for what, ((aid, start, goal), code, reason) in cases.items():
        p = _agent(procs, endpoint, "gate", aid, start, goal)
        assert p.wait(TIMEOUT) == code, what
        err = p.stderr.read() if p.stderr else ""
        assert "spawn refused" in err and reason in err, (what, err)
    second = _agent(procs, endpoint, "gate", "a5", "2,6", "3,6")
    assert second.wait(TIMEOUT) == 0, second.stderr.read() if second.stderr else ""
    full = _agent(procs, endpoint, "gate", "a6", "6,6", "6,5")
    assert full.wait(TIMEOUT) == 3
    err = full.stderr.read() if full.stderr else ""
    assert "spawn refused" in err and "max_agents = 2" in err, err
    _stop_world(world)
    _all_gone(procs)


def test_silent_agent_is_braked_then_lost_and_told_so_when_it_resumes() -> None:
    """The world's second signal, stepped by hand in-process (no token involved): commands
    stop -> the body brakes to rest after ``stale_after``, is ``lost`` after
    ``silence_timeout``; the agent, polled again, exits 3 "declared lost"."""
    from swarm.agent.process import AgentConfig, AgentProcess
    from swarm.core.errors import EXIT_NOT_ARRIVED
    from swarm.core.maps import load_map
    from swarm.transport.inproc import InProcBus
    from world.process import WorldConfig, WorldProcess

    t = [0.0]
    bus = InProcBus()
    cfg = WorldConfig(load_map(OPEN_MAP, resolution=0.1), name="u", mode="realtime",
                      time_limit=None, end_when_done=False)  # fmt: skip
    world = WorldProcess(cfg, bus.endpoint(), clock=lambda: t[0])
    agent = AgentProcess(AgentConfig("a1", (3.0, 3.0), (12.0, 3.0), controller="flow", world="u"),
                         bus.endpoint(), clock=lambda: t[0])  # fmt: skip

    def speed() -> float:
        st = world.world.state()
        return float(np.hypot(*st.velocities[0])) if len(st.ids) else 0.0

    try:
        while speed() < 0.5 and t[0] < 30:
            world.poll()
            assert agent.poll() is None
            t[0] += 0.01
        assert speed() >= 0.5
        silent_from = t[0]
        while world.agents["a1"].status == "running" and t[0] < silent_from + 20:
            world.poll()
            t[0] += 0.01
            if t[0] - silent_from > cfg.stale_after + 1.0:
                assert speed() < 1e-6  # braked by the watchdog long before it is lost
        assert world.agents["a1"].status == "lost"
        assert t[0] - silent_from >= cfg.silence_timeout
        assert agent.poll() == EXIT_NOT_ARRIVED
        assert "declared lost" in agent.reason
    finally:
        agent.close()
        world.close()


def test_overload_grace_reaches_the_world_and_bad_values_are_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from swarm.cli import build_parser, main
    from swarm.cli.world import world_config

    scenario = ROOT / "scenarios" / "circle8.toml"
    for source in (["--map", str(OPEN_MAP)], ["--scenario", str(scenario)]):
        config, _ = world_config(build_parser().parse_args(["world", *source]))
        assert config.overload_grace == 10.0  # the default
        args = build_parser().parse_args(["world", *source, "--overload-grace", "3"])
        assert world_config(args)[0].overload_grace == 3.0, source
    graced = tmp_path / "graced.toml"  # the scenario's [world] overload_grace; the option wins
    text = scenario.read_text().replace('"../maps/', f'"{ROOT}/maps/')
    graced.write_text(text.replace("[world]", "[world]\noverload_grace = 2.0", 1))
    args = build_parser().parse_args(["world", "--scenario", str(graced)])
    assert world_config(args)[0].overload_grace == 2.0
    args = build_parser().parse_args(["world", "--scenario", str(graced), "--overload-grace", "0"])
    assert world_config(args)[0].overload_grace == 0.0
    for bad in ("-1", "nan", "inf"):
        assert main(["world", "--map", str(OPEN_MAP), "--overload-grace", bad]) == 2, bad
        err = capsys.readouterr().err
        assert "--overload-grace" in err and "finite number >= 0" in err, err
