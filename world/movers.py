"""People and other non-cooperative movers: bodies the world itself drives along a scripted
path (``[[movers]]``, :class:`~swarm.scenario.spec.MoverSpec`). They avoid no one: their command
is the path's direction at their speed, whatever is in the way; the actuator bound of every
body applies (they start and turn as a walking person does, within ``max_accel``).

A mover spawns at ``spawn_at`` once its first point is clear; with ``loop`` it walks the path
back and forth forever, otherwise it stops at the last point and stays there, parked.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.scenario.spec import MoverSpec
from world.physics import World

__all__ = ["Movers"]


@dataclass
class _Walk:
    spec: MoverSpec
    target: int = 1  # index of the path point it walks to
    step: int = 1  # +1 forward, -1 back (loop)
    done: bool = False


class Movers:
    """The scripted bodies of a world (see the module docstring)."""

    def __init__(self, specs: tuple[MoverSpec, ...] | list[MoverSpec]) -> None:
        self._waiting = sorted(specs, key=lambda s: s.spawn_at)
        self._walks: dict[str, _Walk] = {}
        self.ids: set[str] = {s.id for s in specs}

    def spawn_due(self, world: World, time: float) -> list[str]:
        """Add the movers due at simulated ``time`` whose start is clear; their ids."""
        out, keep = [], []
        for spec in self._waiting:
            start = spec.path[0]
            if spec.spawn_at > time + 1e-9 or world.check_spawn(
                spec.id, start, spec.radius, spec.speed
            ):
                keep.append(spec)
                continue
            world.add_agent(spec.id, start, spec.radius, spec.speed)
            world.mark_mover(spec.id)
            self._walks[spec.id] = _Walk(spec)
            out.append(spec.id)
        self._waiting = keep
        return out

    def commands(self, world: World, horizon: float) -> tuple[list[str], NDArray[np.float64]]:
        """Target velocities [m/s] of the walking movers for the next ``horizon`` [s]."""
        ids: list[str] = []
        vel: list[tuple[float, float]] = []
        if not self._walks:
            return ids, np.zeros((0, 2))
        st = world.state()
        row = {i: k for k, i in enumerate(st.ids)}
        for mover_id, w in self._walks.items():
            if w.done or mover_id not in row:
                continue
            p = st.positions[row[mover_id]]
            path, speed = w.spec.path, w.spec.speed
            tx, ty = path[w.target]
            # The next point is reached when the body would pass it within the horizon.
            while math.hypot(tx - p[0], ty - p[1]) <= max(speed * horizon, 0.02):
                nxt = w.target + w.step
                if not 0 <= nxt < len(path):
                    if not w.spec.loop:
                        w.done = True
                        break
                    w.step = -w.step
                    nxt = w.target + w.step
                w.target = nxt
                tx, ty = path[w.target]
            if w.done:
                world.park(mover_id)
                continue
            d = math.hypot(tx - p[0], ty - p[1])
            if not w.spec.loop and w.target == len(path) - 1:  # slow down to stop at the end
                speed = min(speed, math.sqrt(2.0 * 0.8 * world.max_accel * d))
            ids.append(mover_id)
            vel.append(((tx - p[0]) / d * speed, (ty - p[1]) / d * speed))
        return ids, np.array(vel, dtype=np.float64).reshape(-1, 2)
