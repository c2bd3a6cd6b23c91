"""``replay.html``: the animated replay of a run, one self-contained file in the run folder.

The page (``web/replay.html`` with ``web/view.js`` and ``web/replay.js`` inlined) draws on a canvas
the map, every agent's planned path and goal, the bodies as discs coloured by status (running,
arrived, failed, lost, ...), their trails, red marks where contacts began, and the simulated time;
play/pause, speed, trail length and a time slider; it starts playing when opened. Nothing is
fetched: it opens from disk.

Size: the trajectories are resampled to frames every ``dt`` [s] (at least the broadcast period,
at least :data:`MIN_FRAME_DT`, and coarser when agents x frames would exceed
:data:`MAX_SAMPLES`), positions quantised to 1 cm and delta-coded. The page interpolates
between frames, so playback stays smooth.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from swarm.core.grid import OccupancyGrid
from swarm.results.record import RunRecord
from swarm.results.style import STATUS_COLOURS
from swarm.results.webpage import map_info, render_page

__all__ = ["MAX_SAMPLES", "MIN_FRAME_DT", "replay_data", "write_replay"]

MIN_FRAME_DT = 0.1
"""[s] the finest frame interval of a replay (10 frames per simulated second)."""
MAX_SAMPLES = 600_000
"""Agents x frames above which the frame interval grows (about 3-4 MB of page)."""
_SCALE = 100  # positions in 1/_SCALE m


def _points(extra: Mapping[str, object], key: str) -> dict[str, list[float]]:
    raw = extra.get(key)
    out: dict[str, list[float]] = {}
    if isinstance(raw, Mapping):
        for k, v in raw.items():
            a = np.asarray(v, dtype=np.float64).reshape(-1)
            if a.shape == (2,) and np.all(np.isfinite(a)):
                out[str(k)] = [round(float(a[0]), 3), round(float(a[1]), 3)]
    return out


def _summary(record: RunRecord) -> str:
    arrived = sum(1 for a in record.agents if a.arrived)
    col = record.collisions_agent_agent + record.collisions_agent_obstacle
    text = (
        f"{record.controller} · arrived {arrived}/{len(record.agents)} · "
        f"{col} collision{'s' if col != 1 else ''} · {record.sim_time:.1f} s simulated"
    )
    if not record.complete:
        text += f" · INCOMPLETE: {record.incomplete_reason}"
    return text


def replay_data(
    record: RunRecord,
    grid: OccupancyGrid | None,
    *,
    max_samples: int = MAX_SAMPLES,
    min_dt: float = MIN_FRAME_DT,
) -> dict[str, object]:
    """The data the replay page plays (inlined in ``replay.html`` as JSON)."""
    traj = np.asarray(record.trajectories, dtype=np.float64).reshape(-1, 6)
    ids = list(record.agent_ids)
    n = max(1, len(ids))
    t_first = float(traj[:, 0].min()) if len(traj) else 0.0
    t_last = float(traj[:, 0].max()) if len(traj) else 0.0
    span = max(0.0, t_last - t_first)
    times = np.unique(traj[:, 0]) if len(traj) else np.zeros(0)
    period = float(np.median(np.diff(times))) if len(times) > 1 else min_dt
    dt = max(min_dt, period, span * n / max(1, max_samples))
    frames = math.floor(span / dt + 1e-9) + 1 if len(traj) else 1
    frame_t = t_first + dt * np.arange(frames)
    extra = record.extra
    radii_raw = extra.get("radii")
    radii = dict(radii_raw) if isinstance(radii_raw, Mapping) else {}
    goals = _points(extra, "goals")
    outcomes = {o.id: o for o in record.agents}
    agents: list[dict[str, object]] = []
    by_agent = traj[np.lexsort((traj[:, 0], traj[:, 1]))]  # by agent, then time
    cuts = np.searchsorted(by_agent[:, 1], np.arange(len(ids) + 1) - 0.5)
    index = {agent_id: k for k, agent_id in enumerate(ids)}
    for agent_id in ids + [o.id for o in record.agents if o.id not in index]:
        k_agent = index.get(agent_id)
        rows = by_agent[cuts[k_agent] : cuts[k_agent + 1]] if k_agent is not None else traj[:0]
        entry: dict[str, object] = {
            "id": agent_id,
            "r": float(radii.get(agent_id, 0.3)),
            "first": 0,
            "x": [],
            "y": [],
        }
        if len(rows):
            first = math.ceil((rows[0, 0] - t_first) / dt - 1e-9)
            ft = frame_t[first:]
            ft = ft[ft <= rows[-1, 0] + 1e-9]
            k = np.clip(np.searchsorted(rows[:, 0], ft + 1e-9, side="right") - 1, 0, len(rows) - 1)
            q = np.round(rows[k, 2:4] * _SCALE).astype(np.int64)
            d = np.diff(q, axis=0, prepend=np.zeros((1, 2), dtype=np.int64))
            entry.update(first=first, x=d[:, 0].tolist(), y=d[:, 1].tolist())
        o = outcomes.get(agent_id)
        status: list[list[object]] = [[round(o.spawn_time or 0.0, 3) if o else 0.0, "running"]]
        if o is not None and o.status != "running" and o.end_time is not None:
            status.append([round(o.end_time, 3), o.status])
        elif o is not None and o.status != "running":  # no end time known: from the end
            status.append([round(t_last, 3), o.status])
        entry["status"] = status
        path = record.planned_paths.get(agent_id)
        entry["path"] = (
            np.round(np.asarray(path, dtype=np.float64), 3).tolist() if path is not None else None
        )
        entry["goal"] = goals.get(agent_id)
        agents.append(entry)
    contacts_raw = extra.get("contacts")
    contacts = []
    if isinstance(contacts_raw, list):
        for c in contacts_raw:
            if isinstance(c, Mapping):
                contacts.append([round(float(c["t"]), 3), round(float(c["x"]), 3),
                                 round(float(c["y"]), 3), str(c.get("kind", ""))])  # fmt: skip
    if grid is not None:
        x0, x1, y0, y1 = grid.extent
        bounds = [x0, y0, x1, y1]
    elif len(traj):
        lo = traj[:, 2:4].min(axis=0) - 1.0
        hi = traj[:, 2:4].max(axis=0) + 1.0
        bounds = [float(lo[0]), float(lo[1]), float(hi[0]), float(hi[1])]
    else:
        bounds = [0.0, 0.0, 10.0, 10.0]
    return {
        "title": f"{record.scenario} · replay",
        "summary": _summary(record),
        "colours": STATUS_COLOURS,
        "bounds": bounds,
        "map": map_info(grid) if grid is not None else None,
        "t0": t_first,
        "dt": dt,
        "frames": frames,
        "scale": _SCALE,
        "agents": agents,
        "contacts": contacts,
        "autoplay": True,
        "speed": 1,
    }


def write_replay(path: Path, record: RunRecord, grid: OccupancyGrid | None) -> Path:
    """Write ``replay.html`` of ``record`` on ``grid`` to ``path``; returns ``path``."""
    data = replay_data(record, grid)
    html = render_page("replay.html", str(data["title"]), ["view.js", "replay.js"], data)
    Path(path).write_text(html, encoding="utf-8")
    return Path(path)
