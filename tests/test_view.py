"""swarm view's model (merge by tick, statuses, rate) and its page server (SSE, slow clients)."""

from __future__ import annotations

import json
import socket
import time
import urllib.request

import numpy as np
import pytest
from conftest import OPEN_MAP, Procs

from swarm.transport.inproc import InProcBus
from swarm.view.live import live_page
from swarm.view.model import LiveModel
from swarm.view.observer import LiveObserver
from swarm.view.server import ViewServer
from swarm.wire import keys
from swarm.wire import messages as m


def _state(tick: int, ids: list[str], x: float, tile: str = "") -> m.State:
    n = len(ids)
    return m.State(tick, tick * 0.05, tuple(ids), [[x, float(k)] for k in range(n)],
                   [[0.0, 0.0]] * n, [0.3] * n, [m.FLAG_ACTIVE] * n, tile=tile,
                   stamp=time.time())  # fmt: skip


def test_tiles_of_a_tick_merge_and_older_ticks_never_overwrite() -> None:
    model = LiveModel("w")
    now = time.time()
    model.on_state(_state(5, ["a1", "a2"], 1.0, tile="0/0"), now)
    model.on_state(_state(5, ["a3"], 2.0, tile="1/0"), now)  # the other tile of tick 5
    assert set(model.bodies) == {"a1", "a2", "a3"} and model.tick == 5
    model.on_state(_state(6, ["a3"], 3.0, tile="1/0"), now)
    model.on_state(_state(4, ["a1", "a3"], 9.0, tile="0/0"), now)  # late: ignored
    assert model.bodies["a1"].x == 1.0 and model.bodies["a3"].x == 3.0
    assert model.bodies["a3"].tick == 6 and model.bodies["a1"].tick == 5
    model.on_state(_state(6, ["a1", "a2", "a3"], 4.0), now)  # a full state of tick 6
    assert {b.x for b in model.bodies.values()} == {4.0}


def test_events_give_statuses_and_contact_marks() -> None:
    model = LiveModel("w")
    model.on_state(_state(1, ["a1", "a2"], 1.0), time.time())
    model.on_event(m.Event("arrived", 1.0, 20, "a1"))
    model.on_event(m.Event("lost", 1.5, 30, "a2", "its process died"))
    model.on_event(m.Event("collision", 1.6, 31, "a2", "1 new contact(s)"))
    model.on_event(m.Event("schedule", 1.6, 31, "a3", "spawn"))  # the launcher's business
    f = model.frame(time.time())
    assert {a[0]: a[4] for a in f["agents"]} == {"a1": "arrived", "a2": "lost"}
    assert f["counts"] == {"arrived": 1, "lost": 1}
    assert f["contacts"] == [[1.6, 1.0, 1.0]]
    assert [e[2] for e in f["events"]] == ["arrived", "lost", "collision"]


def test_tick_rate_and_data_age() -> None:
    model = LiveModel("w")
    t0 = 1000.0
    for k in range(21):  # 20 ticks in 1 s of wall time
        st = _state(k, ["a1"], 1.0)
        model.on_state(m.State(k, k * 0.05, st.ids, st.positions, st.velocities, st.radii,
                               st.flags, stamp=t0 + k * 0.05), t0 + k * 0.05 + 0.01)  # fmt: skip
    rate, speed = model.tick_rate()
    assert rate == pytest.approx(20.0) and speed == pytest.approx(1.0)
    f = model.frame(t0 + 1.0 + 0.25)
    assert f["agents"][0][5] == 250  # [ms] since the world stamped the newest state
    assert f["rate"] == pytest.approx(20.0)


def test_the_observer_hears_the_world_over_the_transport() -> None:
    bus = InProcBus()
    world, view = bus.endpoint(), bus.endpoint()
    model = LiveModel("w")
    obs = LiveObserver(view, "w", model)
    world.publish(keys.state_key("w"), m.encode(_state(3, ["a1"], 1.0)))
    world.publish("swarm/w/state/2/7", m.encode(_state(3, ["b1"], 2.0, tile="2/7")))
    world.publish(keys.relayed_plan_key("w", "a1"),
                  m.encode(m.Plan("a1", np.array([[0.0, 0.0], [4.0, 1.0]]), 4.12)))  # fmt: skip
    world.publish(keys.events_key("w"), b"not msgpack")  # dropped and counted, no crash
    obs.poll()
    assert set(model.bodies) == {"a1", "b1"}
    assert model.goals == {"a1": [4.0, 1.0]} and model.dropped == 1


def _read_events(resp: object, n: int, timeout: float = 10.0) -> list[dict[str, object]]:
    out: list[dict[str, object]] = []
    deadline = time.monotonic() + timeout
    while len(out) < n and time.monotonic() < deadline:
        line = resp.readline().decode()  # type: ignore[attr-defined]
        if line.startswith("data: "):
            out.append(json.loads(line[6:]))
    return out


def test_the_page_and_the_stream_and_a_browser_that_never_reads() -> None:
    server = ViewServer("127.0.0.1", 0, live_page("w"))
    try:
        page = urllib.request.urlopen(server.url, timeout=5).read().decode()
        assert "swarm view" in page and "EventSource" in page and "http" not in page.split(
            "<body>")[1]  # fmt: skip
        # a browser that connects and never reads: the publisher must not wait for it
        stuck = socket.create_connection(("127.0.0.1", server.port))
        stuck.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        stuck.sendall(b"GET /stream HTTP/1.1\r\nHost: x\r\n\r\n")
        resp = urllib.request.urlopen(server.url + "stream", timeout=10)
        model = LiveModel("w")
        model.on_state(_state(1, ["a1"], 1.0), time.time())
        big = {"type": "frame", "pad": "x" * 200_000}
        t0 = time.perf_counter()
        for k in range(200):  # 40 MB for the stuck browser, which reads none of it
            server.publish(dict(big, k=k) if k < 199 else model.frame(time.time()),
                           model.paths_message() if k == 0 else None,
                           model.map_message() if k == 0 else None)  # fmt: skip
        # no back-pressure from browsers (a blocked publisher would hang; the bound is loose
        # for a starved machine)
        assert time.perf_counter() - t0 < 30.0
        got = _read_events(resp, 3)
        assert [g["type"] for g in got][:2] == ["map", "paths"]
        # the reading browser skips what it had no time for and gets the newest frame
        while got[-1].get("tick") != 1:
            got += _read_events(resp, 1)
        assert len(got) < 200
        state = json.loads(urllib.request.urlopen(server.url + "state.json", timeout=5).read())
        assert state["frame"]["agents"][0][0] == "a1"
        resp.close()
        stuck.close()
    finally:
        server.close()


def _ws_messages(port: int, until: str, timeout: float = 30.0) -> list[dict[str, object]]:
    """Text messages of a Foxglove WebSocket server (a minimal RFC 6455 client) until one
    contains ``until``."""
    import base64
    import os

    sock = socket.create_connection(("127.0.0.1", port), timeout=timeout)
    key = base64.b64encode(os.urandom(16)).decode()
    sock.sendall(
        f"GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\n"
        f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
        "Sec-WebSocket-Protocol: foxglove.sdk.v1, foxglove.websocket.v1\r\n\r\n".encode()
    )
    buf = b""
    while b"\r\n\r\n" not in buf:
        buf += sock.recv(4096)
    head, buf = buf.split(b"\r\n\r\n", 1)
    assert head.startswith(b"HTTP/1.1 101"), head

    def need(n: int) -> bytes:
        nonlocal buf
        while len(buf) < n:
            chunk = sock.recv(65536)
            assert chunk, "the server closed the connection"
            buf += chunk
        out, buf = buf[:n], buf[n:]
        return out

    messages: list[dict[str, object]] = []
    deadline = time.monotonic() + timeout
    try:
        while time.monotonic() < deadline:
            b0, b1 = need(2)
            n = b1 & 0x7F
            if n == 126:
                n = int.from_bytes(need(2), "big")
            elif n == 127:
                n = int.from_bytes(need(8), "big")
            payload = need(n)
            if b0 & 0x0F == 1:  # text: a JSON control message
                messages.append(json.loads(payload))
                if until in payload.decode():
                    return messages
    finally:
        sock.close()
    pytest.fail(f"no message with {until!r} in {timeout} s: {messages}")


def test_swarm_view_serves_foxglove_and_refuses_a_taken_port(procs: Procs, port: int) -> None:
    endpoint = f"tcp/127.0.0.1:{port}"
    procs.swarm("world", "--map", str(OPEN_MAP), "--resolution", "0.1", "--name", "fx",
                "--listen", endpoint)  # fmt: skip
    view = procs.swarm("view", "--name", "fx", "--connect", endpoint, "--port", "0",
                       "--foxglove", "--foxglove-port", "0")  # fmt: skip
    assert view.stdout is not None
    page = view.stdout.readline().split()[2]
    ws = view.stdout.readline()
    assert ws.startswith("swarm view: Foxglove WebSocket ws://127.0.0.1:"), ws
    fox_port = int(ws.rsplit(":", 1)[1])
    got = _ws_messages(fox_port, "/world/bodies")
    assert got[0]["op"] == "serverInfo"
    topics = {c["topic"]: c["schemaName"] for m in got if m.get("op") == "advertise"
              for c in m["channels"]}  # type: ignore[attr-defined]  # fmt: skip
    assert topics["/world/bodies"] == "foxglove.SceneUpdate"
    taken = int(page.rsplit(":", 1)[1].strip("/"))
    again = procs.swarm("view", "--name", "fx", "--connect", endpoint, "--port", str(taken))
    _, err = again.communicate(timeout=60)
    assert again.returncode == 2 and "--host/--port" in err and "another --port" in err
