"""A command is held only as long as the agent's safety filter assumed, then the robot brakes.

The filter's certificate is "hold the command for the control period, then brake": a realtime
world that kept a starved agent's last velocity for its whole watchdog time (``stale_after``,
0.5 s) drove the robot on past what the filter had checked (a contact in the 100-process
crowd, docs/results.md "Scale"). Each command says how long it may be applied
(``Command.hold``, from the tick the world first applies it); the world brakes after that
until a newer command comes.
"""

from __future__ import annotations

import numpy as np
from conftest import OPEN_MAP

from swarm.agent.process import AgentConfig, AgentProcess
from swarm.core.maps import load_map
from swarm.transport.inproc import InProcBus
from swarm.wire import keys
from swarm.wire import messages as m
from world.process import WorldConfig, WorldProcess


def _world(t: list[float]) -> tuple[InProcBus, WorldProcess, WorldConfig]:
    bus = InProcBus()
    cfg = WorldConfig(load_map(OPEN_MAP, resolution=0.1), name="u", mode="realtime",
                      time_limit=None, end_when_done=False)  # fmt: skip
    return bus, WorldProcess(cfg, bus.endpoint(), clock=lambda: t[0]), cfg


def _speed(world: WorldProcess) -> float:
    st = world.world.state()
    return float(np.hypot(*st.velocities[0])) if len(st.ids) else 0.0


def test_a_starved_agents_robot_brakes_once_its_command_expires() -> None:
    """An agent drives at speed, then stops answering (starved): its robot starts braking
    within two ticks of the last command, not after the 0.5 s watchdog."""
    t = [0.0]
    bus, world, cfg = _world(t)
    agent = AgentProcess(AgentConfig("a1", (3.0, 3.0), (20.0, 3.0), controller="flow", world="u"),
                         bus.endpoint(), clock=lambda: t[0])  # fmt: skip
    try:
        while _speed(world) < 0.6 and t[0] < 30:
            world.poll()
            agent.poll()
            t[0] += 0.01
        v0 = _speed(world)
        assert v0 >= 0.6
        silent_from = t[0]
        speeds = []
        while t[0] < silent_from + 0.6:
            world.poll()
            t[0] += 0.01
            speeds.append((t[0] - silent_from, _speed(world)))
        # the last command was held its control period (one tick) plus the tick it was applied
        # in, then the robot brakes (3 m/s^2 from at most 1 m/s): at rest 0.45 s later
        at = next(s for dt, s in speeds if dt >= 0.45)
        assert at < 1e-6, (v0, speeds)
        assert cfg.stale_after >= 0.5  # ... when the watchdog would only begin to brake it
    finally:
        agent.close()
        world.close()


def test_the_world_holds_a_command_until_it_says_and_no_longer() -> None:
    """Commands sent by hand: one without ``hold`` is applied for the watchdog's time; one with
    ``hold`` (one tick) is braked once it was applied that long, also when it came late."""
    for hold, held in ((0.0, True), (0.05, False)):
        t = [0.0]
        bus, world, _cfg = _world(t)
        me = bus.endpoint()
        token = me.declare_token(keys.alive_key("u", "a1"))
        states = me.subscribe(keys.state_key("u"), capacity=64)
        spawn = me.query(keys.spawn_key("u"), m.encode(m.SpawnRequest(
            "a1", (3.0, 3.0), (20.0, 3.0), 0.3, 1.0, "flow", pid=None)), 5.0)  # fmt: skip
        reply = None
        while reply is None and t[0] < 5:
            world.poll()
            t[0] += 0.01
            got = spawn.poll()
            reply = got[0] if got else None
        assert reply is not None
        tick = -1
        while t[0] < 3.0:  # answer every tick at 1 m/s, a tick late (an agent that lags)
            world.poll()
            for item in states.drain():
                st = m.decode(item.payload)
                assert isinstance(st, m.State)
                tick = max(st.tick - 1, 0)
                cmd = m.Command("a1", tick, (1.0, 0.0), hold=hold)
                me.publish(keys.cmd_key("u", "a1"), m.encode(cmd))
            t[0] += 0.01
        v0 = _speed(world)
        assert v0 > 0.9  # late commands are applied for their hold: no stop-and-go
        start = t[0]
        while t[0] < start + 0.3:  # silent for less than stale_after
            world.poll()
            states.drain()
            t[0] += 0.01
        assert (_speed(world) > 0.9) == held, (hold, _speed(world))
        token.undeclare()
        world.close()
