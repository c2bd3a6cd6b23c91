"""The in-process runner (``swarm run --transport inproc``).

The same :class:`~world.process.WorldProcess` and :class:`~swarm.agent.process.AgentProcess` as the
real processes, over :class:`~swarm.transport.inproc.InProcTransport` endpoints of one bus, stepped
in a fixed order: world, then every agent in spawn order, until the world ends. The driver plays the
launcher: it creates an agent when the world announces its ``spawn`` schedule event and closes its
endpoint (its liveliness token disappears, as after SIGKILL) at ``fail``. In lockstep mode the
outcome is identical to a Zenoh run of the same scenario and seed.
"""

from __future__ import annotations

from swarm.agent.process import AgentConfig, AgentProcess
from swarm.results.record import RunRecord
from swarm.scenario.spec import Scenario
from swarm.transport.base import Transport
from swarm.transport.impaired import ImpairedTransport, NetImpairment, impairment_rng
from swarm.transport.inproc import InProcBus
from swarm.wire import keys
from swarm.wire import messages as m
from world.process import WorldConfig, WorldProcess

__all__ = ["run_inproc"]


def run_inproc(
    scenario: Scenario, *, seed: int = 0, name: str = "inproc", compensation: bool = True
) -> RunRecord:
    """Run ``scenario`` in this process; returns the world's record (agent pids are ``None``).

    The scenario's ``[network]`` impairment wraps each agent's endpoint in an
    :class:`~swarm.transport.impaired.ImpairedTransport` (seeded by ``seed`` and the agent id)."""
    bus = InProcBus()
    world = WorldProcess(
        WorldConfig.from_scenario(scenario, seed=seed, transport="inproc", name=name),
        bus.endpoint(),
    )
    driver = bus.endpoint()
    events = driver.subscribe(keys.events_key(name), capacity=100_000)
    specs = {a.id: a for a in scenario.agents}
    net = scenario.network
    impairment = NetImpairment(net.delay_ms, net.jitter_ms, net.loss)
    agents: dict[str, AgentProcess] = {}
    done: set[str] = set()
    try:
        while world.poll():
            for item in events.drain():
                ev = m.decode(item.payload)
                if not isinstance(ev, m.Event) or ev.kind != "schedule":
                    continue
                if ev.detail == "spawn" and ev.agent not in agents and ev.agent not in done:
                    endpoint: Transport = bus.endpoint()
                    if impairment.active:
                        endpoint = ImpairedTransport(
                            endpoint, impairment, impairment_rng(seed, ev.agent)
                        )
                    agents[ev.agent] = AgentProcess(
                        AgentConfig.from_spec(
                            specs[ev.agent], world=name, compensation=compensation
                        ),
                        endpoint,
                    )
                elif ev.detail == "fail" and ev.agent in agents:
                    agents.pop(ev.agent).transport.close()  # like SIGKILL: no goodbye
                    done.add(ev.agent)
            for agent_id, agent in list(agents.items()):
                if agent.poll() is not None:
                    agent.close()
                    del agents[agent_id]
                    done.add(agent_id)
        return world.record()
    except KeyboardInterrupt:  # Ctrl-C: the record up to now, agents still driving = timeout
        from swarm.runtime.run import RunInterrupted

        world.stop("interrupted")
        raise RunInterrupted(world.time, None, world.record()) from None
    finally:
        for agent in agents.values():
            agent.close()
        world.close()
        driver.close()
