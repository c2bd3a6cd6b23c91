"""An agent host: K agents of a scenario in one OS process, for simulations that outgrow one
process per agent (``swarm agent-host``, ``swarm run --agents-per-process K``).

As ROS 2 component containers host many nodes in one process, :class:`AgentHost` runs many
:class:`~swarm.agent.process.AgentProcess` state machines in one loop. Each keeps what makes it
an agent of its own -- its subscriptions, liveliness token, controller state, command key, its
spawn and its exit -- on its own :class:`~swarm.transport.shared.TransportView`; they share the
process and its one Zenoh session, so a state tile that several of them watch crosses the
network once (:class:`~swarm.transport.shared.SharedTransport`). An exception in one agent ends
that agent (its token goes: the world reports it lost), not the others.

The host does for its agents what ``swarm run``'s launcher does for agent processes: it starts
each one when the world announces it due (a ``schedule`` event ``spawn``, honouring
``spawn_at``; or at once with ``now``), and drops one the world schedules to fail (``fail_at``:
its view is closed without a goodbye, as a SIGKILL would). It ends when every agent is done, or
when the run ended.
"""

from __future__ import annotations

import sys
import time
import traceback
from collections.abc import Callable

from swarm.agent.process import AgentProcess, report_exit
from swarm.core.errors import EXIT_INTERNAL, EXIT_NOT_ARRIVED, EXIT_OK
from swarm.scenario.spec import AgentSpec
from swarm.transport.base import Transport
from swarm.transport.shared import SharedTransport
from swarm.wire import keys
from swarm.wire import messages as m

__all__ = ["AgentHost", "MakeAgent"]

MakeAgent = Callable[[AgentSpec, Transport], AgentProcess]
"""Makes the agent of one spec on its own transport (a view, maybe wrapped in an impairment)."""


class AgentHost:
    """K agents in one process (see the module docstring).

    Args:
        shared: the process's one transport.
        world: the world's name.
        specs: the agents to host.
        make: makes one agent on its transport.
        now: start every agent at once instead of waiting for the world's schedule.
        clock: wall clock [s] (monotonic).
    """

    def __init__(
        self,
        shared: SharedTransport,
        world: str,
        specs: list[AgentSpec],
        make: MakeAgent,
        *,
        now: bool = False,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.shared = shared
        self.world = world
        self.make = make
        self.clock = clock
        self.pending: dict[str, AgentSpec] = {s.id: s for s in specs}
        self.running: dict[str, AgentProcess] = {}
        self.codes: dict[str, int] = {}
        self._own = shared.view()  # the host's: the world's schedule and its end
        self._events = self._own.subscribe(keys.events_key(world), capacity=100_000)
        self._ended = False
        if now:
            for agent_id in list(self.pending):
                self._start(agent_id)

    @property
    def done(self) -> bool:
        """Every agent ran and ended (or the run ended before the rest were due)."""
        return not self.running and (not self.pending or self._ended)

    def _start(self, agent_id: str) -> None:
        spec = self.pending.pop(agent_id)
        self.running[agent_id] = self.make(spec, self.shared.view())

    def _end(self, agent_id: str, code: int, report: bool = True) -> None:
        agent = self.running.pop(agent_id)
        try:
            agent.close()
        finally:
            self.codes[agent_id] = code
            if report:
                report_exit(agent, code)

    def _read_schedule(self) -> None:
        for item in self._events.drain():
            try:
                ev = m.decode(item.payload)
            except m.MessageError:
                continue
            if not isinstance(ev, m.Event):
                continue
            if ev.kind == "ended":
                self._ended = True
            elif ev.kind == "schedule" and ev.detail == "spawn" and ev.agent in self.pending:
                self._start(ev.agent)
            elif ev.kind == "schedule" and ev.detail == "fail" and ev.agent in self.running:
                self.running[ev.agent].transport.close()  # no goodbye, as a SIGKILL
                self.running.pop(ev.agent)
                self.codes[ev.agent] = EXIT_NOT_ARRIVED
                print(f"agent host: {ev.agent} killed on schedule (fail_at)", file=sys.stderr)

    def poll(self) -> None:
        """Deliver what came, start and drop agents on schedule, poll every agent once."""
        self.shared.pump()
        self._read_schedule()
        for agent_id, agent in list(self.running.items()):
            try:
                code = agent.poll()
            except Exception:  # one agent's failure is its own
                traceback.print_exc()
                print(f"agent host: {agent_id} failed; ending it", file=sys.stderr)
                self._end(agent_id, EXIT_INTERNAL, report=False)
                continue
            if code is not None:
                self._end(agent_id, code)

    def next_wakeup(self) -> float:
        """Wall seconds the host may sleep (it also wakes when something arrives)."""
        waits = [a.next_wakeup() for a in self.running.values()]
        return min([0.5, *waits])

    def run(self, should_stop: Callable[[], bool] = lambda: False) -> int:
        """Drive every agent until all are done; 0 when every agent that ran arrived, else 3."""
        try:
            while not self.done:
                self.poll()
                if should_stop():
                    for agent_id, agent in list(self.running.items()):
                        agent._exit(EXIT_NOT_ARRIVED, "stopped by a signal")
                        self._end(agent_id, EXIT_NOT_ARRIVED)
                    break
                if self.done:
                    break
                self.shared.wait(self.next_wakeup())
        finally:
            for agent_id in list(self.running):
                self._end(agent_id, EXIT_NOT_ARRIVED)
            self._own.close()
        bad = [i for i, c in self.codes.items() if c != EXIT_OK]
        return EXIT_OK if self.codes and not bad else EXIT_NOT_ARRIVED
