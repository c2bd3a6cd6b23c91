"""Receive-side network impairment: the wrapper's statistics, and a realtime run through it.

The statistics use :class:`~swarm.transport.inproc.InProcTransport` with a hand-stepped clock, so
they check the wrapper itself; the run uses real processes over Zenoh on loopback.
"""

from __future__ import annotations

import itertools
import json
import math
from pathlib import Path

import numpy as np
import pytest
from conftest import Procs, write_scenario

from swarm.agent.predict import compensate_peers
from swarm.agent.process import predict_own
from swarm.transport.impaired import ImpairedTransport, NetImpairment, impairment_rng
from swarm.transport.inproc import InProcBus
from swarm.wire.messages import FLAG_ACTIVE, FLAG_PARKED


class _Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def _pipe(imp: NetImpairment, seed: int) -> tuple[ImpairedTransport, _Clock, object]:
    bus = InProcBus()
    clock = _Clock()
    rx = ImpairedTransport(bus.endpoint(), imp, impairment_rng(seed, "a1"), clock=clock)
    return rx, clock, bus.endpoint()


def _run(imp: NetImpairment, seed: int, n: int = 2000, period: float = 0.002) -> tuple[
    list[int], list[float], ImpairedTransport
]:  # fmt: skip
    """Send ``n`` numbered messages every ``period`` [s]; drain every 0.5 ms; returns the
    received numbers in arrival order, their hold times [s] and the wrapper."""
    rx, clock, tx = _pipe(imp, seed)
    sub = rx.subscribe("k", capacity=10_000)
    got: list[int] = []
    step = 0.0005
    sent = 0
    end = n * period + (imp.delay_ms + imp.jitter_ms) * 1e-3 + 0.01
    while clock.t <= end:
        while sent < n and sent * period <= clock.t + 1e-12:
            tx.publish("k", sent.to_bytes(4, "little"))  # type: ignore[attr-defined]
            sent += 1
        got += [int.from_bytes(r.payload, "little") for r in sub.drain()]
        clock.t += step
    delays = list(sub.delays)  # type: ignore[attr-defined]
    return got, delays, rx


def test_loss_rate_within_binomial_bounds() -> None:
    n, p = 2000, 0.1
    got, _delays, rx = _run(NetImpairment(0.0, 0.0, p), seed=3, n=n)
    lost = n - len(got)
    sd = math.sqrt(n * p * (1 - p))
    assert abs(lost - n * p) <= 4 * sd, (lost, n * p, sd)
    assert rx.lost == lost and rx.delivered == len(got)
    assert len(set(got)) == len(got)  # no duplicates


def test_delays_within_delay_plus_jitter_and_jitter_reorders() -> None:
    imp = NetImpairment(100.0, 30.0, 0.0)
    got, delays, _rx = _run(imp, seed=1, n=1000)
    assert sorted(got) == list(range(1000))  # no loss: everything arrives
    d = np.array(delays)
    step = 0.0005  # drain granularity of the hand clock
    assert d.min() >= 0.100 - 1e-9 and d.max() <= 0.130 + step + 1e-9
    # Uniform jitter: the hold times fill [delay, delay + jitter], not a single value.
    assert np.percentile(d, 10) < 0.106 and np.percentile(d, 90) > 0.124
    inversions = sum(1 for a, b in itertools.pairwise(got) if b < a)
    assert inversions > 0  # 30 ms jitter on a 2 ms stream reorders, as UDP or Wi-Fi do


def test_same_seed_same_impairment_other_seed_differs() -> None:
    imp = NetImpairment(20.0, 30.0, 0.2)
    a = _run(imp, seed=7, n=500)
    b = _run(imp, seed=7, n=500)
    c = _run(imp, seed=8, n=500)
    assert a[0] == b[0] and a[1] == b[1]
    assert a[0] != c[0]
    # Another agent id gives another stream from the same run seed.
    s1 = impairment_rng(7, "a1").generate_state(4).tolist()
    s2 = impairment_rng(7, "a2").generate_state(4).tolist()
    assert s1 != s2 and s1 == impairment_rng(7, "a1").generate_state(4).tolist()


def test_queries_and_liveliness_are_delayed_not_lost() -> None:
    imp = NetImpairment(50.0, 0.0, 1.0)  # loss 1: every sample would be lost
    rx, clock, tx = _pipe(imp, seed=0)
    q = tx.serve("svc")  # type: ignore[attr-defined]
    live = rx.subscribe_liveliness("@alive/*")
    pending = rx.query("svc", b"ping", timeout=5.0)
    for incoming in q.drain():
        incoming.reply(b"pong")
    tok = tx.declare_token("@alive/x")  # type: ignore[attr-defined]
    assert pending.poll() is None and live.drain() == []
    assert rx.next_release() == pytest.approx(0.05)
    clock.t = 0.051
    assert pending.poll() == [b"pong"]
    assert [c.alive for c in live.drain()] == [True]
    tok.undeclare()
    sub = rx.subscribe("k")
    tx.publish("k", b"x")  # type: ignore[attr-defined]
    assert sub.drain() == [] and rx.lost == 1


def test_invalid_impairment_rejected() -> None:
    for bad in ((-1.0, 0.0, 0.0), (0.0, math.nan, 0.0), (0.0, 0.0, 1.5)):
        with pytest.raises(ValueError):
            NetImpairment(*bad)


def test_predict_own_follows_commands_with_bounded_acceleration() -> None:
    p, v = predict_own(np.zeros(2), np.zeros(2), 0.0, 1.0, [(0.0, np.array([1.0, 0.0]))], 3.0)
    # 1/3 s of acceleration to 1 m/s (1/6 m), then 2/3 s at 1 m/s.
    assert v == pytest.approx([1.0, 0.0], abs=1e-9)
    assert p[0] == pytest.approx(1 / 6 + 2 / 3, abs=0.01) and p[1] == pytest.approx(0.0)
    same = predict_own(np.ones(2), np.ones(2), 2.0, 2.0, [], 3.0)
    assert same[0].tolist() == [1.0, 1.0]


def test_a_body_parked_at_rest_does_not_grow_with_the_age_of_its_data() -> None:
    # Three peers seen 0.45 s ago: parked and frozen (the world never moves it again), parked
    # but still braking, and running at rest (it may start any moment).
    pos = np.array([[0.0, 0.0], [2.0, 0.0], [4.0, 0.0]])
    vel = np.array([[0.0, 0.0], [0.5, 0.0], [0.0, 0.0]])
    flags = np.array([FLAG_PARKED, FLAG_PARKED, FLAG_ACTIVE], dtype=np.uint8)
    ages = np.full(3, 0.45)
    p, r = compensate_peers(pos, vel, np.full(3, 0.3), ages, flags, 3.0, 1.0)
    grown = 0.3 + 0.5 * 3.0 * 0.45**2  # 0.60 m: a neighbour's goal 0.9 m away is out of reach
    assert r.tolist() == pytest.approx([0.3, grown, grown])
    assert p[1].tolist() == pytest.approx([2.0 + 0.5 * 0.45, 0.0])
    assert p[0].tolist() == [0.0, 0.0]
    same, _ = compensate_peers(pos, vel, np.full(3, 0.3), ages, flags, 3.0, 1.0, extrapolate=False)
    assert same.tolist() == pos.tolist()


FOUR_SWAP = """
[[agents]]
id = "a1"
start = [3.0, 6.0]
goal = [9.0, 6.0]
[[agents]]
id = "a2"
start = [9.0, 6.5]
goal = [3.0, 6.5]
[[agents]]
id = "a3"
start = [6.0, 3.0]
goal = [6.0, 9.0]
[[agents]]
id = "a4"
start = [6.5, 9.0]
goal = [6.5, 3.0]
"""


def test_realtime_four_agents_with_delay_jitter_loss(tmp_path: Path, procs: Procs) -> None:
    """Four agents cross in the middle, each receiving with 100 ms delay, 30 ms jitter and
    10 % loss: all arrive, no collision, and the agents measured the age of their data."""
    sc = write_scenario(
        tmp_path / "imp4.toml",
        FOUR_SWAP,
        time_limit=40.0,
        controller="dipole-flow",
        mode="realtime",
        extra="[network]\ndelay_ms = 100\njitter_ms = 30\nloss = 0.1\n",
    )
    out = tmp_path / "run"
    run = procs.swarm("run", str(sc), "--out", str(out), "--seed", "4", "--no-progress")
    assert run.wait(180) == 0, run.stderr.read() if run.stderr else ""
    rep = json.loads((out / "report.json").read_text())
    assert rep["collisions"] == {"agent_agent": 0, "agent_obstacle": 0, "agent_mover": 0}, rep[
        "collisions"
    ]
    assert rep["arrived"] == 4, [(a["id"], a["status"]) for a in rep["agents"]]
    logs = "".join((out / "logs" / f"a{k}.log").read_text() for k in range(1, 5))
    lost = [int(x.split("lost ")[1].split()[0]) for x in logs.splitlines() if "impairment" in x]
    assert len(lost) == 4 and sum(lost) > 0  # the impairment was applied, and it lost samples


@pytest.mark.slow
@pytest.mark.parametrize("scenario", ["circle16.toml", "corridor_swap.toml"])
def test_sixteen_circle_and_corridor_swap_impaired_realtime(
    tmp_path: Path, procs: Procs, scenario: str
) -> None:
    """The target: 100 ms delay, 30 ms jitter, 10 % loss, realtime, as processes: every agent
    arrives and nothing collides."""
    from conftest import ROOT

    out = tmp_path / "run"
    run = procs.swarm("run", str(ROOT / "scenarios" / scenario), "--out", str(out),
                      "--mode", "realtime", "--net-delay", "100", "--net-jitter", "30",
                      "--net-loss", "0.1", "--no-progress")  # fmt: skip
    assert run.wait(600) == 0, run.stderr.read() if run.stderr else ""
    rep = json.loads((out / "report.json").read_text())
    assert rep["collisions"] == {"agent_agent": 0, "agent_obstacle": 0, "agent_mover": 0}, rep[
        "collisions"
    ]
    assert rep["arrived"] == rep["total"], [(a["id"], a["status"]) for a in rep["agents"]]


def test_lockstep_outcome_unchanged_by_impairment(tmp_path: Path) -> None:
    """Lockstep waits for every answer and re-sends lost states: impairment costs wall time
    only, the trajectories stay the same (docs/runtime.md, "Lockstep + impairment")."""
    from swarm.runtime.inproc import run_inproc
    from swarm.scenario.loader import load_scenario

    agents = FOUR_SWAP.replace("9.0, 6.0", "5.0, 6.0").replace("3.0, 6.5", "7.0, 6.5")
    agents = agents.split('[[agents]]\nid = "a3"')[0]  # a1 and a2 only, 2 m apart head-on
    plain = write_scenario(tmp_path / "plain.toml", agents, time_limit=10.0)
    impaired = write_scenario(
        tmp_path / "imp.toml",
        agents,
        time_limit=10.0,
        extra="[network]\ndelay_ms = 20\njitter_ms = 10\nloss = 0.05\n",
    )
    a = run_inproc(load_scenario(plain), seed=2)
    b = run_inproc(load_scenario(impaired), seed=2)
    assert len(a.trajectories) > 20
    assert np.array_equal(a.trajectories, b.trajectories)
    assert [o.status for o in b.agents] == ["arrived", "arrived"]
