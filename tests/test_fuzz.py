"""Fuzz: malformed messages through real Zenoh into a running world and a running agent.

Valid encodings of every message type are mutated (truncated, bit-flipped, oversized, wrong
version, NaN/inf fields, wrong types, random bytes); every mutation the decoder rejects is
published on the keys the world and the agent subscribe, or sent as a query to the world's
spawn and map queryables. Afterwards both processes are alive and working (the agent arrives,
the world accepts a valid spawn), and the world's drop counters (its ``stats`` queryable) count
exactly the bad messages it was sent. A mutation that still decodes is not sent: the protocol
has no authentication, so a well-formed forged message is out of scope here.
"""

from __future__ import annotations

import json
import math
import os
import signal
import socket
import subprocess
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgpack
import numpy as np
import pytest
from conftest import OPEN_MAP, Procs, wait_for
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from swarm.transport.zenoh import ZenohOptions, open_transport
from swarm.wire import keys
from swarm.wire import messages as m

TIMEOUT = 90

finite = st.floats(-50, 50, allow_nan=False)
ids = st.from_regex(r"[a-z][a-z0-9]{0,6}", fullmatch=True)


@st.composite
def valid_messages(draw: st.DrawFn) -> m.Message:
    kind = draw(st.sampled_from(sorted(m._TYPES)))
    n = draw(st.integers(0, 4))
    if kind == "state":
        return m.State(draw(st.integers(0, 10**6)), draw(finite), tuple(f"p{i}" for i in range(n)),
                       np.full((n, 2), draw(finite)), np.zeros((n, 2)), np.full(n, 0.3),
                       np.ones(n, dtype=np.uint8), stamp=time.time())  # fmt: skip
    if kind == "cmd":
        return m.Command(draw(ids), draw(st.integers(0, 10**6)), (draw(finite), draw(finite)))
    if kind == "spawn":
        return m.SpawnRequest(draw(ids), (draw(finite), draw(finite)), (1.0, 1.0), 0.3, 1.0, "")
    if kind == "spawned":
        return m.SpawnReply(draw(ids), draw(st.booleans()), "x", params={"k1": draw(finite)})
    if kind == "map":
        return m.MapData(4, 2, 0.5, (0.0, 0.0), b"\x0f", 1, "fuzz")
    if kind == "plan":
        return m.Plan(draw(ids), np.full((n + 1, 2), draw(finite)), draw(finite))
    if kind == "event":
        return m.Event("collision", draw(finite), draw(st.integers(0, 99)), draw(ids), "d")
    if kind == "stats":
        return m.Stats("w", {"malformed": draw(st.integers(0, 9))}, n, 1, 0.5)
    return m.Control("end", "fuzz")


def _mutate(data: bytes, how: str, draw: Callable[..., Any]) -> bytes:
    if how == "truncate":
        return data[: draw(st.integers(0, max(0, len(data) - 1)))]
    if how == "bitflip":
        out = bytearray(data)
        for _ in range(draw(st.integers(1, 4))):
            i = draw(st.integers(0, len(out) - 1))
            out[i] ^= 1 << draw(st.integers(0, 7))
        return bytes(out)
    if how == "random":
        return bytes(draw(st.binary(max_size=300)))
    d: dict[str, Any] = msgpack.unpackb(data, raw=False)
    keys = [k for k in d if k not in ("v", "t")] or ["t"]
    key = draw(st.sampled_from(keys))
    if how == "version":
        d["v"] = draw(st.sampled_from([0, 2, 99, "1", True, None, 1.0]))
    elif how == "nonfinite":
        bad = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        if isinstance(d.get(key), bytes) and len(d[key]) >= 8:
            raw = bytearray(d[key])
            raw[:8] = np.float64(bad).tobytes()
            d[key] = bytes(raw)
        else:
            d[key] = bad if not isinstance(d.get(key), list) else [bad, 0.0]
    elif how == "wrongtype":
        d[key] = draw(st.sampled_from([None, True, "s", b"\x00", [1, "x"], {"a": 1}, 2**63]))
    elif how == "missing":
        d.pop(key, None)
    return bytes(msgpack.packb(d, use_bin_type=True))


MUTATIONS = ["truncate", "bitflip", "random", "version", "nonfinite", "wrongtype", "missing"]


def _stats(t: Any, world: str) -> m.Stats:
    pending = t.query(keys.stats_key(world), b"", 20.0)
    deadline = time.monotonic() + 30
    while (replies := pending.poll()) is None:
        if time.monotonic() > deadline:
            pytest.fail("no reply from the stats queryable")
        t.wait(0.05)
    msg = m.decode(replies[0])
    assert isinstance(msg, m.Stats)
    return msg


def _query(t: Any, key: str, payload: bytes) -> list[bytes]:
    pending = t.query(key, payload, 20.0)
    deadline = time.monotonic() + 30
    while (replies := pending.poll()) is None:
        if time.monotonic() > deadline:
            pytest.fail(f"no answer on {key}")
        t.wait(0.05)
    out: list[bytes] = replies
    return out


def test_fuzz_world_and_agent_over_zenoh(tmp_path: Path, procs: Procs, port: int) -> None:
    ep = f"tcp/127.0.0.1:{port}"
    w = "fz"
    out = tmp_path / "fz"
    world = procs.swarm("world", "--map", str(OPEN_MAP), "--resolution", "0.1", "--name", w,
                        "--listen", ep, "--out", str(out), "--clock", "realtime",
                        "--controller", "flow")  # fmt: skip
    # Peers do not relay for each other: the agent also listens, and the test connects to both.
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        agent_ep = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
    agent = procs.swarm("agent", "--id", "a1", "--start", "3,3", "--goal", "9,3",
                        "--max-speed", "0.4", "--name", w, "--connect", ep,
                        "--listen", agent_ep)  # fmt: skip
    t = open_transport(ZenohOptions(connect=(ep, agent_ep)), "agent")
    try:
        states = t.subscribe(keys.state_key(w), capacity=2)
        wait_for(lambda: any(b"a1" in s.payload for s in states.drain()), TIMEOUT,
                 "the agent's body in a state")  # fmt: skip
        sent = {"world": 0, "agent": 0}

        @settings(max_examples=200, deadline=None, database=None,
                  suppress_health_check=list(HealthCheck))  # fmt: skip
        @given(valid_messages(), st.sampled_from(MUTATIONS), st.data())
        def fuzz(msg: m.Message, how: str, data: st.DataObject) -> None:
            bad = _mutate(m.encode(msg), how, data.draw)
            try:
                m.decode(bad)
                return  # still a valid message: not this test's business
            except m.MessageError:
                pass
            target = data.draw(
                st.sampled_from(["cmd", "plan", "control", "spawn", "map", "state", "events"])
            )
            if target in ("state", "events"):  # the state tile the agent is in (8 m tiles)
                key = (keys.state_tile_key(w, 0, 0) if target == "state"
                       else keys.agent_events_key(w, "a1"))  # fmt: skip
                t.publish(key, bad)
                sent["agent"] += 1
                return
            if target == "map":
                assert m.decode(_query(t, keys.map_key(w), bad)[0]).TAG == "map"
                return
            if target == "spawn":
                assert _query(t, keys.spawn_key(w), bad) == []  # an error reply, no SpawnReply
            else:
                key = {"cmd": keys.cmd_key(w, "a1"), "plan": keys.plan_key(w, "a1"),
                       "control": keys.control_key(w)}[target]  # fmt: skip
                t.publish(key, bad)
            sent["world"] += 1
            want = sent["world"]
            wait_for(lambda: sum(_stats(t, w).dropped.values()) >= want, 30,
                     "the world to count the drop")  # fmt: skip

        fuzz()
        # Oversized, once per key family.
        huge = b"\xc4" + b"\x00" * (m.MAX_MESSAGE_BYTES + 16)
        t.publish(keys.cmd_key(w, "a1"), huge)
        t.publish(keys.state_tile_key(w, 0, 0), huge)
        sent["world"] += 1
        sent["agent"] += 1
        final = sent["world"]
        wait_for(lambda: sum(_stats(t, w).dropped.values()) >= final, 30, "the oversized drop")
        counts = _stats(t, w).dropped
        assert sum(counts.values()) == sent["world"], (counts, sent)
        assert {"malformed", "oversized"} <= set(counts), counts
        # Both still work: the agent arrives, the world takes a valid spawn.
        assert agent.wait(TIMEOUT) == 0, agent.stderr.read() if agent.stderr else ""
        err = agent.stderr.read() if agent.stderr else ""
        dropped = [int(x.split("dropped ")[1].split()[0]) for x in err.splitlines()
                   if "bad messages" in x]  # fmt: skip
        assert dropped and 0 < dropped[0] <= sent["agent"], (err, sent)
        late = procs.swarm("agent", "--id", "a2", "--start", "3,6", "--goal", "5,6",
                           "--name", w, "--connect", ep)  # fmt: skip
        assert late.wait(TIMEOUT) == 0, late.stderr.read() if late.stderr else ""
    finally:
        t.close()
    os.kill(world.pid, signal.SIGTERM)
    assert world.wait(TIMEOUT) == 0
    rep = json.loads((out / "report.json").read_text())
    assert sum(rep["extra"]["dropped_messages"].values()) == sent["world"]
    assert {a["id"]: a["status"] for a in rep["agents"]} == {"a1": "arrived", "a2": "arrived"}
    for p in procs.procs:
        try:
            p.wait(15)
        except subprocess.TimeoutExpired:
            pytest.fail(f"process {p.pid} still running")


def test_stats_round_trip_and_rejection() -> None:
    s = m.Stats("w", {"malformed": 3}, 2, 10, 0.5)
    assert m.decode(m.encode(s)) == s
    raw: dict[str, Any] = msgpack.unpackb(m.encode(s))
    raw["dropped"] = {"malformed": -1}
    with pytest.raises(m.MessageError):
        m.decode(msgpack.packb(raw))
