"""What an agent receives of the world's state when the world sends neighbourhoods: one key.

The world publishes, per neighbourhood tile someone subscribes to, the bodies of the 5 x 5 tiles
around it in one message (:mod:`swarm.wire.near`). :class:`NearView` follows the key of the
tile the agent is in, with hysteresis: it keeps its tile ``C`` while the agent's centre is within
``hysteresis`` of ``C``'s square (max-norm), then subscribes to the tile it is in and lets ``C``
go once the new key has brought a message with the agent's body (``C`` is still sent meanwhile:
it is still subscribed). Each message holds the agent's whole neighbourhood, so a tick is ready
as soon as one message with the agent's body came: no assembling, no waiting for the other parts
of a tick, one wake-up per tick.

Every body within ``NEAR_SPAN * size - hysteresis`` of the agent is in the message it drives
from (:meth:`NearView.covered`), :data:`HANDOVER` less during a hand-over; an agent that needs
farther (a controller with a larger neighbour radius) follows the tiles instead
(:class:`swarm.agent.tiles.TileView`, :meth:`NearView.reaches`). If its own body is not in
what it receives for :data:`~swarm.agent.tiles.LOST_TICKS` ticks or :data:`LOST_SILENCE`
seconds (it moved beyond the tiles next to its own while starved; longer when the world's own
ticks come slowly), it takes the full state until a neighbourhood it follows brings its body
again.

The interface is :class:`~swarm.agent.tiles.TileView`'s, so the agent drives either the same
way; peers are handed out in the world's body order.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

from swarm.agent.tiles import LOST_TICKS, PeerArrays, decode_shared, no_peers
from swarm.core.native import twin
from swarm.transport.base import Subscription, Transport
from swarm.wire import keys
from swarm.wire import messages as m
from swarm.wire.near import NEAR_SPAN, parse_near
from swarm.wire.tiles import TileId, tile_of

__all__ = ["NearView"]

near_peers = twin("swarm.agent.peers_numba", "near_peers")

_NEWEST = 2  # messages decoded per subscription and receive (older ticks are superseded)

HANDOVER = 0.5
"""[m] what an agent may move beyond the hysteresis before the new tile's first message comes
(the subscription reaching the world: a tick or two); :meth:`NearView.reaches` keeps it free."""

LOST_SILENCE = 0.5
"""[s, wall] without a message with the agent's body before it looks everywhere (the world may
send nothing it follows any more: no agent near those tiles); at least :data:`SILENCE_GAPS`
times the longest recent interval between two consecutive ticks received (by the world's
stamps: a starved world's ticks come seconds apart, and that silence is the world's, not the
agent's being lost; a loss skips ticks and is not counted as one)."""

SILENCE_GAPS = 3.0
"""Intervals between two of the world's ticks that make a silence (:data:`LOST_SILENCE`)."""

SILENCE_MAX = 5.0
"""[s, wall] the longest silence waited for, however slow the world was."""

_GAP_DECAY = 0.9  # per message: the longest recent interval forgets an old stall slowly


class NearView:
    """The neighbourhood key around one agent (see the module docstring).

    Args:
        transport: the agent's transport.
        world: the world's name.
        agent_id: the agent's id.
        size: edge of the neighbourhood tiles [m] (> 0).
        origin: tile origin [m, world frame].
        reach: how far around itself [m] the agent needs its peers.
        hysteresis: keep the tile while within this distance [m] of it (at most a quarter of
            the tile).
    """

    def __init__(
        self,
        transport: Transport,
        world: str,
        agent_id: str,
        *,
        size: float,
        origin: tuple[float, float],
        reach: float,
        hysteresis: float = 1.0,
    ) -> None:
        if size <= 0:
            raise ValueError("a NearView needs neighbourhood tiles")
        self.transport = transport
        self.world = world
        self.agent_id = agent_id
        self.size = size
        self.origin = origin
        self.reach = reach
        self.hysteresis = min(hysteresis, 0.25 * size)
        self.subs: dict[TileId, Subscription] = {}
        self.current: TileId | None = None  # the tile driven from
        self.pending: TileId | None = None  # the tile being handed over to
        self.changes = 0  # subscriptions made or ended
        self.foreign = False  # (only a full state tells; kept for the agent's interface)
        self.held: m.State | None = None  # the message the peers come from
        self._own: dict[int, m.State] = {}  # tick -> a message with our body
        self._from: dict[int, TileId] = {}  # tick -> the tile that message came on
        self._newest = -1
        self._done = -1
        self._all: Subscription | None = None
        self._closed_traffic = [0, 0]
        self.heard = False  # any neighbourhood message came
        self.mine = 0  # states with our body received (any tick)
        self._seen: float | None = None  # wall time [s] a neighbourhood we follow last had us
        self._gap = 0.0  # [s, wall] the longest recent interval between two consecutive ticks
        self._pace_tick, self._pace_stamp, self._pace_wall = -2, 0.0, 0.0  # the newest tick

    # ------------------------------------------------------------------ subscriptions
    def reaches(self, reach: float) -> bool:
        """Whether the neighbourhoods hold every body within ``reach`` [m] of the agent."""
        return reach <= NEAR_SPAN * self.size - self.hysteresis - HANDOVER

    def follow(self, x: float, y: float, tick: int) -> None:
        """Keep the tile while ``(x, y)`` [m] is within the hysteresis of it; otherwise also
        subscribe to the tile of ``(x, y)`` (``tick``: unused, the interface's)."""
        del tick
        here = tile_of(x, y, self.origin, self.size)
        if self.current is None:
            self.current = here
        elif here != self.current and self.outside(x, y, self.current) <= self.hysteresis:
            if self.pending is not None:  # came back before the hand-over: keep the tile
                self._count_closed(self.subs.pop(self.pending))
                self.changes += 1
                self.pending = None
            return
        if here != self.current:
            if self.pending is not None and self.pending != here:
                self._count_closed(self.subs.pop(self.pending))
                self.changes += 1
            self.pending = here
        if here not in self.subs:
            self.subs[here] = self.transport.subscribe(
                keys.near_key(self.world, here[0], here[1]), capacity=4
            )
            self.changes += 1

    def outside(self, x: float, y: float, tile: TileId) -> float:
        """How far [m, max-norm] ``(x, y)`` is outside ``tile``'s square (0 inside)."""
        x0 = self.origin[0] + tile[0] * self.size
        y0 = self.origin[1] + tile[1] * self.size
        return max(x0 - x, x - (x0 + self.size), y0 - y, y - (y0 + self.size), 0.0)

    def set_reach(self, reach: float) -> None:
        """Need peers within ``reach`` [m] (:meth:`reaches` tells whether this view can)."""
        self.reach = reach

    def _switch(self, tile: TileId) -> None:
        """Drive from ``tile`` now; let every other tile go."""
        self.current = tile
        self.pending = None
        for other in [t for t in self.subs if t != tile]:
            self._count_closed(self.subs.pop(other))
            self.changes += 1

    def _count_closed(self, sub: Subscription) -> None:
        n, b = sub.traffic()
        self._closed_traffic[0] += n
        self._closed_traffic[1] += b
        sub.close()

    def _look_everywhere(self, on: bool) -> None:
        """Take (or let go) the full state: one message a tick with every body, which the world
        builds while someone subscribes to it (every neighbourhood would be hundreds)."""
        if on and self._all is None:
            self._all = self.transport.subscribe(keys.state_key(self.world), 4)
        elif not on and self._all is not None:
            self._count_closed(self._all)
            self._all = None

    def traffic(self) -> tuple[int, int]:
        """``(messages, bytes)`` of state received so far, on every subscription ever held."""
        n, b = self._closed_traffic
        for _tile, sub in self._subscriptions():
            dn, db = sub.traffic()
            n += dn
            b += db
        return n, b

    def _subscriptions(self) -> list[tuple[TileId | None, Subscription]]:
        out: list[tuple[TileId | None, Subscription]] = list(self.subs.items())
        if self._all is not None:
            out.append((None, self._all))
        return out

    def close(self) -> None:
        """End every subscription."""
        for tile in list(self.subs):
            self._count_closed(self.subs.pop(tile))
        self._look_everywhere(False)

    # ------------------------------------------------------------------ receiving
    def receive(
        self,
        drops: m.DropCounter,
        now: float,
        stamped: Callable[[float], None] | None = None,
    ) -> bool:
        """Take in what was received (the newest messages of each key); ``True`` if any state
        came. ``stamped`` is called with the world's wall stamp of every state taken in."""
        got = False
        for tile, sub in self._subscriptions():
            items = sub.drain()
            if not items:
                continue
            if tile is not None:
                items = items[-_NEWEST:]
            for item in items:
                try:
                    msg = decode_shared(item.payload)
                except m.MessageError as exc:
                    drops.drop(exc, item.key)
                    continue
                if not isinstance(msg, m.State):
                    drops.drop(m.MessageError("type", f"{msg.TAG} on a state key"), item.key)
                    continue
                got = self.heard = True
                if stamped is not None and msg.stamp > 0:
                    stamped(msg.stamp)
                self._offer(msg, tile, now)
        return got

    def _offer(self, msg: m.State, tile: TileId | None, now: float) -> None:
        mine = self.agent_id in msg.ids
        self.mine += int(mine)  # a state with our body (a repeat counts): the world has us
        if mine and tile is not None:
            self._seen = now  # a neighbourhood we follow has us (a repeat of a tick counts)
        if msg.tick == self._pace_tick + 1:  # the world's pace: two consecutive ticks
            stamps = msg.stamp > 0 and self._pace_stamp > 0
            dt = msg.stamp - self._pace_stamp if stamps else now - self._pace_wall
            self._gap = max(dt, _GAP_DECAY * self._gap)
        if msg.tick > self._pace_tick:
            self._pace_tick, self._pace_stamp, self._pace_wall = msg.tick, msg.stamp, now
        if msg.tick <= self._done:
            return
        self._newest = max(self._newest, msg.tick)
        if not mine:
            return
        if msg.tick in self._own and (tile is None or tile != self.pending):
            return  # the tick is here already (the tile being handed over to wins)
        if msg.tick in self._own and tile is None:
            return  # the full state while looking everywhere: a neighbourhood is preferred
        self._own[msg.tick] = msg
        if tile is not None:
            self._from[msg.tick] = tile

    def discard(self) -> None:
        """Drop what was received and not taken in yet, and the ticks not driven yet (sent
        before the world went: they must not pass for its coming back)."""
        for _tile, sub in self._subscriptions():
            sub.drain()
        self._own.clear()
        self._from.clear()
        self.foreign = False
        self._reset_pace()

    def _reset_pace(self) -> None:
        """Forget the world's pace (the world went or restarted: an outage is not an interval
        between its ticks)."""
        self._gap = 0.0
        self._pace_tick, self._pace_stamp, self._pace_wall = -2, 0.0, 0.0

    def forget(self) -> None:
        """Drop every tick received and every peer (the world restarted: ticks begin anew)."""
        self.foreign = False
        self._own.clear()
        self._from.clear()
        self.held = None
        self._done = -1
        self._newest = -1
        self._reset_pace()

    def ready(self, now: float, lockstep: bool) -> m.State | None:
        """The newest message with the agent's body not driven yet (it holds the whole
        neighbourhood); ``None`` while none came."""
        del lockstep
        if not self._own:
            silence = min(max(LOST_SILENCE, SILENCE_GAPS * self._gap), SILENCE_MAX)
            silent = self._seen is not None and now - self._seen > silence
            if self._newest - self._done >= LOST_TICKS or silent:
                self._look_everywhere(True)
            return None
        k = max(self._own)
        own = self._own[k]
        came = self._from.get(k)
        self._own.clear()
        self._from.clear()
        self._done = k
        self.held = own
        if came is not None:  # a neighbourhood of ours brought our body
            self._look_everywhere(False)
            if came == self.pending:
                self._switch(came)  # the new tile: the hand-over is done
        return own

    def next_deadline(self, lockstep: bool) -> float:
        """Nothing waits for parts: a message is a whole tick (``inf``)."""
        del lockstep
        return math.inf

    def peers(self, t_now: float, timeout: float, x: float, y: float) -> PeerArrays:
        """The bodies of the held message other than the agent's own, within ``reach`` of
        ``(x, y)`` [m], if the message is at most ``timeout`` [s] older than ``t_now`` [s,
        simulated], in the world's body order."""
        p = self.held
        if p is None or t_now - p.time > timeout or not len(p.ids):
            return no_peers()
        own = p.ids.index(self.agent_id) if self.agent_id in p.ids else -1
        rows, pos, vel, rad, flags = near_peers(
            p.positions, p.velocities, p.radii, p.flags, p.order, own, x, y, self.reach
        )
        ids = p.ids
        return PeerArrays([ids[r] for r in rows.tolist()], pos, vel, rad,
                          np.full(len(rows), p.time), flags)  # fmt: skip

    def covers(self, x: float, y: float, need: float) -> bool:
        """Whether every body within ``need`` [m] of ``(x, y)`` is in the neighbourhood driven
        from (it cannot grow: :meth:`reaches`)."""
        return self.covered(x, y) >= need

    def covered(self, x: float, y: float) -> float:
        """Distance [m] from ``(x, y)`` to the edge of the 5 x 5 tiles of the message the
        peers come from (0 without one)."""
        if self.held is not None and self.held.tile == "":
            return math.inf  # the full state: every body
        tile = parse_near(self.held.tile) if self.held is not None else None
        if tile is None:
            return 0.0
        x0 = self.origin[0] + (tile[0] - NEAR_SPAN) * self.size
        y0 = self.origin[1] + (tile[1] - NEAR_SPAN) * self.size
        edge = (2 * NEAR_SPAN + 1) * self.size
        return max(0.0, min(x - x0, x0 + edge - x, y - y0, y0 + edge - y))
