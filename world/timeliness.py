"""Late or gone: how the world tells a starved agent from a dead one, and how it starts its clock.

*Gone* is for the liveliness token: a killed process's token goes in milliseconds, a frozen or
cut-off one's after the lease (``docs/runtime.md``). *Late* is everything else: an agent whose
commands come late or not at all is braked by the watchdog (``stale_after``) and counted, never
declared lost for being slow. The one exception is an agent that sends nothing at all for
``silence_timeout`` seconds *while the world itself keeps time*: its process runs (its token is
there) but its loop does not -- hung. Silence is only counted over wall time in which the world
was on time (its last tick started at most ``overload_lag`` late and it polled at least every two
periods): on an overloaded machine every process is starved alike, the world (which needs more CPU
than any agent) first, so a slow world suspends the count instead of declaring the starved
agents lost.

The token has the same blind spot: a link whose keep-alives starve for a lease (two seconds) is
closed and reopened by Zenoh, and every token on it goes and comes back -- on a machine at ten
times its CPU budget a live host of 100 agents was declared lost so. :meth:`Timeliness.overloaded`
tells the world when, over the last :data:`OVERLOAD_WINDOW` seconds, its own ticks came at less
than :data:`OVERLOAD_SHARE` of their rate, or its polls (one at least every period or
:data:`POLL_EVERY`, also while it holds its clock at the start) came so late that more than
``1 - OVERLOAD_SHARE`` of the window was lost to waiting for the CPU: starvation adding up to
half a second in two, not one late tick. A token that goes then is waited for
(``WorldConfig.overload_grace``) before its agent is declared lost. Only the world's own
starvation counts: an agent host starved on another machine while the world keeps time is
declared lost when its tokens go, as any crash.

It also keeps what the report says about timeliness: per agent the ticks it was running and the
commands that answered the tick then current (``ticks_answered``), the world's own late ticks,
and the start-up time (from the world's start to the first tick of its clock; in realtime the
clock starts only once every agent due at the start has spawned and answered, see
:class:`world.process.WorldProcess`).
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass, field
from typing import Any

__all__ = ["OVERLOAD_SHARE", "OVERLOAD_WINDOW", "Timeliness"]

OVERLOAD_WINDOW = 2.0
"""[s, wall] over which the world's own tick rate tells an overload (a Zenoh lease: what a link
must starve for before it is closed)."""

OVERLOAD_SHARE = 0.75
"""Below this share of its nominal ticks in :data:`OVERLOAD_WINDOW` the world is overloaded."""

POLL_EVERY = 0.05
"""[s, wall] the longest the world sleeps between two polls (``WorldProcess.next_wakeup``; less
when its next tick is due sooner)."""


@dataclass
class Timeliness:
    """Counters and the overload-aware silence of one world (see the module docstring).

    ``period`` [s, wall] of a tick; ``overload_lag`` [s]: a tick started later than this is a
    late tick of the world; ``silence_timeout`` [s]: silence (while the world is on time) after
    which a running agent is lost.
    """

    period: float
    overload_lag: float
    silence_timeout: float
    started: float | None = None  # wall time [s] the clock started
    startup: float | None = None  # [s] from the world's start to that
    lag: float = 0.0  # [s] how late the last tick started
    world_ticks: int = 0
    world_late_ticks: int = 0
    silent: dict[str, float] = field(default_factory=dict)  # [s] of counted silence per agent
    running_ticks: dict[str, int] = field(default_factory=dict)
    current: dict[str, int] = field(default_factory=dict)  # commands for the current tick
    _last_check: float | None = None
    _tick_walls: deque[float] = field(default_factory=deque)  # the recent ticks [s, wall]
    _stalls: deque[tuple[float, float]] = field(default_factory=deque)  # (wall, late by) polls
    _last_poll: float | None = None
    waiting: dict[str, float] = field(default_factory=dict)  # token gone while starved: when
    link_flaps: int = 0  # tokens that came back while waited for

    def start(self, now: float, since: float) -> None:
        """The clock starts now (``since``: the world's own start) [s, wall]."""
        if self.started is None:
            self.started = now
            self.startup = now - since
            self._last_check = now

    def on_command(self, agent_id: str, *, current: bool) -> None:
        """A command of ``agent_id`` came (``current``: for the tick now running, first one)."""
        self.silent[agent_id] = 0.0
        if current:
            self.current[agent_id] = self.current.get(agent_id, 0) + 1

    def on_tick(self, running: list[str], late_by: float, now: float | None = None) -> None:
        """A tick ends with ``running`` agents; it started ``late_by`` [s] after its due time
        (``now`` [s, wall]: for :meth:`overloaded`)."""
        self.world_ticks += 1
        if now is not None:
            self._tick_walls.append(now)
            while self._tick_walls and self._tick_walls[0] < now - OVERLOAD_WINDOW:
                self._tick_walls.popleft()
        self.lag = max(late_by, 0.0)
        if self.lag > self.overload_lag:
            self.world_late_ticks += 1
        for agent_id in running:
            self.running_ticks[agent_id] = self.running_ticks.get(agent_id, 0) + 1

    def on_poll(self, now: float) -> None:
        """The world polls at ``now`` [s, wall]: a poll more than twice its cadence (its period,
        at least :data:`POLL_EVERY`) after the last one came late by the excess (a stall)."""
        cadence = max(self.period, POLL_EVERY)
        if self._last_poll is not None and now - self._last_poll > 2.0 * cadence:
            self._stalls.append((now, now - self._last_poll - cadence))
        while self._stalls and self._stalls[0][0] < now - OVERLOAD_WINDOW:
            self._stalls.popleft()
        self._last_poll = now

    def overloaded(self, now: float) -> float | None:
        """When the world is starved (the module docstring): its pace, the share of its nominal
        ticks it made in the last :data:`OVERLOAD_WINDOW` seconds up to ``now`` [s, wall] or the
        share of that window it was not stalled in, whichever is lower; ``None`` when it kept
        time."""
        if self.period <= 0:
            return None
        since = now - OVERLOAD_WINDOW
        while self._stalls and self._stalls[0][0] < since:
            self._stalls.popleft()
        share = 1.0 - min(sum(late for _, late in self._stalls) / OVERLOAD_WINDOW, 1.0)
        if self.started is not None and now - self.started >= OVERLOAD_WINDOW:
            walls = self._tick_walls
            while walls and walls[0] < since:
                walls.popleft()
            share = min(share, len(walls) * self.period / OVERLOAD_WINDOW)
        return share if share < OVERLOAD_SHARE else None

    def token_went(self, agent_id: str, now: float, grace: float) -> float | None:
        """``agent_id``'s token went at ``now`` [s, wall]: the world's pace when it is starved
        (:meth:`overloaded`; the token is then waited for up to ``grace`` [s]), ``None`` when the
        agent is lost now."""
        share = self.overloaded(now) if grace > 0 else None
        if share is not None:
            self.waiting.setdefault(agent_id, now)
        return share

    def token_back(self, agent_id: str, now: float, running: bool) -> float | None:
        """``agent_id``'s token came back: how long [s] it was waited for (``None``: it was
        not); a flap of the link when the agent is still ``running`` (counted)."""
        went = self.waiting.pop(agent_id, None)
        if went is None:
            return None
        self.link_flaps += int(running)
        return now - went

    def tokens_not_back(self, now: float, grace: float) -> list[str]:
        """The agents whose token has been waited for longer than ``grace`` [s] (no longer)."""
        out = [a for a, went in self.waiting.items() if now - went > grace]
        for agent_id in out:
            del self.waiting[agent_id]
        return out

    def silence(self, running: list[str], now: float) -> list[tuple[str, float]]:
        """Count silence up to ``now`` [s, wall] (only while the world is on time); the agents
        of ``running`` silent for longer than ``silence_timeout``, with their silence [s]."""
        if self.started is None or self._last_check is None:
            return []
        dt = now - self._last_check
        self._last_check = now
        if dt <= 0 or dt > 2.0 * self.period or self.lag > self.overload_lag:
            return []  # the world itself was late: nobody's silence counts
        out = []
        for agent_id in running:
            s = self.silent.get(agent_id, 0.0) + dt
            self.silent[agent_id] = s
            if s > self.silence_timeout:
                out.append((agent_id, s))
        return out

    def extra(self) -> dict[str, Any]:
        """What goes into ``report.json`` ``extra``."""
        expected = sum(self.running_ticks.values())
        answered = sum(min(self.current.get(a, 0), n) for a, n in self.running_ticks.items())
        out: dict[str, Any] = {
            "ticks_answered": {
                "fraction": answered / expected if expected else None,
                "current": answered,
                "expected": expected,
            },
            "world_ticks": self.world_ticks,
            "world_late_ticks": self.world_late_ticks,
            "link_flaps": self.link_flaps,
        }
        if self.startup is not None:
            out["startup_s"] = self.startup
        return out
