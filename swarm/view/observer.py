"""The live view's subscriber: drains the world's messages into a
:class:`~swarm.view.model.LiveModel`.

It only subscribes (bounded rings that drop their oldest sample when the view falls behind) and
asks the map queryable, so however slow the view or its browsers are, the world never waits for
it: Zenoh's network thread only pushes into the rings (``swarm.transport.zenoh``).
"""

from __future__ import annotations

import time

from swarm.transport.base import PendingQuery, Transport
from swarm.view.model import LiveModel
from swarm.wire import keys
from swarm.wire import messages as m

__all__ = ["LiveObserver"]

_MAP_RETRY = 2.0  # [s, wall] between map queries until one is answered


class LiveObserver:
    """Subscribes to world ``world`` on ``transport`` and feeds ``model`` in :meth:`poll`."""

    def __init__(self, transport: Transport, world: str, model: LiveModel) -> None:
        self.transport = transport
        self.world = world
        self.model = model
        self.drops = m.DropCounter(f"view {world}")
        self._states = transport.subscribe(keys.state_wildcard(world), capacity=512)
        self._events = transport.subscribe(keys.events_key(world), capacity=2048)
        self._plans = transport.subscribe(keys.relayed_plan_wildcard(world), capacity=4096)
        self._world = transport.subscribe_liveliness(keys.world_alive_key(world), history=True)
        self._map_query: PendingQuery | None = None
        self._map_asked = -1e9

    @property
    def dropped(self) -> int:
        """Samples pushed out of the view's rings before it drained them (it fell behind)."""
        return self._states.dropped + self._events.dropped + self._plans.dropped

    def _decode(self, payload: bytes, key: str) -> m.Message | None:
        try:
            return m.decode(payload)
        except m.MessageError as exc:
            self.drops.drop(exc, key)
            self.model.dropped += 1
            return None

    def poll(self) -> None:
        """Drain everything received into the model; (re)ask for the map when needed."""
        now = time.time()
        for change in self._world.drain():
            self.model.on_world_alive(change.alive)
            if change.alive:
                self._map_asked = -1e9  # a (re)started world: ask for its map again
        for item in self._plans.drain():
            msg = self._decode(item.payload, item.key)
            if isinstance(msg, m.Plan):
                self.model.on_plan(msg)
        for item in self._states.drain():
            msg = self._decode(item.payload, item.key)
            if isinstance(msg, m.State):
                self.model.on_state(msg, now)
        for item in self._events.drain():
            msg = self._decode(item.payload, item.key)
            if isinstance(msg, m.Event):
                self.model.on_event(msg)
        self._poll_map()

    def _poll_map(self) -> None:
        mono = time.monotonic()
        if self._map_query is None:
            if self.model.grid is not None and self._map_asked > -1e9:
                return
            if mono - self._map_asked < _MAP_RETRY:
                return
            self._map_asked = mono
            self._map_query = self.transport.query(keys.map_key(self.world), b"", timeout=5.0)
            return
        replies = self._map_query.poll()
        if replies is None:
            return
        self._map_query = None
        for payload in replies:
            msg = self._decode(payload, keys.map_key(self.world))
            if isinstance(msg, m.MapData):
                self.model.on_map(msg.to_grid())
                return
