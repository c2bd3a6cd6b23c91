"""One transport shared by the agents of one process (an agent host), each with its own view.

:class:`SharedTransport` wraps one open transport (one Zenoh session: the process's connection,
as the process itself is shared) and hands every hosted agent a :meth:`SharedTransport.view`, a
:class:`~swarm.transport.base.Transport` of its own: its own subscriptions (rings), liveliness
subscriptions, queries, tokens and publications; closing a view ends exactly what that agent
declared, nothing of the others (its token goes, as when its process dies).

What the agents share is the reception: a key expression several of them subscribe to is
subscribed once on the inner transport, and :meth:`SharedTransport.pump` (called by the host's
loop) copies each sample into the ring of every view subscribed to it, so a state tile that ten
hosted agents watch crosses the network once. Liveliness is shared the same way; a view that
subscribes with ``history`` is told the tokens already seen.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from swarm.transport.base import (
    LivelinessChange,
    LivelinessSubscription,
    PendingQuery,
    Queryable,
    Subscription,
    Token,
    Transport,
)

__all__ = ["SharedTransport", "TransportView"]


@dataclass
class _Fan:
    inner: Subscription
    views: list[Subscription] = field(default_factory=list)


@dataclass
class _LiveFan:
    inner: LivelinessSubscription
    views: list[LivelinessSubscription] = field(default_factory=list)
    alive: set[str] = field(default_factory=set)


class SharedTransport:
    """The one transport of a process hosting many agents (see the module docstring)."""

    def __init__(self, inner: Transport, *, capacity: int = 256) -> None:
        self.inner = inner
        self.capacity = capacity
        self._fans: dict[str, _Fan] = {}
        self._live: dict[str, _LiveFan] = {}

    def view(self) -> TransportView:
        """A transport for one more hosted agent."""
        return TransportView(self)

    def pump(self) -> int:
        """Copy every sample received on the inner transport to the views subscribed to it;
        returns how many samples came in."""
        n = 0
        for fan in self._fans.values():
            items = fan.inner.drain()
            n += len(items)
            for item in items:
                for sub in fan.views:
                    sub.push(item)
        for live in self._live.values():
            for change in live.inner.drain():
                if change.alive:
                    live.alive.add(change.key)
                else:
                    live.alive.discard(change.key)
                for lsub in live.views:
                    lsub.push(change)
        return n

    def _subscribe(self, key_expr: str, sub: Subscription) -> None:
        fan = self._fans.get(key_expr)
        if fan is None:
            fan = self._fans[key_expr] = _Fan(self.inner.subscribe(key_expr, self.capacity))
        fan.views.append(sub)

        def leave() -> None:
            fan.views.remove(sub)
            if not fan.views:
                del self._fans[key_expr]
                fan.inner.close()

        sub.on_close = leave

    def _subscribe_liveliness(self, key_expr: str, sub: LivelinessSubscription,
                              history: bool) -> None:  # fmt: skip
        live = self._live.get(key_expr)
        if live is None:
            live = self._live[key_expr] = _LiveFan(self.inner.subscribe_liveliness(key_expr))
        if history:
            for key in sorted(live.alive):
                sub.push(LivelinessChange(key, True))
        live.views.append(sub)

    def _unsubscribe_liveliness(self, sub: LivelinessSubscription) -> None:
        for live in self._live.values():
            if sub in live.views:
                live.views.remove(sub)

    def traffic(self) -> tuple[int, int]:
        """``(samples, bytes)`` the process received on the inner transport's current
        subscriptions (what crossed the network once for all its agents)."""
        n = b = 0
        for fan in self._fans.values():
            dn, db = fan.inner.traffic()
            n += dn
            b += db
        return n, b

    def wait(self, timeout: float) -> None:
        """Sleep on the inner transport."""
        self.inner.wait(timeout)

    def close(self) -> None:
        """Close the inner transport (every view goes with it)."""
        self.inner.close()


class TransportView(Transport):
    """One hosted agent's transport on a :class:`SharedTransport`."""

    def __init__(self, shared: SharedTransport) -> None:
        self.shared = shared
        self.closed = False
        self._subs: list[Subscription] = []
        self._lives: list[LivelinessSubscription] = []
        self._tokens: list[Token] = []

    def publish(self, key: str, payload: bytes, *, droppable: bool = False) -> None:
        if not self.closed:
            self.shared.inner.publish(key, payload, droppable=droppable)

    def subscribe(self, key_expr: str, capacity: int = 16) -> Subscription:
        sub = Subscription(capacity)
        if not self.closed:
            self.shared._subscribe(key_expr, sub)
            self._subs.append(sub)
        return sub

    def serve(self, key: str, capacity: int = 1024) -> Queryable:
        return self.shared.inner.serve(key, capacity)

    def query(self, key: str, payload: bytes, timeout: float) -> PendingQuery:
        return self.shared.inner.query(key, payload, timeout)

    def declare_token(self, key: str) -> Token:
        tok = self.shared.inner.declare_token(key)
        self._tokens.append(tok)
        return tok

    def subscribe_liveliness(self, key_expr: str, history: bool = True) -> LivelinessSubscription:
        sub = LivelinessSubscription()
        self.shared._subscribe_liveliness(key_expr, sub, history)
        self._lives.append(sub)
        return sub

    def has_subscribers(self, key: str) -> bool:
        return self.shared.inner.has_subscribers(key)

    def wait(self, timeout: float) -> None:
        self.shared.wait(timeout)

    def close(self) -> None:
        """End this agent's subscriptions and tokens (the shared session stays)."""
        if self.closed:
            return
        self.closed = True
        for tok in self._tokens:
            tok.undeclare()
        for sub in self._subs:
            sub.close()
        for lsub in self._lives:
            self.shared._unsubscribe_liveliness(lsub)
        self._subs.clear()
        self._lives.clear()
