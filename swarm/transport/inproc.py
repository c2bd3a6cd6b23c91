"""The in-memory transport: :class:`InProcTransport` endpoints of one :class:`InProcBus`.

Delivery is synchronous and in order, so a driver that steps every process by hand gets the
same run every time (``swarm run --transport inproc`` and the tests).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

from swarm.transport.base import (
    IncomingQuery,
    LivelinessChange,
    LivelinessSubscription,
    PendingQuery,
    Queryable,
    Received,
    Subscription,
    Token,
    Transport,
    key_matches,
)

__all__ = ["InProcBus", "InProcTransport"]


class InProcBus:
    """The shared medium of :class:`InProcTransport` endpoints (one per simulated process)."""

    def __init__(self) -> None:
        self.subscriptions: list[tuple[str, Subscription, InProcTransport]] = []
        # the same, indexed: exact keys by key, wildcard expressions in a list
        self._exact: dict[str, list[Subscription]] = {}
        self._wild: list[tuple[str, Subscription]] = []
        self.queryables: list[tuple[str, Queryable, InProcTransport]] = []
        self.live_subs: list[tuple[str, LivelinessSubscription, InProcTransport]] = []
        self.tokens: dict[int, tuple[str, InProcTransport]] = {}
        self._next_token = 0
        self.published = 0

    def endpoint(self) -> InProcTransport:
        """A new endpoint (like opening one Zenoh session)."""
        return InProcTransport(self)

    def _add(self, key_expr: str, sub: Subscription, owner: InProcTransport) -> None:
        self.subscriptions.append((key_expr, sub, owner))
        if "*" in key_expr:
            self._wild.append((key_expr, sub))
        else:
            self._exact.setdefault(key_expr, []).append(sub)

    def _remove(self, subs: set[int]) -> None:
        """Forget the subscriptions whose ``id`` is in ``subs``."""
        self.subscriptions = [e for e in self.subscriptions if id(e[1]) not in subs]
        self._wild = [e for e in self._wild if id(e[1]) not in subs]
        for key in list(self._exact):
            kept = [x for x in self._exact[key] if id(x) not in subs]
            if kept:
                self._exact[key] = kept
            else:
                del self._exact[key]

    def _matching(self, key: str) -> list[Subscription]:
        out = list(self._exact.get(key, ()))
        out += [sub for expr, sub in self._wild if key_matches(expr, key)]
        return out

    def _token_id(self) -> int:
        self._next_token += 1
        return self._next_token

    def _liveliness(self, key: str, alive: bool) -> None:
        for expr, sub, _owner in self.live_subs:
            if key_matches(expr, key):
                sub.push(LivelinessChange(key, alive))


class _InProcQuery(IncomingQuery):
    def __init__(self, key: str, payload: bytes, pending: _InProcPending) -> None:
        self.key = key
        self.payload = payload
        self._pending = pending

    def reply(self, payload: bytes) -> None:
        self._pending.replies.append(payload)
        self._pending.done = True

    def reply_error(self, message: str) -> None:
        self._pending.done = True


@dataclass(eq=False)
class _InProcPending(PendingQuery):
    deadline: float
    replies: list[bytes] = field(default_factory=list)
    done: bool = False

    def poll(self) -> list[bytes] | None:
        if self.done or time.monotonic() > self.deadline:
            self.done = True
            return list(self.replies)
        return None


class _InProcToken(Token):
    def __init__(self, bus: InProcBus, token_id: int) -> None:
        self._bus = bus
        self._id = token_id

    def undeclare(self) -> None:
        entry = self._bus.tokens.pop(self._id, None)
        if entry is not None:
            self._bus._liveliness(entry[0], False)


class InProcTransport(Transport):
    """An in-memory endpoint: synchronous, in-order delivery through an :class:`InProcBus`."""

    def __init__(self, bus: InProcBus) -> None:
        self.bus = bus
        self.closed = False

    def publish(self, key: str, payload: bytes, *, droppable: bool = False) -> None:
        if self.closed:
            return
        self.bus.published += 1
        for sub in self.bus._matching(key):
            sub.push(Received(key, payload))

    def subscribe(self, key_expr: str, capacity: int = 16) -> Subscription:
        sub = Subscription(capacity)
        self.bus._add(key_expr, sub, self)
        sub.on_close = lambda: self.bus._remove({id(sub)})
        return sub

    def has_subscribers(self, key: str) -> bool:
        return bool(self.bus._matching(key))

    def serve(self, key: str, capacity: int = 1024) -> Queryable:
        q = Queryable(capacity)
        self.bus.queryables.append((key, q, self))
        return q

    def query(self, key: str, payload: bytes, timeout: float) -> PendingQuery:
        pending = _InProcPending(deadline=time.monotonic() + timeout)
        targets = [q for expr, q, _o in self.bus.queryables if key_matches(expr, key)]
        if not targets:
            pending.done = True
        for q in targets[:1]:
            q.push(_InProcQuery(key, payload, pending))
        return pending

    def declare_token(self, key: str) -> Token:
        tid = self.bus._token_id()
        self.bus.tokens[tid] = (key, self)
        self.bus._liveliness(key, True)
        return _InProcToken(self.bus, tid)

    def subscribe_liveliness(self, key_expr: str, history: bool = True) -> LivelinessSubscription:
        sub = LivelinessSubscription()
        if history:
            for key, _owner in self.bus.tokens.values():
                if key_matches(key_expr, key):
                    sub.push(LivelinessChange(key, True))
        self.bus.live_subs.append((key_expr, sub, self))
        return sub

    def wait(self, timeout: float) -> None:
        """Returns at once: an in-process driver steps every participant itself."""

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        bus = self.bus
        for tid, (key, owner) in list(bus.tokens.items()):
            if owner is self:
                del bus.tokens[tid]
                bus._liveliness(key, False)
        bus._remove({id(s[1]) for s in bus.subscriptions if s[2] is self})
        bus.queryables = [q for q in bus.queryables if q[2] is not self]
        bus.live_subs = [s for s in bus.live_subs if s[2] is not self]
