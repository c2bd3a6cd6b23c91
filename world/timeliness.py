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

It also keeps what the report says about timeliness: per agent the ticks it was running and the
commands that answered the tick then current (``ticks_answered``), the world's own late ticks,
and the start-up time (from the world's start to the first tick of its clock; in realtime the
clock starts only once every agent due at the start has spawned and answered, see
:class:`world.process.WorldProcess`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

__all__ = ["Timeliness"]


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

    def on_tick(self, running: list[str], late_by: float) -> None:
        """A tick ends with ``running`` agents; it started ``late_by`` [s] after its due time."""
        self.world_ticks += 1
        self.lag = max(late_by, 0.0)
        if self.lag > self.overload_lag:
            self.world_late_ticks += 1
        for agent_id in running:
            self.running_ticks[agent_id] = self.running_ticks.get(agent_id, 0) + 1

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
        }
        if self.startup is not None:
            out["startup_s"] = self.startup
        return out
