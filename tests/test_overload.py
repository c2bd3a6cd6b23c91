"""Graceful overload, stepped by hand in-process with a fake wall clock: a starved agent is late,
not lost; a hung one (silent while the world keeps time) is lost; a token that goes while the
world is starved (a link whose lease expired) is waited for; a realtime world starts its clock
only once the agents due at the start are ready."""

from __future__ import annotations

import numpy as np
from conftest import OPEN_MAP

from swarm.agent.process import AgentConfig, AgentProcess
from swarm.core.maps import load_map
from swarm.scenario.spec import AgentSpec
from swarm.transport.inproc import InProcBus
from swarm.wire import keys
from swarm.wire import messages as m
from world.process import WorldConfig, WorldProcess
from world.timeliness import POLL_EVERY, Timeliness


def _setup(
    t: list[float], schedule: tuple[AgentSpec, ...] = ()
) -> tuple[InProcBus, WorldProcess, WorldConfig]:
    bus = InProcBus()
    cfg = WorldConfig(load_map(OPEN_MAP, resolution=0.1), name="o", mode="realtime",
                      time_limit=None, end_when_done=False, schedule=schedule)  # fmt: skip
    return bus, WorldProcess(cfg, bus.endpoint(), clock=lambda: t[0]), cfg


def _agent(bus: InProcBus, t: list[float], agent_id: str, y: float) -> AgentProcess:
    cfg = AgentConfig(agent_id, (3.0, y), (20.0, y), controller="flow", world="o")
    return AgentProcess(cfg, bus.endpoint(), clock=lambda: t[0])


def _speed(world: WorldProcess, agent_id: str) -> float:
    st = world.world.state()
    return float(np.hypot(*st.velocities[st.ids.index(agent_id)]))


def test_a_starved_agent_is_late_not_lost_and_a_hung_one_is_lost() -> None:
    t = [0.0]
    bus, world, cfg = _setup(t)
    slow, hung = _agent(bus, t, "slow", 3.0), _agent(bus, t, "hung", 6.0)
    try:
        while min(_speed(world, a) if a in world.world else 0.0 for a in ("slow", "hung")) < 0.5:
            world.poll()
            assert slow.poll() is None and hung.poll() is None
            t[0] += 0.01
            assert t[0] < 30
        # Overload: the world itself polls only every 0.3 s (a tick period is 0.05 s) and
        # neither agent runs for 12 s: both are braked, neither is lost.
        t0 = t[0]
        while t[0] < t0 + 12.0:
            t[0] += 0.3
            world.poll()
        assert world.agents["slow"].status == "running"
        assert world.agents["hung"].status == "running"
        assert _speed(world, "slow") < 1e-6 and _speed(world, "hung") < 1e-6  # watchdog
        assert world.timeliness.world_late_ticks > 0
        # The machine recovers: the world keeps time again. "slow" answers, if only now and
        # then (every 2 s, late); "hung" never does: lost after silence_timeout of on-time world.
        t1 = t[0]
        next_answer = t[0]
        while world.agents["hung"].status == "running" and t[0] < t1 + 20:
            world.poll()
            if t[0] >= next_answer:
                assert slow.poll() is None
                next_answer = t[0] + 2.0
            t[0] += 0.01
        assert world.agents["hung"].status == "lost"
        assert t[0] - t1 >= cfg.silence_timeout
        assert "kept time" in (world.agents["hung"].reason or "")
        assert world.agents["slow"].status == "running"
    finally:
        slow.close()
        hung.close()
        world.close()


def _token_again(agent: AgentProcess) -> None:
    """What Zenoh does when it reopens a link: the agent's token is declared again."""
    agent._token = agent.transport.declare_token(keys.alive_key("o", agent.config.id))


def test_a_token_gone_while_the_world_is_starved_is_waited_for() -> None:
    """A link starved for its lease is closed and reopened, and its tokens go and come back
    (a host of 100 agents was declared lost so at 1000 agents, docs/results.md "Scale"). While
    the world keeps time a token that goes is a loss at once, as the dropout tests require;
    while the world itself is starved it is waited for, up to ``overload_grace``."""
    t = [0.0]
    bus, world, cfg = _setup(t)
    ids = ("calm", "flap", "dead")
    agents = {a: _agent(bus, t, a, 3.0 + 3 * k) for k, a in enumerate(ids)}
    try:
        while min(_speed(world, a) if a in world.world else 0.0 for a in ids) < 0.5:
            world.poll()
            for a in agents.values():
                assert a.poll() is None
            t[0] += 0.01
            assert t[0] < 30
        assert world.timeliness.overloaded(t[0]) is None  # on time
        agents["calm"]._token.undeclare()  # the world keeps time: lost at once
        world.poll()
        assert world.agents["calm"].status == "lost"
        t0 = t[0]
        while t[0] < t0 + 3.0:  # starved: the world polls every 0.3 s (a tick is 0.05 s)
            t[0] += 0.3
            world.poll()
        share = world.timeliness.overloaded(t[0])
        assert share is not None and share < 0.5
        went = t[0]
        agents["flap"]._token.undeclare()
        agents["dead"]._token.undeclare()
        while t[0] < went + 2.0:
            t[0] += 0.3
            world.poll()
            assert world.agents["flap"].status == world.agents["dead"].status == "running"
        _token_again(agents["flap"])  # the link is back
        while t[0] < went + cfg.overload_grace + 1.0:
            t[0] += 0.3
            world.poll()
        assert world.agents["flap"].status == "running"
        assert world.agents["dead"].status == "lost"
        assert f"did not come back in {cfg.overload_grace:g} s" in (world.agents["dead"].reason
                                                                    or "")  # fmt: skip
        assert _speed(world, "dead") < 1e-6  # braked by the watchdog while it was waited for
        assert world.timeliness.extra()["link_flaps"] == 1
        t1 = t[0]
        while t[0] < t1 + 3.0:  # the machine recovers: the agent drives on
            world.poll()
            assert agents["flap"].poll() is None
            t[0] += 0.01
        assert world.agents["flap"].status == "running" and _speed(world, "flap") > 0.5
    finally:
        for a in agents.values():
            a.close()
        world.close()


_EARLY_LATE = (
    AgentSpec("early", (3.0, 3.0), (20.0, 3.0)),
    AgentSpec("late", (3.0, 6.0), (20.0, 6.0)),
)


def _held_with_one(t: list[float]) -> tuple[WorldProcess, AgentProcess]:
    """A realtime world holding its clock for "late"; "early" spawned and driving."""
    bus, world, _cfg = _setup(t, _EARLY_LATE)
    early = _agent(bus, t, "early", 3.0)
    while early._phase != "run" and t[0] < 10:
        world.poll()
        assert early.poll() is None
        t[0] += 0.01
    assert world.timeliness.started is None and world.agents["early"].status == "running"
    return world, early


def test_a_token_gone_while_the_world_is_starved_at_the_start_is_waited_for() -> None:
    """Before its clock runs (waiting for the agents due at the start: seconds for 1000 agents
    in hosts, on a machine at its limit) the world has no ticks to tell an overload by: its late
    polls tell it."""
    t = [0.0]
    world, early = _held_with_one(t)
    try:
        early._token.undeclare()  # on time: lost at once, as before the clock runs
        early._token = None
        world.poll()
        assert world.agents["early"].status == "lost"
    finally:
        early.close()
        world.close()
    t = [0.0]
    world, early = _held_with_one(t)
    try:
        t0 = t[0]
        while t[0] < t0 + 2.5:  # starved while holding its clock
            t[0] += 0.3
            world.poll()
        assert world.timeliness.overloaded(t[0]) is not None
        early._token.undeclare()
        for _ in range(5):
            t[0] += 0.3
            world.poll()
        assert world.agents["early"].status == "running"
        _token_again(early)
        world.poll()
        assert world.agents["early"].status == "running"
        assert world.timeliness.link_flaps == 1
    finally:
        early.close()
        world.close()


def test_the_realtime_clock_starts_once_the_agents_due_are_ready() -> None:
    t = [0.0]
    specs = tuple(AgentSpec(f"r{k}", (3.0, 3.0 + 3 * k), (20.0, 3.0 + 3 * k)) for k in range(3))
    bus, world, _cfg = _setup(t, specs)
    watcher = bus.endpoint()
    events = watcher.subscribe(keys.events_key("o"), capacity=1000)
    agents: list[AgentProcess] = []
    try:
        for k in range(300):  # 3 s: the processes start one after the other, slowly
            if k in (0, 100, 200):
                agents.append(_agent(bus, t, f"r{len(agents)}", 3.0 + 3 * len(agents)))
            world.poll()
            for a in agents:
                assert a.poll() is None
            t[0] += 0.01
            if len(agents) < 3:
                assert world.tick == 0 and world.time == 0.0  # held at the start
            if k == 99:  # r0 got its body and planned while the others still start
                assert "r0" in world.agents and agents[0]._phase == "run"
        for _ in range(100):
            world.poll()
            for a in agents:
                a.poll()
            t[0] += 0.01
        assert world.tick > 0
        started = [m.decode(e.payload) for e in events.drain()]
        started = [e for e in started if isinstance(e, m.Event) and e.kind == "started"]
        assert len(started) == 1 and "3 agents ready" in started[0].detail
        record = world.record()
        extra = record.extra
        assert 2.0 <= extra["startup_s"] < 3.5
        at_start = record.trajectories[record.trajectories[:, 0] == 0.0]
        assert sorted(at_start[:, 1].tolist()) == [0.0, 1.0, 2.0]  # tick 0 recorded once
        assert extra["ticks_answered"]["expected"] > 0
    finally:
        for a in agents:
            a.close()
        world.close()


def test_an_agent_that_could_not_listen_does_not_call_the_world_gone(monkeypatch) -> None:  # type: ignore[no-untyped-def]
    # A start-up storm: agent p's first plan takes 15 s (longer than world_timeout, 10 s), and
    # the starved world polls only every 0.5 s, so nothing new waits in p's inbox when it looks
    # again. Not having listened is not the world's silence: p drives on, no re-spawn.
    from swarm.agent.replan import PathKeeper

    t = [0.0]
    specs = (AgentSpec("p", (3.0, 3.0), (20.0, 3.0)), AgentSpec("q", (3.0, 6.0), (20.0, 6.0)))
    bus, world, _cfg = _setup(t, specs)
    first = PathKeeper.first

    def slow_first(self: PathKeeper, start: tuple[float, float]) -> str:
        if self.name == "p":
            t[0] += 15.0
        return first(self, start)

    monkeypatch.setattr(PathKeeper, "first", slow_first)
    p, q = _agent(bus, t, "p", 3.0), _agent(bus, t, "q", 6.0)
    try:
        for k in range(1000):  # 10 s after the stall
            if k % 50 == 0:
                world.poll()
            assert p.poll() is None and q.poll() is None
            t[0] += 0.01
        assert p.respawns == 0 and p._phase == "run"  # the phase is what we test
        assert world.tick > 0 and world.agents["p"].answered > 0
    finally:
        p.close()
        q.close()
        world.close()


def test_the_world_tells_starvation_by_its_pace_not_by_its_own_sleep() -> None:
    """Ticks at two thirds of the rate (polls every 1.5 periods, none of them a stall) are an
    overload; a world that sleeps its longest poll interval at a high rate (40 Hz, period 25 ms,
    polls every 50 ms while it holds its clock) is not."""
    slow = Timeliness(0.05, 0.025, 5.0)
    slow.start(0.0, 0.0)
    now = 0.0
    while now < 3.0:
        now += 0.075
        slow.on_poll(now)
        slow.on_tick([], 0.025, now)
    share = slow.overloaded(now)
    assert share is not None and abs(share - 2 / 3) < 0.05
    idle = Timeliness(0.025, 0.0125, 5.0)  # held: no clock, polls every POLL_EVERY (and a bit)
    now = 0.0
    while now < 3.0:
        now += 1.2 * POLL_EVERY
        idle.on_poll(now)
    assert idle.overloaded(now) is None
    for _ in range(3):  # three polls 0.3 s late in 2 s: more than a quarter lost
        now += POLL_EVERY + 0.3
        idle.on_poll(now)
    assert idle.overloaded(now) is not None


def test_an_agent_that_asks_again_for_its_body_is_not_refused_as_a_stranger() -> None:
    """After a flap an agent that saw the world's token go asks for its body again (same
    process): the world answers "already" (the agent goes on) without a ``refused`` event; a
    request for the same id from another process is refused as before."""
    t = [0.0]
    bus, world, _cfg = _setup(t)
    me = bus.endpoint()
    events = me.subscribe(keys.events_key("o"), capacity=100)

    def ask(pid: int) -> m.SpawnReply:
        req = m.SpawnRequest("a1", (3.0, 3.0), (20.0, 3.0), 0.3, 1.0, "flow", pid=pid)
        pending = me.query(keys.spawn_key("o"), m.encode(req), 5.0)
        while not (got := pending.poll()) and t[0] < 10:
            world.poll()
            t[0] += 0.01
        assert got, "no spawn reply"
        reply = m.decode(got[0])
        assert isinstance(reply, m.SpawnReply)
        return reply

    def refused() -> list[str]:
        evs = [m.decode(e.payload) for e in events.drain()]
        return [e.detail for e in evs if isinstance(e, m.Event) and e.kind == "refused"]

    try:
        token = me.declare_token(keys.alive_key("o", "a1"))
        assert ask(4242).accepted
        me.publish(keys.cmd_key("o", "a1"), m.encode(m.Command("a1", 0, (0.0, 0.0))))
        for _ in range(20):  # the clock starts once the agent answered
            world.poll()
            t[0] += 0.01
        assert world.tick > 0
        again = ask(4242)
        assert not again.accepted and "already" in again.reason
        assert refused() == []
        other = ask(4343)
        assert not other.accepted and len(refused()) == 1
        token.undeclare()
    finally:
        world.close()
