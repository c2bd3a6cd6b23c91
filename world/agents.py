"""The world's entry for one agent (:class:`WorldAgent`), kept by
:class:`world.process.WorldProcess` and read by :mod:`world.record`."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.results.record import AgentStatus
from swarm.wire import messages as m

__all__ = ["WorldAgent"]


@dataclass
class WorldAgent:
    """What the world knows of one agent: its request, status, last answer and outcome."""

    id: str
    request: m.SpawnRequest
    spawn_tick: int
    spawn_time: float
    status: AgentStatus = "running"
    answered: int = -1  # last tick answered
    velocity: tuple[float, float] = (0.0, 0.0)
    last_wall: float = math.nan  # wall time of the last command
    hold: float = 0.0  # [s, simulated] apply the last command this long (0: no bound)
    applied_from: float | None = None  # [s, simulated] when the last command was first applied
    token_seen: bool = False
    arrival_time: float | None = None
    end_time: float | None = None  # when its status became final [s, simulated]
    reason: str | None = None
    planned: NDArray[np.float64] | None = None
    planned_length: float | None = None
    collisions: int = 0
    replans: int = 0
    planning_s: float = 0.0
    waiting: bool = False  # running without a path, waiting for a map change

    def holds(self, time: float) -> bool:
        """Whether its last command may still be applied at ``time`` [s, simulated]: for its
        ``hold`` from when it was first applied (the hold its safety filter assumed)."""
        if self.hold <= 0.0 or self.applied_from is None:
            return True
        return time - self.applied_from < self.hold - 1e-6
