"""What an agent receives of the world's state: the tiles around it, assembled tick by tick.

The world publishes each tick per tile (:mod:`swarm.wire.tiles`). :class:`TileView` keeps an
agent subscribed to every tile within ``reach`` of its position -- its controller's neighbour
radius plus a margin for the age of the data -- and, with hysteresis, lets a tile go only once it
is farther than ``reach + hysteresis`` (an agent on a border does not churn). The messages of one
tick are assembled (:meth:`TileView.ready`) until the agent's own tile is there and every tile
it subscribes to that the own tile's ``near`` mask says is not empty; it never waits for a tile
that will not come. In realtime it stops waiting after ``wait`` [s] (a lost or late tile: its
peers stay as they were, aged); in lockstep it waits for the world's heartbeat, which repeats the
tick, at most ``lockstep_wait`` [s]. A tile subscribed less than two ticks ago is used when its
data came but is not waited for (its subscription may not have reached the world yet).

The peers it holds (:meth:`TileView.peers`) are the bodies of the newest message of every
subscribed tile, where a tile the own tile's mask reports empty holds none: so a peer that left
a tile is gone from it, and a tile of the tick that did not come keeps its older bodies (aged by
the caller). They are sorted by the world's body order, whatever the tiles they came in, so the
controller sees them as it would in one full state (the same sums, bit for bit).

With ``size`` 0 (a world without tiles) it follows the full state ``swarm/<w>/state`` instead.
If its own body is not in what it receives for :data:`LOST_TICKS` ticks (it moved more than its
margin while starved), it subscribes to every tile until it finds itself again.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.transport.base import Subscription, Transport
from swarm.wire import keys
from swarm.wire import messages as m
from swarm.wire.tiles import (
    NEAR_REACH,
    TileId,
    near_bit,
    parse_tile,
    rect_distance,
    tile_name,
    tile_of,
    tiles_within,
)

__all__ = ["LOST_TICKS", "RESTEP", "PeerArrays", "TileView", "decode_shared", "no_peers"]

LOST_TICKS = 10
"""Ticks with states but without the agent's own body before it looks everywhere."""

RESTEP = 0.25
"""[m] the subscriptions are worked out again only once the agent moved this far; the tiles
within ``reach + RESTEP`` are taken, so every tile within ``reach`` is always subscribed."""


@dataclass(frozen=True, eq=False)
class PeerArrays:
    """The peers held, in the world's body order: ``ids``, ``positions`` (K, 2) [m],
    ``velocities`` (K, 2) [m/s], ``radii`` (K,) [m], the simulated ``times`` (K,) [s] their
    data describes and their ``flags`` (K,) (``FLAG_MOVER``: a person, who yields to no one)."""

    ids: list[str]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    radii: NDArray[np.float64]
    times: NDArray[np.float64]
    flags: NDArray[np.uint8]


def no_peers() -> PeerArrays:
    """No peer at all."""
    z = np.zeros((0, 2))
    return PeerArrays([], z, z, np.zeros(0), np.zeros(0), np.zeros(0, dtype=np.uint8))


_SHARED_DECODES: dict[int, tuple[bytes, m.Message]] = {}
"""Messages decoded in this process, by the identity of their bytes: in an agent host the same
received sample goes to every hosted agent that watches its tile (:mod:`swarm.transport.shared`),
and a decoded :class:`~swarm.wire.messages.State` is immutable, so it is decoded once."""
_SHARED_MAX = 256  # one host loop brings at most a tick or two of its tiles


def decode_shared(payload: bytes) -> m.Message:
    """:func:`swarm.wire.messages.decode`, once per received sample in this process."""
    hit = _SHARED_DECODES.get(id(payload))
    if hit is not None and hit[0] is payload:
        return hit[1]
    msg = m.decode(payload)
    if len(_SHARED_DECODES) >= _SHARED_MAX:
        _SHARED_DECODES.clear()
    _SHARED_DECODES[id(payload)] = (payload, msg)  # the bytes stay alive: their id stays theirs
    return msg


_NEWEST = 2
"""Messages decoded per tile subscription and receive (the newest ones): after a stall the
older ticks of a tile are superseded, decoding them would only make a starved agent slower."""


@dataclass
class _Watched:
    sub: Subscription
    since: int  # tick being processed when it was subscribed
    name: str


class TileView:
    """The tiles around one agent (see the module docstring).

    Args:
        transport: the agent's transport.
        world: the world's name.
        agent_id: the agent's id (its own body is looked for in every message).
        size: tile edge [m] (0: the full state).
        origin: tile origin [m, world frame].
        reach: subscribe to every tile within this distance [m].
        hysteresis: keep a tile until it is farther than ``reach + hysteresis`` [m].
        wait: realtime: how long [s, wall] to wait for the rest of a tick once its first part
            came.
        lockstep_wait: lockstep: the same bound (the world's heartbeat fills gaps before).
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
        wait: float = 0.01,
        lockstep_wait: float = 2.0,
    ) -> None:
        self.transport = transport
        self.world = world
        self.agent_id = agent_id
        self.size = size
        self.origin = origin
        self.reach = reach
        self.hysteresis = hysteresis
        self.wait = wait
        self.lockstep_wait = lockstep_wait
        self.subs: dict[TileId, _Watched] = {}
        self.changes = 0  # tile subscriptions made or ended
        self.held: dict[str, m.State] = {}  # tile name -> its newest message (peers)
        self._latest: dict[str, m.State] = {}  # tile name -> its newest message not yet held
        self._own: dict[int, tuple[m.State, float]] = {}  # tick -> (own part, wall time it came)
        self._newest = -1  # newest tick of any part
        self._done = -1  # last tick handed out
        self.foreign = False  # a full state without our body came after we drove: another world
        self.mine = 0  # states with our body received (any tick)
        self._anchor: tuple[float, float] | None = None
        self._all: Subscription | None = None  # every tile (or the full state)
        self._without_own = 0
        self._closed_traffic = [0, 0]
        self._offset_cache: tuple[tuple[TileId, int], list[tuple[_Watched, int]]] | None = None
        if size <= 0:
            self._all = transport.subscribe(keys.state_key(world), capacity=4)

    # ------------------------------------------------------------------ subscriptions
    def follow(self, x: float, y: float, tick: int) -> None:
        """Subscribe to every tile within ``reach`` of ``(x, y)`` [m]; drop tiles beyond
        ``reach + hysteresis`` (processing tick ``tick``: the new ones are waited for from
        ``tick + 2``)."""
        if self.size <= 0:
            return
        a = self._anchor
        if a is not None and math.hypot(x - a[0], y - a[1]) < RESTEP:
            return
        want = tiles_within(x, y, self.reach + RESTEP, self.origin, self.size)
        for tile in want - self.subs.keys():
            key = keys.state_tile_key(self.world, tile[0], tile[1])
            sub = self.transport.subscribe(key, capacity=4)
            self.subs[tile] = _Watched(sub, tick, tile_name(tile))
            self.changes += 1
        far = self.reach + RESTEP + self.hysteresis
        for tile in [t for t in self.subs if t not in want]:
            if rect_distance(x, y, tile, self.origin, self.size) > far:
                self._unsubscribe(tile)
        self._anchor = (x, y)

    def set_reach(self, reach: float) -> None:
        """Subscribe within ``reach`` [m] from the next :meth:`follow` on."""
        self.reach = reach
        self._anchor = None

    def _unsubscribe(self, tile: TileId) -> None:
        w = self.subs.pop(tile)
        self._count_closed(w.sub)
        self.held.pop(w.name, None)
        self.changes += 1

    def _count_closed(self, sub: Subscription) -> None:
        n, b = sub.traffic()
        self._closed_traffic[0] += n
        self._closed_traffic[1] += b
        sub.close()

    def _look_everywhere(self, on: bool) -> None:
        if on and self._all is None:
            self._all = self.transport.subscribe(keys.state_tiles_wildcard(self.world), 64)
        elif not on and self._all is not None and self.size > 0:
            self._count_closed(self._all)
            self._all = None
            watched = {w.name for w in self.subs.values()}
            self.held = {k: v for k, v in self.held.items() if k in watched}

    def traffic(self) -> tuple[int, int]:
        """``(messages, bytes)`` of state received so far, on every subscription ever held."""
        n, b = self._closed_traffic
        for sub in self._subscriptions():
            dn, db = sub.traffic()
            n += dn
            b += db
        return n, b

    def _subscriptions(self) -> list[Subscription]:
        out = [w.sub for w in self.subs.values()]
        if self._all is not None:
            out.append(self._all)
        return out

    def close(self) -> None:
        """End every subscription."""
        for tile in list(self.subs):
            self._unsubscribe(tile)
        if self._all is not None:
            self._count_closed(self._all)
            self._all = None

    # ------------------------------------------------------------------ receiving
    def receive(
        self,
        drops: m.DropCounter,
        now: float,
        stamped: Callable[[float], None] | None = None,
    ) -> bool:
        """Take in what was received (the :data:`_NEWEST` newest messages of each tile); ``True``
        if any state came (the world is there). ``stamped`` is called with the world's wall
        stamp of every state taken in (the agent's clock-offset estimate)."""
        got = False
        for sub in self._subscriptions():
            items = sub.drain()
            if not items:
                continue
            if sub is not self._all:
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
                got = True
                if stamped is not None and msg.stamp > 0:
                    stamped(msg.stamp)
                if not msg.tile and msg.tick > self._done >= 0 and self.agent_id not in msg.ids:
                    self.foreign = True  # a newer full state without our body: not our world
                self._offer(msg, now)
        return got

    def _offer(self, msg: m.State, now: float) -> None:
        if self.agent_id in msg.ids:
            self.mine += 1  # a state with our body (a repeat counts): the world has us
        if msg.tick <= self._done:
            return  # a repeat of a tick already driven
        self._newest = max(self._newest, msg.tick)
        old = self._latest.get(msg.tile)
        if old is None or msg.tick >= old.tick:
            self._latest[msg.tile] = msg
        if msg.tick not in self._own and self.agent_id in msg.ids:
            self._own[msg.tick] = (msg, now)

    def discard(self) -> None:
        """Drop what was received and not taken in yet, and the ticks not driven yet (sent
        before the world went: they must not pass for its coming back)."""
        for sub in self._subscriptions():
            sub.drain()
        self._own.clear()
        self._latest.clear()
        self.foreign = False

    def forget(self) -> None:
        """Drop every tick received and every peer (the world restarted: ticks begin anew)."""
        self.foreign = False
        self._latest.clear()
        self._own.clear()
        self.held.clear()
        self._done = -1
        self._newest = -1

    def ready(self, now: float, lockstep: bool) -> m.State | None:
        """The message holding the agent's own body for the newest tick that is ready to drive
        (module docstring), its peers taken in; ``None`` while nothing is. A tile counts as
        come for tick ``k`` when a message of tick ``k`` or newer came from it."""
        if not self._own:
            self._note_without_own()
            return None
        k = max(self._own)
        own, first = self._own[k]
        limit = self.lockstep_wait if lockstep else self.wait
        latest = self._latest
        for name in self._expected(own):
            part = latest.get(name)
            if (part is None or part.tick < k) and now - first < limit:
                return None
        self._without_own = 0
        self._look_everywhere(False)
        self.held.update(latest)
        self._latest = {}
        self._own = {t: v for t, v in self._own.items() if t > k}
        self._clear_empty(own)
        self._done = k
        return own

    def next_deadline(self, lockstep: bool) -> float:
        """Wall time [s] by which a pending tick stops waiting for its missing tiles (inf when
        none is pending)."""
        if not self._own:
            return math.inf
        limit = self.lockstep_wait if lockstep else self.wait
        return min(first for _own, first in self._own.values()) + limit

    def _note_without_own(self) -> None:
        if self._newest <= self._done:
            return
        self._without_own = self._newest - self._done
        if self._without_own >= LOST_TICKS and self.size > 0:
            self._look_everywhere(True)

    def _offsets(self, own: m.State) -> list[tuple[_Watched, int]]:
        """Every watched tile within the mask of ``own``'s tile, with its bit (kept until the
        own tile or the subscriptions change)."""
        here = parse_tile(own.tile)
        if here is None:
            return []
        key = (here, self.changes)
        if self._offset_cache is not None and self._offset_cache[0] == key:
            return self._offset_cache[1]
        out = []
        for tile, w in self.subs.items():
            dx, dy = tile[0] - here[0], tile[1] - here[1]
            if abs(dx) <= NEAR_REACH and abs(dy) <= NEAR_REACH:
                out.append((w, near_bit(dx, dy)))
        self._offset_cache = (key, out)
        return out

    def _expected(self, own: m.State) -> set[str]:
        """Tile names that tick ``own.tick`` will bring, as far as the own tile tells (tiles
        subscribed less than two ticks ago, or beyond the mask, are not waited for)."""
        out = {own.tile}
        near, old = own.near, own.tick - 2
        for w, bit in self._offsets(own):
            if w.since <= old and near >> bit & 1:
                out.add(w.name)
        return out

    def _clear_empty(self, own: m.State) -> None:
        """Forget the bodies of the tiles the own tile's mask reports empty: they left."""
        if parse_tile(own.tile) is None:  # the full state: every body is in it
            self.held = {"": own}
            return
        near, k = own.near, own.tick
        for w, bit in self._offsets(own):
            if not near >> bit & 1:
                part = self.held.get(w.name)
                if part is not None and part.tick <= k:  # empty at tick k: its bodies left
                    del self.held[w.name]
        if self._all is None:
            watched = {w.name for w in self.subs.values()}
            for name in [n for n in self.held if n not in watched]:
                del self.held[name]

    def peers(self, t_now: float, timeout: float, x: float, y: float) -> PeerArrays:
        """The bodies held other than the agent's own, within ``reach`` of ``(x, y)`` [m] (the
        agent's measured position: a body farther away cannot come within the neighbour radius
        while :meth:`covers` holds), whose data is at most ``timeout`` [s] older than ``t_now``
        [s, simulated], in the world's body order (a body seen in two tiles -- it crossed from a
        tile that did not come -- counts once, with its newest data)."""
        parts = [p for p in self.held.values() if t_now - p.time <= timeout and len(p.ids)]
        if not parts:
            return no_peers()
        counts = [len(p.ids) for p in parts]
        pos = np.concatenate([p.positions for p in parts])
        dx = pos[:, 0] - x
        dy = pos[:, 1] - y
        close = np.flatnonzero(dx * dx + dy * dy <= self.reach * self.reach)
        all_times = np.repeat(np.array([p.time for p in parts]), counts)
        order = np.concatenate([p.order for p in parts])[close]
        times = all_times[close]
        rows = np.lexsort((-times, order))  # by order (a body's identity), newest first
        ordered = order[rows]
        first = np.ones(len(rows), dtype=np.bool_)
        first[1:] = ordered[1:] != ordered[:-1]  # a body seen in two tiles: its newest data
        keep = close[rows[first]]
        every = [i for p in parts for i in p.ids]
        ids = [every[r] for r in keep.tolist()]
        if self.agent_id in ids:
            k = ids.index(self.agent_id)
            del ids[k]
            keep = np.concatenate([keep[:k], keep[k + 1 :]])
        vel = np.concatenate([p.velocities for p in parts])[keep]
        rad = np.concatenate([p.radii for p in parts])[keep]
        flags = np.concatenate([p.flags for p in parts])[keep]
        return PeerArrays(ids, pos[keep], vel, rad, all_times[keep], flags)

    def covers(self, x: float, y: float, need: float) -> bool:
        """Whether every body within ``need`` [m] of ``(x, y)`` is in a subscribed tile; if not,
        ``reach`` grows to cover it from the next tick on."""
        a = self._anchor
        if a is not None and self.reach + RESTEP - math.hypot(x - a[0], y - a[1]) >= need:
            return True  # the tiles within reach + RESTEP of the anchor are all subscribed
        if self.covered(x, y) >= need:
            return True
        self.set_reach(max(self.reach, need + self.hysteresis))
        return False

    def covered(self, x: float, y: float) -> float:
        """Distance [m] from ``(x, y)`` to the nearest tile that is not subscribed (how far
        around the agent every body is received)."""
        if self.size <= 0 or self._all is not None:
            return math.inf
        here = tile_of(x, y, self.origin, self.size)
        best = math.inf
        span = math.ceil((self.reach + RESTEP + self.hysteresis) / self.size) + 1
        for tx in range(here[0] - span, here[0] + span + 1):
            for ty in range(here[1] - span, here[1] + span + 1):
                if (tx, ty) not in self.subs:
                    best = min(best, rect_distance(x, y, (tx, ty), self.origin, self.size))
        return best
