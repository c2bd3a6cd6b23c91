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
    until: float = 0.0  # [s, simulated] hold the last command up to then (0: no bound)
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
