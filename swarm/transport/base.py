"""The transport interface of the runtime and its in-memory implementation.

Processes (``WorldProcess``, ``AgentProcess``) talk only through a :class:`Transport`:

* ``publish(key, payload)``: fire and forget.
* ``subscribe(key_expr, capacity)``: a bounded ring buffer (oldest dropped first) that its owner
  drains with :meth:`Subscription.drain` once per control tick. No user code runs on the
  transport's threads.
* ``serve(key)`` / ``query(key, payload, timeout)``: request-reply; queries are non-blocking
  (:meth:`PendingQuery.poll`) so that a process can keep stepping while it waits.
* ``declare_token(key)`` / ``subscribe_liveliness(key_expr)``: presence.
* ``wait(timeout)``: sleep until something may have arrived (or ``timeout`` [s] passed).

:class:`InProcTransport` endpoints share one :class:`InProcBus`; delivery is synchronous and in
order, so a driver that steps every process by hand gets the same run every time.

:class:`ImpairedTransport` wraps any transport and makes what its owner *receives* late (a fixed
delay plus uniform jitter) or lost (with a probability), seeded for reproducibility: the
receive-side network impairment of ``--net-delay/--net-jitter/--net-loss`` (see
``docs/runtime.md``).
"""

from __future__ import annotations

import heapq
import math
import time
import zlib
from abc import ABC, abstractmethod
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

import numpy as np

__all__ = [
    "ImpairedTransport",
    "InProcBus",
    "InProcTransport",
    "IncomingQuery",
    "LivelinessChange",
    "LivelinessSubscription",
    "NetImpairment",
    "PendingQuery",
    "Queryable",
    "Received",
    "Subscription",
    "Token",
    "Transport",
    "impairment_rng",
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
    """A bounded ring buffer of received samples, drained by its owner."""

    def __init__(self, capacity: int) -> None:
        self._items: deque[Received] = deque(maxlen=max(1, capacity))
        self.dropped = 0  # samples pushed out of the ring before anyone drained them

    def push(self, item: Received) -> None:
        """Append ``item`` (transport side); drops the oldest when full."""
        if len(self._items) == self._items.maxlen:
            self.dropped += 1
        self._items.append(item)

    def drain(self) -> list[Received]:
        """Everything received since the last drain, oldest first."""
        out: list[Received] = []
        items = self._items
        while items:
            out.append(items.popleft())
        return out

    def close(self) -> None:
        """Stop receiving (the transport forgets it)."""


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
    def publish(self, key: str, payload: bytes) -> None:
        """Send ``payload`` to every subscriber matching ``key``."""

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

    @abstractmethod
    def wait(self, timeout: float) -> None:
        """Block until something may have arrived or ``timeout`` [s, wall] passed."""

    @abstractmethod
    def close(self) -> None:
        """Withdraw every token and subscription; idempotent."""


# ------------------------------------------------------------------------------- in-memory
class InProcBus:
    """The shared medium of :class:`InProcTransport` endpoints (one per simulated process)."""

    def __init__(self) -> None:
        self.subscriptions: list[tuple[str, Subscription, InProcTransport]] = []
        self.queryables: list[tuple[str, Queryable, InProcTransport]] = []
        self.live_subs: list[tuple[str, LivelinessSubscription, InProcTransport]] = []
        self.tokens: dict[int, tuple[str, InProcTransport]] = {}
        self._next_token = 0
        self.published = 0

    def endpoint(self) -> InProcTransport:
        """A new endpoint (like opening one Zenoh session)."""
        return InProcTransport(self)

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

    def publish(self, key: str, payload: bytes) -> None:
        if self.closed:
            return
        self.bus.published += 1
        for expr, sub, _owner in self.bus.subscriptions:
            if key_matches(expr, key):
                sub.push(Received(key, payload))

    def subscribe(self, key_expr: str, capacity: int = 16) -> Subscription:
        sub = Subscription(capacity)
        self.bus.subscriptions.append((key_expr, sub, self))
        return sub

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
        bus.subscriptions = [s for s in bus.subscriptions if s[2] is not self]
        bus.queryables = [q for q in bus.queryables if q[2] is not self]
        bus.live_subs = [s for s in bus.live_subs if s[2] is not self]


# ------------------------------------------------------------------------- impairment
@dataclass(frozen=True)
class NetImpairment:
    """Receive-side network impairment: every sample arrives ``delay_ms`` plus a uniform
    ``[0, jitter_ms]`` late [ms], or not at all with probability ``loss`` [0, 1]."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0

    def __post_init__(self) -> None:
        for name in ("delay_ms", "jitter_ms"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {v!r}")
        if not (math.isfinite(self.loss) and 0.0 <= self.loss <= 1.0):
            raise ValueError(f"loss must be a probability in [0, 1], got {self.loss!r}")

    @property
    def active(self) -> bool:
        """Whether this impairs anything at all."""
        return self.delay_ms > 0 or self.jitter_ms > 0 or self.loss > 0


def impairment_rng(seed: int, agent_id: str) -> np.random.SeedSequence:
    """The seed sequence of one agent's impairment: from the run's ``seed`` and the agent id
    (stable across processes and runs: CRC-32 of the id, not Python's salted ``hash``)."""
    return np.random.SeedSequence([int(seed) & 0xFFFFFFFF, zlib.crc32(agent_id.encode())])


_T = TypeVar("_T")


class _Held(Generic[_T]):
    """A heap of items held until their release time [s, the wrapper's clock]."""

    def __init__(self) -> None:
        self._heap: list[tuple[float, int, _T]] = []
        self._seq = 0

    def hold(self, release: float, item: _T) -> None:
        self._seq += 1
        heapq.heappush(self._heap, (release, self._seq, item))

    def due(self, now: float) -> list[_T]:
        out: list[_T] = []
        heap = self._heap
        while heap and heap[0][0] <= now:
            out.append(heapq.heappop(heap)[2])
        return out

    @property
    def next_release(self) -> float:
        return self._heap[0][0] if self._heap else math.inf

    def __len__(self) -> int:
        return len(self._heap)


class _ImpairedSubscription(Subscription):
    """Samples of ``inner``, each held ``delay + U(0, jitter)`` or lost; released in order of
    release time, so jitter reorders samples (as UDP or Wi-Fi do)."""

    def __init__(
        self,
        clock: Callable[[], float],
        impairment: NetImpairment,
        inner: Subscription,
        capacity: int,
        rng: np.random.Generator,
    ) -> None:
        super().__init__(capacity)
        self._clock = clock
        self._imp = impairment
        self._inner = inner
        self._rng = rng
        self._held: _Held[tuple[float, Received]] = _Held()
        self.lost = 0  # samples the impairment dropped
        self.delivered = 0
        self.delays: list[float] = []  # [s] hold time of every delivered sample

    def push(self, item: Received) -> None:
        """Hand ``item`` to the wrapped subscription (it is impaired when drained)."""
        self._inner.push(item)

    def _take(self, now: float) -> None:
        imp = self._imp
        for item in self._inner.drain():
            u, j = self._rng.random(2)
            if u < imp.loss:
                self.lost += 1
                continue
            self._held.hold(now + (imp.delay_ms + j * imp.jitter_ms) * 1e-3, (now, item))

    def drain(self) -> list[Received]:
        """Every held sample whose release time has come, in release order."""
        now = self._clock()
        self._take(now)
        for t_in, item in self._held.due(now):
            self.delays.append(now - t_in)
            self.delivered += 1
            super().push(item)
        return super().drain()

    @property
    def next_release(self) -> float:
        """Clock time [s] of the next held sample's release (inf when none is held)."""
        return self._held.next_release

    def close(self) -> None:
        self._inner.close()


class _ImpairedLiveliness(LivelinessSubscription):
    """Liveliness changes, delayed like samples but never lost and never reordered (Zenoh
    delivers token changes reliably and in order)."""

    def __init__(
        self,
        clock: Callable[[], float],
        impairment: NetImpairment,
        inner: LivelinessSubscription,
        rng: np.random.Generator,
    ) -> None:
        super().__init__()
        self._clock = clock
        self._imp = impairment
        self._inner = inner
        self._rng = rng
        self._held: _Held[LivelinessChange] = _Held()
        self._last = -math.inf

    def push(self, item: LivelinessChange) -> None:
        self._inner.push(item)

    def drain(self) -> list[LivelinessChange]:
        now = self._clock()
        imp = self._imp
        for item in self._inner.drain():
            j = float(self._rng.random())
            self._last = max(self._last, now + (imp.delay_ms + j * imp.jitter_ms) * 1e-3)
            self._held.hold(self._last, item)
        for change in self._held.due(now):
            super().push(change)
        return super().drain()

    @property
    def next_release(self) -> float:
        return self._held.next_release


class _ImpairedPending(PendingQuery):
    """A query whose replies are held ``delay + U(0, jitter)`` after they came in (never lost:
    a lost spawn reply would make an agent ask twice)."""

    def __init__(
        self,
        clock: Callable[[], float],
        impairment: NetImpairment,
        inner: PendingQuery,
        rng: np.random.Generator,
    ) -> None:
        self._clock = clock
        self._imp = impairment
        self._inner = inner
        self._rng = rng
        self._result: list[bytes] | None = None
        self.release = math.inf

    def poll(self) -> list[bytes] | None:
        now = self._clock()
        if self._result is None:
            result = self._inner.poll()
            if result is None:
                return None
            self._result = result
            j = float(self._rng.random())
            self.release = now + (self._imp.delay_ms + j * self._imp.jitter_ms) * 1e-3
        if now >= self.release:
            self.release = -math.inf
            return list(self._result)
        return None


class ImpairedTransport(Transport):
    """Receive-side network impairment around any :class:`Transport`.

    Every sample its owner receives (subscriptions) is held ``delay_ms + U(0, jitter_ms)`` [ms]
    from the moment the owner first drains it, or lost with probability ``loss``; held samples
    are released in order of release time, so jitter can reorder them. Query replies and
    liveliness changes are delayed the same way but never lost (Zenoh carries them reliably),
    and liveliness changes keep their order. What the owner sends (publish, replies, tokens)
    passes through untouched. :meth:`wait` wakes up when the next held item is due.

    Each subscription, liveliness subscription and query draws from its own generator, spawned
    in creation order from ``seed`` (see :func:`impairment_rng`), so a run with the same seed
    and the same message sequence gets the same delays and losses.

    Args:
        inner: the real transport (closed by :meth:`close`).
        impairment: delay, jitter, loss.
        seed: a ``numpy.random.SeedSequence`` (or an int).
        clock: monotonic clock [s]; injectable for tests.
    """

    def __init__(
        self,
        inner: Transport,
        impairment: NetImpairment,
        seed: np.random.SeedSequence | int = 0,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.inner = inner
        self.impairment = impairment
        self.clock = clock
        self._seeds = seed if isinstance(seed, np.random.SeedSequence) else (
            np.random.SeedSequence(seed)
        )  # fmt: skip
        self._subs: list[_ImpairedSubscription] = []
        self._lives: list[_ImpairedLiveliness] = []
        self._pending: list[_ImpairedPending] = []

    def _rng(self) -> np.random.Generator:
        return np.random.default_rng(self._seeds.spawn(1)[0])

    @property
    def lost(self) -> int:
        """Samples dropped by the impairment so far."""
        return sum(s.lost for s in self._subs)

    @property
    def delivered(self) -> int:
        """Samples released to the owner so far."""
        return sum(s.delivered for s in self._subs)

    def publish(self, key: str, payload: bytes) -> None:
        self.inner.publish(key, payload)

    def subscribe(self, key_expr: str, capacity: int = 16) -> Subscription:
        inner = self.inner.subscribe(key_expr, capacity=max(capacity, 64))
        sub = _ImpairedSubscription(self.clock, self.impairment, inner, capacity, self._rng())
        self._subs.append(sub)
        return sub

    def serve(self, key: str, capacity: int = 1024) -> Queryable:
        return self.inner.serve(key, capacity)

    def query(self, key: str, payload: bytes, timeout: float) -> PendingQuery:
        pending = _ImpairedPending(
            self.clock, self.impairment, self.inner.query(key, payload, timeout), self._rng()
        )
        self._pending = [p for p in self._pending if p.release != -math.inf]
        self._pending.append(pending)
        return pending

    def declare_token(self, key: str) -> Token:
        return self.inner.declare_token(key)

    def subscribe_liveliness(self, key_expr: str, history: bool = True) -> LivelinessSubscription:
        inner = self.inner.subscribe_liveliness(key_expr, history=history)
        sub = _ImpairedLiveliness(self.clock, self.impairment, inner, self._rng())
        self._lives.append(sub)
        return sub

    def next_release(self) -> float:
        """Clock time [s] at which the next held item is due (inf when nothing is held)."""
        times = [s.next_release for s in self._subs]
        times += [s.next_release for s in self._lives]
        times += [p.release for p in self._pending if math.isfinite(p.release)]
        return min(times, default=math.inf)

    def wait(self, timeout: float) -> None:
        """Sleep in the inner transport until something arrives, ``timeout`` [s] passed or the
        next held item is due."""
        due = self.next_release() - self.clock()
        self.inner.wait(max(0.0, min(timeout, due)))

    def close(self) -> None:
        self.inner.close()
