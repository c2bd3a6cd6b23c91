"""Injected network impairment: :class:`ImpairedTransport` wraps any transport and makes what its
owner *receives* late (a fixed delay plus uniform jitter) or lost (with a probability), seeded
for reproducibility: the receive-side impairment of ``--net-delay/--net-jitter/--net-loss`` (see
``docs/runtime.md``). This kernel has no ``tc netem``, so latency is injected here.
"""

from __future__ import annotations

import heapq
import math
import time
import zlib
from collections.abc import Callable
from dataclasses import dataclass
from typing import Generic, TypeVar

import numpy as np

from swarm.transport.base import (
    LivelinessChange,
    LivelinessSubscription,
    PendingQuery,
    Queryable,
    Received,
    Subscription,
    Token,
    Transport,
)

__all__ = ["ImpairedTransport", "NetImpairment", "impairment_rng"]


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

    def traffic(self) -> tuple[int, int]:
        """What arrived from the network (before the impairment)."""
        return self._inner.traffic()

    def close(self) -> None:
        self.closed = True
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
        self._gone = [0, 0]  # lost, delivered of subscriptions closed since
        self._lives: list[_ImpairedLiveliness] = []
        self._pending: list[_ImpairedPending] = []

    def _rng(self) -> np.random.Generator:
        return np.random.default_rng(self._seeds.spawn(1)[0])

    @property
    def lost(self) -> int:
        """Samples dropped by the impairment so far."""
        return self._gone[0] + sum(s.lost for s in self._subs)

    @property
    def delivered(self) -> int:
        """Samples released to the owner so far."""
        return self._gone[1] + sum(s.delivered for s in self._subs)

    def publish(self, key: str, payload: bytes, *, droppable: bool = False) -> None:
        self.inner.publish(key, payload, droppable=droppable)

    def subscribe(self, key_expr: str, capacity: int = 16) -> Subscription:
        inner = self.inner.subscribe(key_expr, capacity=max(capacity, 64))
        sub = _ImpairedSubscription(self.clock, self.impairment, inner, capacity, self._rng())
        for old in [x for x in self._subs if x.closed]:
            self._gone[0] += old.lost
            self._gone[1] += old.delivered
        self._subs = [x for x in self._subs if not x.closed]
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

    def has_subscribers(self, key: str) -> bool:
        return self.inner.has_subscribers(key)

    def subscribe_liveliness(self, key_expr: str, history: bool = True) -> LivelinessSubscription:
        inner = self.inner.subscribe_liveliness(key_expr, history=history)
        sub = _ImpairedLiveliness(self.clock, self.impairment, inner, self._rng())
        self._lives.append(sub)
        return sub

    def next_release(self) -> float:
        """Clock time [s] at which the next held item is due (inf when nothing is held)."""
        times = [s.next_release for s in self._subs if not s.closed]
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
