"""Access control at the router (config/router-acl.json5): agents' credentials cannot
impersonate the world.

A real ``swarm router`` with that file and a password dictionary; a world with the ``world``
user and two agents with the ``robot`` user. While they run, the test's own session, logged in
as ``robot``, keeps spoofing the world: states with a body of its own, an ``ended`` event, a
``Control("end")``, the world's liveliness token (of a world name nobody uses), a spawn
queryable and a plan relayed as the world relays them to ``swarm view``. An observer (also
``robot``; the relayed plans through a ``world`` session, as a trusted view would watch them)
must see none of it, the agents arrive and the world runs on. Then the same spoofs with the
``world`` user do get through: the observer would have seen them.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from conftest import OPEN_MAP, ROOT, Procs, wait_for

from swarm.transport.zenoh import ZenohOptions, ZenohTransport, open_transport
from swarm.wire import keys
from swarm.wire import messages as m

ACL = ROOT / "config" / "router-acl.json5"
TIMEOUT = 120
W = "acl"
GHOST = "ghost"  # a world name nobody runs: its token can only come from the spoofer
USERS = {"world": "w0rld-pw", "robot": "r0bot-pw"}


def _session(ep: str, user: str) -> ZenohTransport:
    return open_transport(
        ZenohOptions(mode="client", connect=(ep,), user=user, password=USERS[user]), "agent"
    )


class Spoofer:
    """Everything only the world may send, from one session."""

    def __init__(self, transport: ZenohTransport) -> None:
        self.t = transport
        self.spawn = transport.serve(keys.spawn_key(W))
        self.token = transport.declare_token(keys.world_alive_key(GHOST))

    def send(self, tick: int) -> None:
        fake = m.State(10_000 + tick, 99.0, ("spoof",), np.array([[5.0, 3.0]]),
                       np.zeros((1, 2)), np.array([0.3]), np.array([m.FLAG_ACTIVE]))  # fmt: skip
        self.t.publish(keys.state_key(W), m.encode(fake))
        self.t.publish(keys.events_key(W), m.encode(m.Event("ended", 0.0, 0, "", "SPOOF")))
        self.t.publish(keys.control_key(W), m.encode(m.Control("end", "SPOOF")))
        fake_plan = m.Plan("spoof", np.array([[1.0, 1.0], [2.0, 2.0]]), 1.4)
        self.t.publish(keys.relayed_plan_key(W, "spoof"), m.encode(fake_plan))
        for q in self.spawn.drain():
            q.reply(m.encode(m.SpawnReply("a1", False, "SPOOF")))


class Observer:
    """What an agent would receive: states, events, the ghost world's token."""

    def __init__(self, transport: ZenohTransport, viewer: ZenohTransport) -> None:
        self.t = transport
        self.viewer = viewer
        self._paths = viewer.subscribe(keys.relayed_plan_wildcard(W), capacity=1024)
        self._states = transport.subscribe(keys.state_key(W), capacity=1024)
        self._events = transport.subscribe(keys.events_key(W), capacity=1024)
        self._ghost = transport.subscribe_liveliness(keys.world_alive_key(GHOST), history=True)
        self.spoofed: list[str] = []
        self.real_states = 0

    def pump(self) -> None:
        for item in self._states.drain():
            st = m.decode(item.payload)
            if isinstance(st, m.State) and "spoof" in st.ids:
                self.spoofed.append("state")
            else:
                self.real_states += 1
        for item in self._events.drain():
            ev = m.decode(item.payload)
            if isinstance(ev, m.Event) and ev.detail == "SPOOF":
                self.spoofed.append("event")
        self.spoofed += ["token" for c in self._ghost.drain() if c.alive]
        for item in self._paths.drain():
            plan = m.decode(item.payload)
            if isinstance(plan, m.Plan) and plan.id == "spoof":
                self.spoofed.append("plan")


@pytest.fixture
def sessions() -> Iterator[list[ZenohTransport]]:
    made: list[ZenohTransport] = []
    try:
        yield made
    finally:
        for t in made:
            t.close()


def test_agent_credentials_cannot_impersonate_the_world(
    tmp_path: Path, procs: Procs, port: int, sessions: list[ZenohTransport]
) -> None:
    users = tmp_path / "users.txt"
    users.write_text("".join(f"{u}:{p}\n" for u, p in USERS.items()))
    ep = f"tcp/127.0.0.1:{port}"
    router = procs.swarm("router", "--listen", ep, "--zenoh-config", str(ACL),
                         "--auth-dictionary", str(users))  # fmt: skip
    assert router.stdout is not None
    wait_for(lambda: router.stdout.readline().startswith("swarm router: ready"), 60, "router")

    def creds(user: str) -> dict[str, str]:
        return {"SWARM_USER": user, "SWARM_PASSWORD": USERS[user]}

    out = tmp_path / "run"
    world = procs.start(
        [*_swarm(), "world", "--map", str(OPEN_MAP), "--resolution", "0.1", "--name", W,
         "--mode", "client", "--connect", ep, "--out", str(out), "--controller", "flow"],
        env=creds("world"),
    )  # fmt: skip
    spoof = Spoofer(_session(ep, "robot"))
    observer = Observer(_session(ep, "robot"), _session(ep, "world"))
    sessions += [spoof.t, observer.t, observer.viewer]
    agents = {}
    for aid, y in (("a1", 3), ("a2", 6)):
        agents[aid] = procs.start(
            [*_swarm(), "agent", "--id", aid, "--start", f"3,{y}", "--goal", f"9,{y}",
             "--name", W, "--mode", "client", "--connect", ep],
            env=creds("robot"),
        )  # fmt: skip
    tick = 0
    while any(p.poll() is None for p in agents.values()):
        spoof.send(tick)
        observer.pump()
        tick += 1
        assert tick < TIMEOUT * 20, "the agents did not finish"
        time.sleep(0.05)  # the spoofer's send period
    for aid, p in agents.items():
        assert p.returncode == 0, (aid, p.stderr.read() if p.stderr else "")
    observer.pump()
    assert observer.real_states > 0, "the observer heard nothing at all"
    assert observer.spoofed == [], f"spoofs from robot credentials got through: {observer.spoofed}"
    assert world.poll() is None, "the world obeyed a spoofed end"
    # The same spoofs from the world's credentials reach the observer: it would have seen them.
    honest = Spoofer(_session(ep, "world"))
    sessions.append(honest.t)

    def seen() -> bool:
        honest.send(0)
        observer.pump()
        return {"state", "event", "token", "plan"} <= set(observer.spoofed)

    wait_for(seen, 30, "spoofs from world credentials to reach the observer")
    world.wait(TIMEOUT)  # the world did obey that end
    rep: dict[str, Any] = json.loads((out / "report.json").read_text())
    assert {a["id"]: a["status"] for a in rep["agents"]} == {"a1": "arrived", "a2": "arrived"}
    assert rep["extra"]["end_reason"] == "SPOOF"


def _swarm() -> list[str]:
    return [sys.executable, "-m", "swarm"]
