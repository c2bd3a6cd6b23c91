"""The transport interface of the runtime.

Processes (``WorldProcess``, ``AgentProcess``) talk only through a :class:`Transport`:

* ``publish(key, payload, droppable=False)``: fire and forget (``droppable``: may be dropped
  under congestion instead of blocking the publisher).
* ``subscribe(key_expr, capacity)``: a bounded ring buffer (oldest dropped first) that its owner
  drains with :meth:`Subscription.drain` once per control tick. No user code runs on the
  transport's threads.
* ``serve(key)`` / ``query(key, payload, timeout)``: request-reply; queries are non-blocking
  (:meth:`PendingQuery.poll`) so that a process can keep stepping while it waits.
* ``declare_token(key)`` / ``subscribe_liveliness(key_expr)``: presence.
* ``has_subscribers(key)``: whether publishing ``key`` would reach anyone.
* ``wait(timeout)``: sleep until something may have arrived (or ``timeout`` [s] passed).

:class:`InProcTransport` endpoints share one :class:`InProcBus`; delivery is synchronous and in
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

__all__ = [
    "IncomingQuery",
    "LivelinessChange",
    "LivelinessSubscription",
    "PendingQuery",
    "Queryable",
    "Received",
    "Subscription",
    "Token",
    "Transport",
    "key_matches",
]


def key_matches(key_expr: str, key: str) -> bool:
    """Whether concrete ``key`` matches ``key_expr`` (``*`` = one chunk, ``**`` = any number).

    Like Zenoh, a ``**`` does not match a chunk that starts with ``@``.
    """
    return _match(key_expr.split("/"), key.split("/"))


def _match(pat: list[str], parts: list[str]) -> bool:
    if not pat:
        return not parts
    head = pat[0]
    if head == "**":
        if _match(pat[1:], parts):
            return True
        return bool(parts) and not parts[0].startswith("@") and _match(pat, parts[1:])
    if not parts:
        return False
    ok = bool(parts[0]) and not parts[0].startswith("@") if head == "*" else head == parts[0]
    return ok and _match(pat[1:], parts[1:])


@dataclass(frozen=True)
class Received:
    """One received sample: concrete ``key`` and raw ``payload`` bytes."""

    key: str
    payload: bytes


@dataclass(frozen=True)
class LivelinessChange:
    """A liveliness token ``key`` appeared (``alive``) or disappeared."""

    key: str
    alive: bool


class Subscription:
    """A bounded ring buffer of received samples, drained by its owner.

    It counts what it received (``received`` samples, ``received_bytes`` of payload) and
    :meth:`close` ends it: the transport stops delivering (a Zenoh subscriber is undeclared)."""

    def __init__(self, capacity: int) -> None:
        self._items: deque[Received] = deque(maxlen=max(1, capacity))
        self.dropped = 0  # samples pushed out of the ring before anyone drained them
        self.received = 0
        self.received_bytes = 0
        self.closed = False
        self.on_close: Callable[[], None] | None = None  # set by the transport

    def push(self, item: Received) -> None:
        """Append ``item`` (transport side); drops the oldest when full."""
        self.received += 1
        self.received_bytes += len(item.payload)
        if len(self._items) == self._items.maxlen:
            self.dropped += 1
        self._items.append(item)

    def traffic(self) -> tuple[int, int]:
        """``(samples, payload bytes)`` that arrived from the network so far."""
        return self.received, self.received_bytes

    def drain(self) -> list[Received]:
        """Everything received since the last drain, oldest first."""
        out: list[Received] = []
        items = self._items
        while items:
            out.append(items.popleft())
        return out

    def close(self) -> None:
        """Stop receiving: the transport forgets it (idempotent)."""
        if self.closed:
            return
        self.closed = True
        on_close, self.on_close = self.on_close, None
        if on_close is not None:
            on_close()


class LivelinessSubscription:
    """Appearing/disappearing liveliness tokens, drained by their owner."""

    def __init__(self) -> None:
        self._items: deque[LivelinessChange] = deque()

    def push(self, item: LivelinessChange) -> None:
        """Append ``item`` (transport side)."""
        self._items.append(item)

    def drain(self) -> list[LivelinessChange]:
        """Every change since the last drain, oldest first."""
        out: list[LivelinessChange] = []
        while self._items:
            out.append(self._items.popleft())
        return out


class IncomingQuery(ABC):
    """A request received by a :class:`Queryable`; answer it once with :meth:`reply`."""

    key: str
    payload: bytes

    @abstractmethod
    def reply(self, payload: bytes) -> None:
        """Send the one reply and finish the query."""

    @abstractmethod
    def reply_error(self, message: str) -> None:
        """Finish the query with an error."""


class Queryable:
    """Requests received on a served key, drained by their owner."""

    def __init__(self, capacity: int = 1024) -> None:
        self._items: deque[IncomingQuery] = deque(maxlen=capacity)

    def push(self, query: IncomingQuery) -> None:
        """Append ``query`` (transport side)."""
        self._items.append(query)

    def drain(self) -> list[IncomingQuery]:
        """Every request since the last drain, oldest first."""
        out: list[IncomingQuery] = []
        while self._items:
            out.append(self._items.popleft())
        return out


class PendingQuery(ABC):
    """A query in flight."""

    @abstractmethod
    def poll(self) -> list[bytes] | None:
        """``None`` while in flight; then the list of reply payloads (empty on timeout or
        when nobody serves the key)."""


class Token(ABC):
    """A declared liveliness token."""

    @abstractmethod
    def undeclare(self) -> None:
        """Withdraw the token (subscribers see it disappear)."""


class Transport(ABC):
    """What a process needs from the network. See the module docstring."""

    @abstractmethod
    def publish(self, key: str, payload: bytes, *, droppable: bool = False) -> None:
        """Send ``payload`` to every subscriber matching ``key``. ``droppable``: a sample that a
        newer one supersedes (a state): under congestion it may be dropped rather than make the
        publisher wait; anything else is never dropped (commands, events)."""

    @abstractmethod
    def subscribe(self, key_expr: str, capacity: int = 16) -> Subscription:
        """A ring buffer of the newest ``capacity`` samples on ``key_expr``."""

    @abstractmethod
    def serve(self, key: str, capacity: int = 1024) -> Queryable:
        """Receive queries on ``key``."""

    @abstractmethod
    def query(self, key: str, payload: bytes, timeout: float) -> PendingQuery:
        """Ask whoever serves ``key``; give up after ``timeout`` [s, wall]."""

    @abstractmethod
    def declare_token(self, key: str) -> Token:
        """Announce presence at ``key`` until undeclared or closed."""

    @abstractmethod
    def subscribe_liveliness(self, key_expr: str, history: bool = True) -> LivelinessSubscription:
        """Tokens matching ``key_expr`` appearing and disappearing (``history``: also the ones
        already there)."""

    def has_subscribers(self, key: str) -> bool:
        """Whether anyone may be subscribed to ``key`` now (``True`` when the transport cannot
        tell). Lets a publisher skip building what nobody would receive."""
        return True

    @abstractmethod
    def wait(self, timeout: float) -> None:
        """Block until something may have arrived or ``timeout`` [s, wall] passed."""

    @abstractmethod
    def close(self) -> None:
        """Withdraw every token and subscription; idempotent."""
