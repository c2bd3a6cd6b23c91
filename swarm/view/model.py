"""What the live view knows of a running world, fed by its messages (no transport, no I/O).

:class:`LiveModel` merges :class:`~swarm.wire.messages.State` messages *by tick*: each message may
carry any subset of the bodies of its tick (today one full state per tick; with per-region
tiles, one message per tile), and a body's entry is replaced only by a message of the same or a
newer tick. So full states, tiles, late or repeated (heartbeat) messages all give the newest known
position of every body. Events give the statuses (spawned, arrived, lost, failed, no_path,
refused) and the contact marks; plans the paths; the map query the map.

:meth:`LiveModel.frame` is the downsampled picture sent to browsers: positions rounded to 1 cm,
each agent's data age, the world's tick rate measured over the last seconds, the last events.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from swarm.core.grid import OccupancyGrid
from swarm.wire import messages as m

__all__ = ["Body", "LiveModel"]

_STATUS_OF_EVENT = {
    "spawned": "running",
    "arrived": "arrived",
    "lost": "lost",
    "failed": "failed",
    "no_path": "no_path",
    "refused": "refused",
}
_MAX_EVENTS = 200
_MAX_CONTACTS = 2000


@dataclass
class Body:
    """The newest known state of one body: ``tick``, ``time`` [s, simulated], position [m],
    velocity [m/s], radius [m], wire ``flags``; ``stamp`` [s, epoch] the world measured it,
    ``received`` [s, epoch] the view got it."""

    tick: int
    time: float
    x: float
    y: float
    vx: float
    vy: float
    r: float
    flags: int
    stamp: float
    received: float


class LiveModel:
    """The live picture of world ``world`` (see the module docstring)."""

    def __init__(self, world: str) -> None:
        self.world = world
        self.bodies: dict[str, Body] = {}
        self.status: dict[str, str] = {}
        self.paths: dict[str, list[list[float]]] = {}
        self.goals: dict[str, list[float]] = {}
        self.paths_version = 0
        self.grid: OccupancyGrid | None = None
        self.map_version = 0
        self.events: deque[list[Any]] = deque(maxlen=_MAX_EVENTS)
        self.event_seq = 0
        self.contacts: deque[list[float]] = deque(maxlen=_MAX_CONTACTS)
        self.tick = -1
        self.time = 0.0
        self.world_alive = False
        self.last_state_wall = math.nan
        self._ticks: deque[tuple[float, int, float]] = deque()  # (wall, tick, sim time)
        self.states = 0
        self.dropped = 0  # malformed messages

    # ------------------------------------------------------------------ inputs
    def on_state(self, msg: m.State, now: float) -> None:
        """Merge one state message (any subset of its tick's bodies), received at ``now`` [s,
        epoch]."""
        self.states += 1
        tick = int(msg.tick)
        for k, agent_id in enumerate(msg.ids):
            b = self.bodies.get(agent_id)
            if b is not None and b.tick > tick:
                continue  # an older tick than what we have for this body
            p, v = msg.positions[k], msg.velocities[k]
            self.bodies[agent_id] = Body(tick, float(msg.time), float(p[0]), float(p[1]),
                                         float(v[0]), float(v[1]), float(msg.radii[k]),
                                         int(msg.flags[k]), float(msg.stamp), now)  # fmt: skip
            if agent_id not in self.status:
                self.status[agent_id] = "running" if msg.flags[k] & m.FLAG_ACTIVE else "parked"
        if tick > self.tick:
            self.tick = tick
            self.time = float(msg.time)
            self._ticks.append((now, tick, float(msg.time)))
            while len(self._ticks) > 2 and now - self._ticks[0][0] > 3.0:
                self._ticks.popleft()
        self.last_state_wall = now

    def on_event(self, ev: m.Event) -> None:
        """Apply a world event: statuses, contact marks, the event log."""
        if ev.kind == "schedule":
            return
        status = _STATUS_OF_EVENT.get(ev.kind)
        if status is not None and ev.agent:
            self.status[ev.agent] = status
        if ev.kind == "collision" and ev.agent in self.bodies:
            b = self.bodies[ev.agent]
            self.contacts.append([round(ev.time, 3), round(b.x, 3), round(b.y, 3)])
        self.event_seq += 1
        self.events.append([self.event_seq, round(ev.time, 3), ev.kind, ev.agent, ev.detail])

    def on_plan(self, plan: m.Plan) -> None:
        """An agent's planned path."""
        self.paths[plan.id] = np.round(plan.waypoints, 3).tolist()
        if len(plan.waypoints):
            self.goals[plan.id] = [round(float(v), 3) for v in plan.waypoints[-1]]
        self.paths_version += 1

    def on_map(self, grid: OccupancyGrid) -> None:
        """The world's map."""
        self.grid = grid
        self.map_version += 1

    def on_world_alive(self, alive: bool) -> None:
        """The world's liveliness token appeared or went."""
        self.world_alive = alive

    # ------------------------------------------------------------------ outputs
    def tick_rate(self) -> tuple[float, float]:
        """``(ticks per wall second, simulated seconds per wall second)`` over the last 3 s
        (0 when fewer than two ticks were seen)."""
        if len(self._ticks) < 2:
            return 0.0, 0.0
        (w0, k0, t0), (w1, k1, t1) = self._ticks[0], self._ticks[-1]
        span = w1 - w0
        if span <= 0:
            return 0.0, 0.0
        return (k1 - k0) / span, (t1 - t0) / span

    def age(self, b: Body, now: float) -> float:
        """How old [s] the view's data of body ``b`` is at ``now`` [s, epoch]: from the world's
        stamp when it has one and it is plausible (clocks in sync), else from its arrival."""
        if b.stamp > 0:
            age = now - b.stamp
            if -1.0 <= age < 3600.0:
                return max(0.0, age)
        return max(0.0, now - b.received)

    def frame(self, now: float) -> dict[str, Any]:
        """The picture at ``now`` [s, epoch] for the browser (JSON-serialisable)."""
        rate, speed = self.tick_rate()
        agents = []
        counts: dict[str, int] = {}
        for agent_id, b in self.bodies.items():
            status = self.status.get(agent_id, "running")
            counts[status] = counts.get(status, 0) + 1
            agents.append([agent_id, round(b.x, 2), round(b.y, 2), round(b.r, 3), status,
                           round(self.age(b, now) * 1000.0)])  # fmt: skip
        stale = now - self.last_state_wall if math.isfinite(self.last_state_wall) else None
        return {
            "type": "frame",
            "world": self.world,
            "alive": self.world_alive,
            "tick": self.tick,
            "t": round(self.time, 3),
            "rate": round(rate, 2),
            "speed": round(speed, 3),
            "stale": None if stale is None else round(stale, 2),
            "agents": agents,
            "counts": counts,
            "contacts": list(self.contacts),
            "events": list(self.events)[-30:],
            "paths_version": self.paths_version,
            "map_version": self.map_version,
        }

    def paths_message(self) -> dict[str, Any]:
        """Every planned path and goal (sent when they change)."""
        return {"type": "paths", "version": self.paths_version, "paths": dict(self.paths),
                "goals": dict(self.goals)}  # fmt: skip

    def map_message(self) -> dict[str, Any]:
        """The map and the view bounds (sent once and when it changes)."""
        from swarm.results.webpage import map_info

        if self.grid is None:
            return {"type": "map", "version": 0, "map": None, "bounds": None}
        x0, x1, y0, y1 = self.grid.extent
        return {"type": "map", "version": self.map_version, "map": map_info(self.grid),
                "bounds": [x0, y0, x1, y1]}  # fmt: skip
