"""The plans agents publish (:class:`~swarm.wire.messages.Plan`), relayed for observers.

The world decodes every plan (a malformed one is dropped and counted), relays the plans of its
agents on ``swarm/<w>/plan_relay/<id>`` and repeats them every :data:`RELAY_EVERY` seconds for
observers that join later (``swarm view``, a recorder)."""

from __future__ import annotations

from collections.abc import Iterable

from swarm.transport.base import Received, Transport
from swarm.wire import keys
from swarm.wire import messages as m

__all__ = ["RELAY_EVERY", "PlanRelay"]

RELAY_EVERY = 5.0
"""[s, wall] between repeats of the relayed plans."""


class PlanRelay:
    """The last plan of every agent, relayed (see the module docstring); ``now`` [s, wall] of
    the world's clock at its start."""

    def __init__(self, transport: Transport, world: str, now: float) -> None:
        self.transport = transport
        self.world = world
        self.plans: dict[str, bytes] = {}  # agent id -> its last plan as received
        self._repeated = now

    def take(self, items: Iterable[Received], drops: m.DropCounter) -> list[tuple[m.Plan, bytes]]:
        """The plans among ``items`` with their payloads (a malformed message is dropped and
        counted in ``drops``, any other message skipped)."""
        out = []
        for item in items:
            try:
                msg = m.decode(item.payload)
            except m.MessageError as exc:
                drops.drop(exc, item.key)
                continue
            if isinstance(msg, m.Plan):
                out.append((msg, item.payload))
        return out

    def repeat(self, now: float) -> None:
        """Relay every plan again when :data:`RELAY_EVERY` [s] passed since the last repeat."""
        if self.plans and now - self._repeated >= RELAY_EVERY:
            self._repeated = now
            for agent_id, payload in self.plans.items():
                self.transport.publish(keys.relayed_plan_key(self.world, agent_id), payload)

    def relay(self, agent_id: str, payload: bytes) -> None:
        """Relay ``agent_id``'s plan now, and with every repeat from now on."""
        self.plans[agent_id] = payload
        self.transport.publish(keys.relayed_plan_key(self.world, agent_id), payload)
