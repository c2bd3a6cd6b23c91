"""The benchmarks' metrics of one finished run (``swarm bench scenarios``, ``swarm bench random``).

Arrivals, both collision kinds, the smallest surface-to-surface gap, the makespan, the mean time
to goal, the mean driven / planned path length, and deadlocks: agents whose progress along their
own planned path (the arc length of the nearest path point, its running maximum) grew by less
than :data:`DEADLOCK_PROGRESS` in some window of ``deadlock_time`` seconds before they arrived or
the run ended (computed from the trajectories).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["DEADLOCK_PROGRESS", "deadlocked_agents", "run_metrics"]

DEADLOCK_PROGRESS = 0.5
"""Path progress [m] an agent must make within the deadlock window."""
FloatArray = NDArray[np.float64]


def _progress(points: FloatArray, waypoints: FloatArray) -> FloatArray:
    """Arc length [m] of the nearest point of the polyline ``waypoints`` (K, 2) for each of
    ``points`` (T, 2) (ties to the later segment)."""
    w = np.asarray(waypoints, dtype=np.float64).reshape(-1, 2)
    if len(w) < 2:
        return np.zeros(len(points))
    a, b = w[:-1], w[1:]
    seg = b - a
    length = np.hypot(seg[:, 0], seg[:, 1])
    cum = np.concatenate([[0.0], np.cumsum(length)])[:-1]
    d = seg / np.maximum(length, 1e-12)[:, None]
    rel = points[:, None, :] - a[None, :, :]
    t = np.clip(np.einsum("tsk,sk->ts", rel, d), 0.0, length[None, :])
    foot = a[None, :, :] + t[..., None] * d[None, :, :]
    dist = np.hypot(*(points[:, None, :] - foot).transpose(2, 0, 1))
    best = np.min(dist, axis=1, keepdims=True)
    s = dist.shape[1]
    idx = s - 1 - np.argmax((dist <= best + 1e-9)[:, ::-1], axis=1)
    rows = np.arange(len(points))
    out: FloatArray = cum[idx] + t[rows, idx]
    return out


def deadlocked_agents(record: Any, window: float, progress: float = DEADLOCK_PROGRESS) -> list[str]:
    """Ids of the agents of ``record`` (a :class:`~swarm.results.report.RunRecord`) whose best path
    progress grew by less than ``progress`` [m] over some ``window`` [s] while they were in the
    world and had not arrived (agents made to fail are not counted)."""
    traj = np.asarray(record.trajectories, dtype=np.float64).reshape(-1, 6)
    outcomes = {a.id: a for a in record.agents}
    out: list[str] = []
    for k, aid in enumerate(record.agent_ids):
        a = outcomes.get(aid)
        wp = record.planned_paths.get(aid)
        if a is None or a.status == "failed" or wp is None:
            continue
        rows = traj[traj[:, 1] == k]
        if a.arrived and a.time_to_goal is not None:
            rows = rows[rows[:, 0] <= (a.spawn_time or 0.0) + a.time_to_goal - 1e-9]
        if len(rows) < 2 or rows[-1, 0] - rows[0, 0] < window:
            continue
        t = rows[:, 0]
        best = np.maximum.accumulate(_progress(rows[:, 2:4], np.asarray(wp)))
        later = np.searchsorted(t, t + window)  # first sample >= window later
        ok = later < len(t)
        if np.any(best[later[ok]] - best[ok] < progress):
            out.append(aid)
    return out


def run_metrics(record: Any, deadlock_time: float) -> dict[str, Any]:
    """The bench's metrics of one finished run (a :class:`~swarm.results.report.RunRecord`)."""
    from swarm.results.report import report_dict

    rep = report_dict(record)
    expected = [a for a in rep["agents"] if a["status"] != "failed"]
    stuck = deadlocked_agents(record, deadlock_time)
    return {
        "scenario": rep["scenario"],
        "controller": rep["controller"],
        "transport": rep["transport"],
        "seed": rep["seed"],
        "arrived": sum(1 for a in expected if a["arrived"]),
        "total": len(expected),
        "agent_agent": rep["collisions"]["agent_agent"],
        "agent_obstacle": rep["collisions"]["agent_obstacle"],
        "agent_mover": rep["collisions"].get("agent_mover", 0),
        "min_separation": rep["min_separation"],
        "makespan": rep["makespan"],
        "mean_time_to_goal": rep["mean_time_to_goal"],
        "path_ratio": rep["path_ratio"],
        "deadlocks": len(stuck),
        "deadlocked": stuck,
        "sim_time": rep["sim_time"],
        "wall_time": rep["wall_time"],
        "statuses": rep["statuses"],
        "success": bool(
            sum(1 for a in expected if a["arrived"]) == len(expected)
            and rep["collisions"]["agent_agent"] == 0
            and rep["collisions"]["agent_obstacle"] == 0
            and rep["collisions"].get("agent_mover", 0) == 0
        ),
    }
