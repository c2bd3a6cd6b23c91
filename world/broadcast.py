"""The world's state broadcast: one message per agent's neighbourhood, per tile while anyone
listens, the full state while anyone listens.

Each tick :meth:`StateBroadcast.publish` sends the tick's :class:`~swarm.wire.messages.State`

* per neighbourhood tile someone subscribes to (agents: the one they are in), to
  ``swarm/<w>/near/<tx>/<ty>``, the bodies of the 5 x 5 tiles around it
  (:func:`swarm.wire.near.encode_near`): what an agent follows, one message a tick;
* per non-empty tile to ``swarm/<w>/state/<tx>/<ty>`` (:func:`swarm.wire.tiles.encode_tiles`:
  each with the tick's tile count and its neighbourhood mask), only for the tiles someone
  subscribes to (observers, agents whose neighbourhood outgrows the 5 x 5 tiles; Zenoh's
  matching status tells), so that what an agent receives is bounded by the bodies around it,
  not by the size of the swarm;
* whole to ``swarm/<w>/state``, only while someone subscribes to that key (observers, tools and
  tests that want every body in one message);
* and then a :class:`~swarm.wire.messages.Clock` to ``swarm/<w>/clock``.

Every state message may be dropped under congestion (a slow receiver's link must not stall the
world; the next tick supersedes it, and lockstep's heartbeat repeats it). With ``tile_size`` 0
there are no tiles: the full state goes out every tick (the all-to-all data
plane, kept for comparison); with ``near_size`` 0 there are no neighbourhood messages (agents
follow the tiles). :meth:`repeat` sends the last tick again (the world's heartbeat while it
waits).
"""

from __future__ import annotations

from swarm.transport.base import Transport
from swarm.wire import keys
from swarm.wire import messages as m
from swarm.wire.near import encode_near
from swarm.wire.tiles import encode_tiles

__all__ = ["StateBroadcast"]


class StateBroadcast:
    """The state publisher of world ``name`` (see the module docstring).

    Args:
        transport: where to publish.
        name: the world's name.
        origin: tile origin [m, world frame] (the map origin).
        tile_size: tile edge [m]; 0 = no tiles, the full state only.
        near_size: [m] edge of the neighbourhood tiles (:mod:`swarm.wire.near`); 0 = none.
    """

    def __init__(
        self,
        transport: Transport,
        name: str,
        origin: tuple[float, float],
        tile_size: float,
        near_size: float = 0.0,
    ) -> None:
        self.transport = transport
        self.name = name
        self.origin = origin
        self.tile_size = tile_size
        self.near_size = near_size if tile_size > 0 else 0.0
        self.tiles = 0  # non-empty tiles of the last tick
        self.sent = 0  # state messages sent for the last tick
        self._full_key = keys.state_key(name)
        self._last: m.State | None = None

    def publish(self, state: m.State) -> None:
        """Send ``state`` (the full state of one tick) as the module docstring says."""
        out: list[tuple[str, bytes]] = []
        self.tiles = 0
        if self.tile_size > 0:
            name, listens = self.name, self.transport.has_subscribers
            if self.near_size > 0:
                for (tx, ty), data in encode_near(
                    state,
                    self.origin,
                    self.near_size,
                    lambda t: listens(keys.near_key(name, t[0], t[1])),
                ):
                    out.append((keys.near_key(name, tx, ty), data))
            tiles = encode_tiles(
                state,
                self.origin,
                self.tile_size,
                lambda t: listens(keys.state_tile_key(name, t[0], t[1])),
            )
            self.tiles = len(tiles)
            for (tx, ty), part in tiles:
                if part is not None:
                    out.append((keys.state_tile_key(name, tx, ty), part))
        if self.tile_size <= 0 or self.transport.has_subscribers(self._full_key):
            out.append((self._full_key, m.encode(state)))
        self.sent = len(out)
        clock = m.Clock(state.tick, state.time, state.stamp, len(state.ids), self.tiles)
        out.append((keys.clock_key(self.name), m.encode(clock)))
        for key, data in out:
            self.transport.publish(key, data, droppable=True)
        self._last = state

    def repeat(self) -> None:
        """Send the last tick again, built anew for whoever subscribes now (an agent that
        subscribed to its neighbourhood since gets it: what is sent depends on who listens)."""
        if self._last is not None:
            self.publish(self._last)
