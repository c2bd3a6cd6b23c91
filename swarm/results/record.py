"""The record of a run, before it is written: what the world filled in while it ran.

The world process fills a :class:`RunRecord` (it owns the physics and so the trajectories, contacts
and separations); the agents' pids come with their spawn requests, the statuses of agents the
launcher killed on purpose from the schedule. :mod:`swarm.results.report` turns it into
``report.json`` and :mod:`swarm.results.folder` writes the run folder.

Optional ``RunRecord.extra`` entries that the report and the plot use when present:

* ``"radii"``: ``{id: radius [m]}``, ``"starts"`` / ``"goals"``: ``{id: [x, y]}`` [m, world
  frame] (:func:`swarm.results.report.annotate_from_scenario` fills all three);
* ``"collision_points"``: ``[[x, y], ...]`` [m, world frame], where contacts began.

Every other JSON-serialisable entry of ``extra`` is copied into ``report.json`` under ``"extra"``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

__all__ = ["AgentOutcome", "AgentStatus", "RunRecord", "driven_lengths"]

AgentStatus = Literal["arrived", "timeout", "failed", "lost", "no_path", "refused", "running"]


@dataclass
class AgentOutcome:
    """One agent's outcome. Lengths [m], times [s, simulated]."""

    id: str
    pid: int | None = None
    status: AgentStatus = "running"
    time_to_goal: float | None = None  # simulated time from its spawn to its arrival
    spawn_time: float | None = None
    end_time: float | None = None  # simulated time at which its status became final
    path_length: float = 0.0  # driven
    planned_length: float | None = None  # Theta* length reported by the agent
    collisions: int = 0
    reason: str | None = None  # why it failed / was refused / was lost
    host: str | None = None  # name of the host its process ran on (None: unknown)

    @property
    def arrived(self) -> bool:
        return self.status == "arrived"


@dataclass
class RunRecord:
    """Everything a finished run produced, before it is written to disk.

    ``trajectories`` rows are ``(t, agent_index, x, y, vx, vy)`` with ``agent_index`` into
    ``agent_ids``; one row per agent per state broadcast. ``complete`` is ``False`` for the
    record of a run still going (a checkpoint) or cut short by the world's death, with the
    ``incomplete_reason``.
    """

    scenario: str
    controller: str
    transport: str
    seed: int
    mode: str
    sim_time: float = 0.0
    wall_time: float = 0.0
    agents: list[AgentOutcome] = field(default_factory=list)
    collisions_agent_agent: int = 0
    collisions_agent_obstacle: int = 0
    min_separation: float = float("inf")
    trajectories: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 6)))
    agent_ids: list[str] = field(default_factory=list)
    planned_paths: dict[str, NDArray[np.float64]] = field(default_factory=dict)
    extra: dict[str, object] = field(default_factory=dict)
    host: str | None = None  # name of the host the world ran on
    complete: bool = True
    incomplete_reason: str = ""


def driven_lengths(record: RunRecord) -> dict[str, float]:
    """Driven path length [m] of every agent in ``record.agent_ids``, summed over consecutive
    broadcasts of its trajectory (0.0 for an agent with fewer than two samples)."""
    out = {agent_id: 0.0 for agent_id in record.agent_ids}
    traj = np.asarray(record.trajectories, dtype=np.float64).reshape(-1, 6)
    if len(traj) < 2 or not record.agent_ids:
        return out
    order = np.lexsort((traj[:, 0], traj[:, 1]))  # by agent, then time
    t = traj[order]
    same = t[1:, 1] == t[:-1, 1]
    step = np.hypot(np.diff(t[:, 2]), np.diff(t[:, 3]))
    idx = t[1:, 1].astype(np.int64)
    valid = same & (idx >= 0) & (idx < len(record.agent_ids))
    sums = np.bincount(idx[valid], weights=step[valid], minlength=len(record.agent_ids))
    for i, agent_id in enumerate(record.agent_ids):
        out[agent_id] = float(sums[i])
    return out
