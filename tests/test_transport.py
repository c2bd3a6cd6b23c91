"""The transport interface: the in-memory one stepped by hand, and Zenoh on loopback."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from typing import Any

import pytest

from swarm.transport.base import Transport, key_matches
from swarm.transport.inproc import InProcBus
from swarm.transport.zenoh import ZenohOptions, ZenohTransport, _Doorbell, zenoh_config


def test_key_matching() -> None:
    assert key_matches("swarm/w/cmd/*", "swarm/w/cmd/a1")
    assert not key_matches("swarm/w/cmd/*", "swarm/w/cmd/a1/x")
    assert key_matches("swarm/**", "swarm/w/cmd/a1")
    assert not key_matches("**", "@swarm/w/alive/a1")
    assert key_matches("@swarm/w/alive/*", "@swarm/w/alive/a1")


def test_inproc_ring_keeps_newest() -> None:
    bus = InProcBus()
    a, b = bus.endpoint(), bus.endpoint()
    sub = b.subscribe("t/*", capacity=3)
    for i in range(5):
        a.publish(f"t/{i}", bytes([i]))
    got = sub.drain()
    assert [r.payload for r in got] == [b"\x02", b"\x03", b"\x04"]
    assert sub.dropped == 2
    assert sub.drain() == []


def test_inproc_query_and_liveliness() -> None:
    bus = InProcBus()
    world, agent = bus.endpoint(), bus.endpoint()
    q = world.serve("svc")
    pending = agent.query("svc", b"ping", timeout=5.0)
    assert pending.poll() is None
    for inc in q.drain():
        inc.reply(inc.payload + b"-pong")
    assert pending.poll() == [b"ping-pong"]
    assert agent.query("nobody", b"", timeout=5.0).poll() == []
    live = world.subscribe_liveliness("@x/*")
    tok = agent.declare_token("@x/a1")
    assert [(c.key, c.alive) for c in live.drain()] == [("@x/a1", True)]
    tok.undeclare()
    assert [(c.key, c.alive) for c in live.drain()] == [("@x/a1", False)]
    agent.declare_token("@x/a2")
    agent.close()  # like a process dying: its tokens go
    assert [(c.key, c.alive) for c in live.drain()] == [("@x/a2", True), ("@x/a2", False)]


@pytest.fixture
def pair(port: int) -> Iterator[tuple[Transport, Transport]]:
    ep = f"tcp/127.0.0.1:{port}"
    server = ZenohTransport(zenoh_config(ZenohOptions(listen=(ep,)), "world"))
    client = ZenohTransport(zenoh_config(ZenohOptions(connect=(ep,)), "agent"))
    try:
        yield server, client
    finally:
        client.close()
        server.close()


def _changes(live: Any, server: Transport) -> list[tuple[str, bool]]:
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline:
        got = [(c.key, c.alive) for c in live.drain()]
        if got:
            return got
        server.wait(0.1)
    return []


def test_zenoh_pubsub_query_liveliness(pair: tuple[Transport, Transport]) -> None:
    server, client = pair
    live = server.subscribe_liveliness("@t/alive/*")
    sub = server.subscribe("t/cmd/*", capacity=64)
    q = server.serve("t/svc")
    tok = client.declare_token("@t/alive/a1")
    assert _changes(live, server) == [("@t/alive/a1", True)]
    got: list[bytes] = []
    deadline = time.monotonic() + 10
    while len(got) < 5 and time.monotonic() < deadline:  # the route may take a moment
        client.publish("t/cmd/a1", b"x%d" % len(got))
        server.wait(0.1)
        got.extend(r.payload for r in sub.drain())
    assert len(got) >= 5
    pending = client.query("t/svc", b"hello", timeout=5.0)
    deadline = time.monotonic() + 10
    while pending.poll() is None:
        assert time.monotonic() < deadline
        for inc in q.drain():
            inc.reply(inc.payload.upper())
        client.wait(0.05)
    assert pending.poll() == [b"HELLO"]
    tok.undeclare()
    assert _changes(live, server) == [("@t/alive/a1", False)]


def test_zenoh_wait_returns_early_when_a_sample_arrives(
    pair: tuple[Transport, Transport],
) -> None:
    """``wait(20 s)`` returns as soon as a sample arrives (the doorbell), not after its timeout
    (a ``wait`` that always sleeps its full timeout would take 20 s here), and it waits when
    nothing comes (a ``wait`` that returns at once would spin). Deadlines only, with wide
    margins: a loaded 2-core machine delivers on loopback in well under 5 s."""
    server, client = pair
    sub = server.subscribe("t/early", capacity=4)
    deadline = time.monotonic() + 10  # the route is up: one sample goes through
    while not sub.drain():
        assert time.monotonic() < deadline, "no sample on loopback within 10 s"
        client.publish("t/early", b"0")
        server.wait(0.05)
    took = 0.0
    for _ in range(5):  # a straggler of the warm-up rings once more: forget it, wait again
        server.wait(0.0)
        sub.drain()
        t0 = time.monotonic()
        server.wait(0.3)  # nothing is sent: it waits (about) its timeout
        took = time.monotonic() - t0
        if took >= 0.25:
            break
    assert took >= 0.25, "wait returned at once with nothing arrived, five times"
    waiting = threading.Event()
    stop = threading.Event()

    def publish_while_waited() -> None:  # publishes until the waiter has seen a sample
        waiting.wait(10)
        while not stop.is_set():
            client.publish("t/early", b"1")
            stop.wait(0.1)

    th = threading.Thread(target=publish_while_waited, daemon=True)
    th.start()
    try:
        t0 = time.monotonic()
        waiting.set()
        server.wait(20.0)
        took = time.monotonic() - t0
    finally:
        stop.set()
        th.join(5)
    assert took < 5.0, f"wait(20) returned only after {took:.1f} s: no early wake"
    assert [r.payload for r in sub.drain()][:1] == [b"1"]


def test_zenoh_wait_wakes_on_message(pair: tuple[Transport, Transport]) -> None:
    server, client = pair
    sub = server.subscribe("t/x", capacity=4)
    deadline = time.monotonic() + 10
    while not sub.drain():
        assert time.monotonic() < deadline
        client.publish("t/x", b"1")
        server.wait(1.0)  # returns early when the sample arrives


def test_inproc_subscription_close_and_subscribers() -> None:
    bus = InProcBus()
    a, b = bus.endpoint(), bus.endpoint()
    assert not a.has_subscribers("t/1")
    sub = b.subscribe("t/*", capacity=8)
    assert a.has_subscribers("t/1") and not a.has_subscribers("u/1")
    a.publish("t/1", b"xy")
    sub.close()
    a.publish("t/1", b"z")
    assert [r.payload for r in sub.drain()] == [b"xy"]
    assert sub.traffic() == (1, 2)
    assert not a.has_subscribers("t/1")
    sub.close()  # idempotent


def _until(cond: Any, transport: Transport, timeout: float = 10.0) -> bool:
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            return False
        transport.wait(0.05)
    return True


def test_zenoh_subscription_close_and_matching(pair: tuple[Transport, Transport]) -> None:
    """Closing a subscription undeclares it (its pump ends, nothing more arrives) and the
    publisher's side sees that nobody listens any more."""
    server, client = pair
    assert not server.has_subscribers("m/1")
    sub = client.subscribe("m/*", capacity=8)
    assert _until(lambda: server.has_subscribers("m/1"), server)
    server.publish("m/1", b"a")
    assert _until(lambda: sub.received == 1, client)
    sub.close()
    assert _until(lambda: not server.has_subscribers("m/1"), server)
    server.publish("m/1", b"b")
    late = client.subscribe("m/2", capacity=8)  # the session still works
    assert _until(lambda: server.has_subscribers("m/2"), server)
    server.publish("m/2", b"c")
    assert _until(lambda: late.received == 1, client)
    assert [r.payload for r in sub.drain()] == [b"a"]


def test_the_doorbell_keeps_one_ring_and_wakes_a_waiter() -> None:
    bell = _Doorbell()
    for _ in range(3):
        bell.ring()  # rings before the wait collapse into one, kept for it
    assert bell._queue.qsize() == 1
    bell.wait(0.0)
    assert bell._queue.qsize() == 0 and not bell._rung
    bell.wait(0.0)  # nothing rang: returns without blocking
    woke = threading.Event()

    def waiter() -> None:
        bell.wait(60.0)
        woke.set()

    th = threading.Thread(target=waiter)
    th.start()
    bell.ring()
    assert woke.wait(30.0), "a ring did not wake the waiter"
    th.join(30.0)
    assert not bell._rung  # the next ring is queued again
