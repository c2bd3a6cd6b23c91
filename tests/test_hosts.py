"""Agent hosts: several agents in one process, sharing nothing but the process and its session.

In-process (a world and a host over the in-memory bus): one transport shared by views that
each end only what they declared; a hosted agent that fails takes only itself down. As real
processes (``swarm run --agents-per-process K``): the same lockstep trajectories as one
process per agent, ``spawn_at`` and ``fail_at`` honoured by the host.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import ClassVar

import numpy as np
import pytest
from conftest import OPEN_MAP, THREE, Procs, write_scenario

from swarm.agent.host import AgentHost
from swarm.agent.process import AgentConfig, AgentProcess
from swarm.control import registry
from swarm.control.controllers.flow import FlowController
from swarm.control.state import AgentState, FloatArray, Neighbours
from swarm.core.maps import load_map
from swarm.scenario.spec import AgentSpec
from swarm.transport.base import Transport
from swarm.transport.inproc import InProcBus
from swarm.transport.shared import SharedTransport
from world.process import WorldConfig, WorldProcess

TIMEOUT = 120


def test_views_share_a_subscription_and_end_only_their_own() -> None:
    bus = InProcBus()
    pub = bus.endpoint()
    shared = SharedTransport(bus.endpoint())
    a, b = shared.view(), shared.view()
    sa, sb = a.subscribe("k/1", 8), b.subscribe("k/1", 8)
    assert len([s for s in bus.subscriptions if s[0] == "k/1"]) == 1  # one on the wire
    pub.publish("k/1", b"x")
    shared.pump()
    assert [i.payload for i in sa.drain()] == [b"x"] == [i.payload for i in sb.drain()]
    live = pub.subscribe_liveliness("@t/*")
    a.declare_token("@t/a")
    b.declare_token("@t/b")
    seen = b.subscribe_liveliness("@t/*")  # the tokens so far, then the changes
    shared.pump()
    assert {(c.key, c.alive) for c in seen.drain()} == {("@t/a", True), ("@t/b", True)}
    live.drain()
    a.close()  # agent a's process "dies": its token and its subscription go, b's stay
    shared.pump()
    assert [(c.key, c.alive) for c in live.drain()] == [("@t/a", False)]
    assert [(c.key, c.alive) for c in seen.drain()] == [("@t/a", False)]
    pub.publish("k/1", b"y")
    shared.pump()
    assert sa.drain() == [] and [i.payload for i in sb.drain()] == [b"y"]
    b.close()
    assert not pub.has_subscribers("k/1")  # the last view's subscription undeclares it


class _Crashing(FlowController):
    """flow, except for agent "boom", which raises after a few commands."""

    calls: ClassVar[int] = 0

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        if me.id == "boom":
            _Crashing.calls += 1
            if _Crashing.calls > 5:
                raise RuntimeError("a bug in one hosted agent")
        return super().command(me, peers, t)


def test_a_failing_hosted_agent_takes_only_itself_down(monkeypatch: pytest.MonkeyPatch) -> None:
    # registered for this test only (the CLI help lists every registered controller)
    monkeypatch.setitem(registry._LOADED, "crashing-flow", _Crashing)
    monkeypatch.setitem(registry._PARAMS, "crashing-flow", _Crashing.params_type)
    bus = InProcBus()
    specs = [AgentSpec("ok1", (3.0, 3.0), (7.0, 3.0)), AgentSpec("boom", (3.0, 6.0), (7.0, 6.0)),
             AgentSpec("ok2", (3.0, 9.0), (7.0, 9.0))]  # fmt: skip
    cfg = WorldConfig(load_map(OPEN_MAP, resolution=0.1), name="h", schedule=tuple(specs),
                      controller="crashing-flow", time_limit=30.0)  # fmt: skip
    world = WorldProcess(cfg, bus.endpoint())
    shared = SharedTransport(bus.endpoint())

    def make(spec: AgentSpec, view: Transport) -> AgentProcess:
        return AgentProcess(AgentConfig.from_spec(spec, world="h"), view)

    host = AgentHost(shared, "h", specs, make)
    try:
        while world.poll():
            host.poll()
        rec = world.record()
    finally:
        shared.close()
        world.close()
    status = {o.id: o.status for o in rec.agents}
    assert status == {"ok1": "arrived", "boom": "lost", "ok2": "arrived"}
    assert host.codes["ok1"] == 0 and host.codes["ok2"] == 0 and host.codes["boom"] == 1


def test_hosted_lockstep_run_equals_one_process_per_agent(tmp_path: Path, procs: Procs) -> None:
    agents = THREE.replace("6.0, 5.0", "2.0, 8.0").replace("6.0, 8.0", "2.0, 5.0")  # interact
    agents += '\n[[agents]]\nid = "late"\nstart = [9.0, 2.0]\ngoal = [9.0, 9.0]\nspawn_at = 1.5\n'
    agents += '\n[[agents]]\nid = "dies"\nstart = [12.0, 2.0]\ngoal = [12.0, 9.0]\nfail_at = 1.0\n'
    sc = write_scenario(tmp_path / "hosted.toml", agents, time_limit=15.0)
    csv, status = [], []
    for k in (1, 2, 5):
        out = tmp_path / f"k{k}"
        run = procs.swarm("run", str(sc), "--out", str(out), "--agents-per-process", str(k),
                          "--no-progress")  # fmt: skip
        assert run.wait(TIMEOUT) == 0, run.stderr.read() if run.stderr else ""
        csv.append((out / "trajectories.csv").read_text())
        rep = json.loads((out / "report.json").read_text())
        status.append({a["id"]: a["status"] for a in rep["agents"]})
        pids = {a["pid"] for a in rep["agents"] if a["pid"] is not None}
        assert len(pids) == {1: 5, 2: 3, 5: 1}[k]  # processes: one per agent, hosts of 2, one
        if k > 1:
            assert (out / "logs" / "host-1.log").is_file()
        for log in (out / "logs").glob("*.log"):  # each agent says what its ticks cost its thread
            for line in log.read_text().splitlines():
                if "swarm-agent-stats {" in line:
                    st = json.loads(line.split("swarm-agent-stats ", 1)[1])
                    cpu = st["cpu_ms"]
                    assert st["ticks"] > 0 and set(cpu) == {"receive", "control", "send",
                                                            "other", "total"}  # fmt: skip
                    assert cpu["control"] > 0 and cpu["send"] > 0 and cpu["receive"] > 0
                    assert abs(sum(v for k, v in cpu.items() if k != "total") - cpu["total"]) < 1e-3
    assert status[0] == status[1] == status[2]
    assert (status[0]["a1"], status[0]["late"], status[0]["dies"]) == ("arrived", "arrived",
                                                                       "failed")  # fmt: skip
    assert csv[0] == csv[1] == csv[2]
    rows = np.loadtxt(tmp_path / "k2" / "trajectories.csv", delimiter=",", skiprows=1,
                      usecols=(0, 2, 3))  # fmt: skip
    assert len(rows) > 100
