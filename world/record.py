"""The world's record of a run: outcomes, trajectories, contacts, as a
:class:`~swarm.results.record.RunRecord` (the report and the run folder are made from it)."""

from __future__ import annotations

import socket
import time
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.control.registry import DEFAULT_CONTROLLER
from swarm.results.record import AgentOutcome, RunRecord

if TYPE_CHECKING:
    from world.process import WorldProcess

__all__ = ["build_record"]


def build_record(p: WorldProcess, *, trajectories: bool = True) -> RunRecord:
    """The record of ``p``'s run so far; without ``trajectories`` (a checkpoint: cheap at any
    length of run) its trajectory rows and driven lengths are left empty."""
    cfg = p.config
    end = p._ended_wall if p._ended_wall is not None else time.monotonic()
    ids = sorted(p._index, key=p._index.__getitem__)
    rows = np.array(p._rows) if p._rows and trajectories else np.zeros((0, 6))
    outcomes = []
    for a in p.agents.values():
        o = AgentOutcome(
            id=a.id,
            pid=a.request.pid,
            status=a.status,
            spawn_time=a.spawn_time,
            end_time=a.end_time,
            planned_length=a.planned_length,
            collisions=p.world.agent_collisions(a.id) if a.id in p.world else 0,
            reason=a.reason,
            host=a.request.host or None,
        )
        if a.arrival_time is not None:
            o.time_to_goal = a.arrival_time - a.spawn_time
        outcomes.append(o)
    for spec in cfg.schedule:  # scheduled but never spawned (run ended first)
        if spec.id not in p.agents:
            outcomes.append(
                AgentOutcome(id=spec.id, status="lost", reason="never spawned before the end")
            )
    if len(rows):
        for o in outcomes:
            if o.id in p._index:
                r = rows[rows[:, 1] == p._index[o.id]]
                o.path_length = float(np.sum(np.hypot(*np.diff(r[:, 2:4], axis=0).T)))
    col = p.world.collisions
    # a served world (swarm world --map) names none: each agent runs its own or the default
    chosen = {a.id: a.request.controller or cfg.controller or DEFAULT_CONTROLLER
              for a in p.agents.values()}  # fmt: skip
    names = sorted(set(chosen.values()))
    extra: dict[str, Any] = {
        "controllers": chosen,
        "world": cfg.name,
        "end_reason": p.end_reason,
        "dropped_messages": dict(p.drops.counts),
        "radii": {a.id: a.request.radius for a in p.agents.values()},
        "starts": {a.id: list(a.request.start) for a in p.agents.values()},
        "goals": {a.id: list(a.request.goal) for a in p.agents.values()},
        "planned_paths": {
            a.id: a.planned.tolist() for a in p.agents.values() if a.planned is not None
        },
        "collision_points": [[x, y] for _, _, x, y in p.world.contact_points],
        "contacts": [
            {"kind": kind, "t": t, "x": x, "y": y} for kind, t, x, y in p.world.contact_points
        ],
    }
    if p.latencies:
        lat = np.array(p.latencies) * 1e3
        extra["latency_ms"] = {
            "median": float(np.median(lat)),
            "p99": float(np.percentile(lat, 99)),
            "count": len(lat),
        }
    return RunRecord(
        scenario=cfg.scenario,
        controller=cfg.controller or ", ".join(names) or DEFAULT_CONTROLLER,
        transport=cfg.transport,
        seed=cfg.seed,
        mode=cfg.mode,
        sim_time=p.time,
        wall_time=end - p._started_wall,
        agents=outcomes,
        collisions_agent_agent=int(col["agent_agent"]),
        collisions_agent_obstacle=int(col["agent_obstacle"]),
        min_separation=p.world.min_separation,
        trajectories=rows,
        agent_ids=ids,
        planned_paths={a.id: a.planned for a in p.agents.values() if a.planned is not None},
        extra=extra,
        host=socket.gethostname(),
    )
