"""How far a sender's wall clock is from ours, from what we receive: the ages of its data.

The world stamps every :class:`~swarm.wire.messages.State` with its host's wall clock
(``State.stamp``, Unix seconds). The age of a state is ``arrival - stamp`` only if both hosts'
clocks agree; robots without a real-time clock or time sync often disagree by seconds. Write
``d = arrival - stamp = delay + offset``, ``offset`` being our clock minus the sender's and
``delay >= 0`` the one-way delay. Then, as NTP reasons:

* ``offset <= min(d)`` (the least delayed message had a delay of at least 0), and
* ``offset >= min(d) - min(rtt)`` where ``rtt`` is a round trip to the sender measured on our
  own monotonic clock (the one-way delay back cannot exceed a round trip).

:class:`ClockOffset` keeps both minima over a sliding window (so a drifting clock is followed)
and takes the offset as 0 when 0 lies in that interval (the clocks agree as far as anything can
tell: all of ``d`` is delay, the ages are exact), and otherwise the middle of the interval (the
clocks demonstrably disagree; the age is then known to within half a round trip). Before any
round trip is measured only the upper bound exists, and the offset is 0 unless ``min(d)`` is
negative. The agent measures round trips with the queries it makes anyway (the map) and with
a periodic query of the world's statistics (:mod:`swarm.agent.process`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from swarm.transport.base import PendingQuery, Transport

__all__ = ["ClockOffset", "Pinger", "WindowMin"]


@dataclass
class WindowMin:
    """The minimum of the values seen over roughly the last ``window`` [s] (at least the last
    ``window * (buckets - 1) / buckets``): ``buckets`` partial minima, the oldest dropped as
    time goes on."""

    window: float = 30.0
    buckets: int = 6
    _mins: list[tuple[float, float]] = field(default_factory=list)  # (bucket start, min)

    def add(self, value: float, now: float) -> None:
        """Record ``value`` seen at ``now`` [s, any monotonic clock]."""
        span = self.window / self.buckets
        if not self._mins or now - self._mins[-1][0] >= span:
            self._mins.append((now, value))
        elif value < self._mins[-1][1]:
            self._mins[-1] = (self._mins[-1][0], value)
        while len(self._mins) > self.buckets or (
            len(self._mins) > 1 and now - self._mins[0][0] > self.window
        ):
            self._mins.pop(0)

    @property
    def value(self) -> float:
        """The minimum over the window (``inf`` when nothing was seen)."""
        return min((v for _, v in self._mins), default=math.inf)

    def clear(self) -> None:
        """Forget everything."""
        self._mins.clear()


class ClockOffset:
    """Our wall clock minus one sender's, estimated from what we receive (module docstring).

    Times: ``stamp`` [s, the sender's wall clock], ``arrival`` [s, our wall clock], ``now`` [s,
    our monotonic clock] (for the window), ``rtt`` [s]."""

    def __init__(self, window: float = 30.0) -> None:
        self._d = WindowMin(window)
        self._rtt = WindowMin(window)

    def observe(self, stamp: float, arrival: float, now: float) -> None:
        """A message stamped ``stamp`` by the sender arrived at ``arrival``."""
        self._d.add(arrival - stamp, now)

    def observe_round_trip(self, rtt: float, now: float) -> None:
        """A query to the sender was answered ``rtt`` after it was sent."""
        if rtt >= 0:
            self._rtt.add(rtt, now)

    def bounds(self) -> tuple[float, float]:
        """``(lower, upper)`` bounds of the offset [s] (``-inf``/``inf`` where unknown)."""
        hi, rtt = self._d.value, self._rtt.value
        return (hi - rtt if math.isfinite(hi) and math.isfinite(rtt) else -math.inf), hi

    @property
    def offset(self) -> float:
        """The estimate [s]: 0 while the clocks cannot be told apart, else the middle of the
        bounds (the upper bound while no round trip is known)."""
        lo, hi = self.bounds()
        if not math.isfinite(hi) or lo <= 0.0 <= hi:
            return 0.0
        return hi if not math.isfinite(lo) else 0.5 * (lo + hi)

    @property
    def synchronised(self) -> bool:
        """Whether the clocks agree as far as the observations tell (offset taken as 0)."""
        lo, hi = self.bounds()
        return not math.isfinite(hi) or lo <= 0.0 <= hi

    def age(self, stamp: float, arrival: float) -> float:
        """How old [s, wall] a message stamped ``stamp`` is at ``arrival`` (never negative)."""
        return max(0.0, arrival - stamp - self.offset)

    def reset(self) -> None:
        """Forget the sender (e.g. the world restarted, maybe on another host)."""
        self._d.clear()
        self._rtt.clear()


class Pinger:
    """Times a query of ``key`` (any queryable that answers at once, such as the world's
    statistics) every ``period`` [s]; :meth:`poll` returns each round trip [s] once it is
    answered. Unanswered queries (timed out after ``timeout``) give nothing."""

    def __init__(
        self, transport: Transport, key: str, period: float = 1.0, timeout: float = 2.0
    ) -> None:
        self.transport = transport
        self.key = key
        self.period = period
        self.timeout = timeout
        self._pending: PendingQuery | None = None
        self._sent = -math.inf
        self._next = -math.inf

    def poll(self, now: float) -> float | None:
        """Send the next query when due; the round trip of one just answered, else ``None``.
        ``now`` [s, monotonic]."""
        if self._pending is None:
            if now >= self._next:
                self._pending = self.transport.query(self.key, b"", self.timeout)
                self._sent = now
            return None
        replies = self._pending.poll()
        if replies is None:
            return None
        self._pending = None
        self._next = now + self.period
        return now - self._sent if replies else None
