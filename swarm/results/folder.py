"""The run folder (``docs/contract.md`` "The run folder"): writing it, and reading it back.

``DIR/report.json`` (:func:`swarm.results.report.report_dict`), ``DIR/trajectories.csv``
(``t,id,x,y,vx,vy``), ``DIR/trajectories.png`` (:mod:`swarm.results.plotting`),
``DIR/replay.html`` (:mod:`swarm.results.replay`), ``DIR/run.mcap`` (:mod:`swarm.results.scene`;
streamed by a world process, :mod:`swarm.results.stream`), and with ``video``
``DIR/trajectories.gif`` (+ ``.mp4`` when imageio-ffmpeg is installed,
:mod:`swarm.results.animation`).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from swarm.results.record import AgentOutcome, RunRecord
from swarm.results.report import REPORT_FILE, load_report, report_dict

if TYPE_CHECKING:
    from swarm.core.grid import OccupancyGrid

__all__ = [
    "CSV_HEADER",
    "REPLAY_HTML",
    "RUN_MCAP",
    "TRAJECTORIES_CSV",
    "TRAJECTORIES_PNG",
    "csv_row",
    "dump_json",
    "load_record",
    "write_run_folder",
    "write_trajectories_csv",
]

TRAJECTORIES_CSV = "trajectories.csv"
TRAJECTORIES_PNG = "trajectories.png"
CSV_HEADER = "t,id,x,y,vx,vy"
RUN_MCAP = "run.mcap"
REPLAY_HTML = "replay.html"


def csv_row(t: float, agent_id: str, x: float, y: float, vx: float, vy: float) -> str:
    """One line of ``trajectories.csv`` (no newline): [s, -, m, m, m/s, m/s]."""
    return f"{t:.6g},{agent_id},{x:.6f},{y:.6f},{vx:.6f},{vy:.6f}"


def write_trajectories_csv(path: Path, record: RunRecord) -> Path:
    """Write ``t,id,x,y,vx,vy`` [s, -, m, m, m/s, m/s], one row per agent per broadcast, in
    time order. Returns ``path``."""
    traj = np.asarray(record.trajectories, dtype=np.float64).reshape(-1, 6)
    order = np.lexsort((traj[:, 1], traj[:, 0]))  # by time, then agent
    ids = record.agent_ids
    lines = [CSV_HEADER]
    for row in traj[order]:
        k = int(row[1])
        agent_id = ids[k] if 0 <= k < len(ids) else str(k)
        lines.append(csv_row(row[0], agent_id, row[2], row[3], row[4], row[5]))
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def write_run_folder(
    out: Path,
    record: RunRecord,
    grid: OccupancyGrid | None,
    *,
    plot: bool = True,
    replay: bool = True,
    video: bool = False,
    csv: bool = True,
    mcap: bool = True,
) -> Path:
    """Write the run folder of ``record`` on the map ``grid`` (``None``: without a map):
    ``report.json``; ``trajectories.csv`` and ``run.mcap`` unless ``csv`` / ``mcap`` is false
    (a streamed run wrote them already); ``trajectories.png`` when ``plot``; ``replay.html``
    when ``replay``; the animation when ``video``.

    Creates ``out`` if needed and returns it.
    """
    from swarm.results.stream import write_json

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / REPORT_FILE, report_dict(record))
    if csv:
        write_trajectories_csv(out / TRAJECTORIES_CSV, record)
    if mcap:
        from swarm.results.stream import write_mcap

        write_mcap(out / RUN_MCAP, record, grid)
    if plot:
        from swarm.results.plotting import save_run_plot

        save_run_plot(out / TRAJECTORIES_PNG, grid, record)
    if replay:
        from swarm.results.replay import write_replay

        write_replay(out / REPLAY_HTML, record, grid)
    if video:
        from swarm.results.animation import write_animation

        write_animation(out, record, grid)
    return out


def load_record(out: Path) -> RunRecord:
    """Rebuild a :class:`RunRecord` from a run folder (for plots after a process run)."""
    rep = load_report(out)
    agents = [
        AgentOutcome(
            id=a["id"], pid=a.get("pid"), status=a["status"], time_to_goal=a.get("time_to_goal"),
            spawn_time=a.get("spawn_time"), end_time=a.get("end_time"),
            path_length=a.get("path_length") or 0.0,
            planned_length=a.get("planned_length"), collisions=a.get("collisions", 0),
            reason=a.get("reason"), host=a.get("host"),
        )
        for a in rep["agents"]
    ]  # fmt: skip
    ids: list[str] = []
    rows: list[list[float]] = []
    csv = (Path(out) / TRAJECTORIES_CSV).read_text().splitlines()[1:]
    index: dict[str, int] = {}
    for line in csv:
        t, agent_id, x, y, vx, vy = line.split(",")
        if agent_id not in index:
            index[agent_id] = len(ids)
            ids.append(agent_id)
        rows.append([float(t), index[agent_id], float(x), float(y), float(vx), float(vy)])
    extra = dict(rep.get("extra") or {})
    paths = {k: np.asarray(v, dtype=np.float64) for k, v in
             dict(extra.get("planned_paths") or {}).items()}  # fmt: skip
    col = rep.get("collisions") or {}
    return RunRecord(
        scenario=rep["scenario"], controller=rep["controller"], transport=rep["transport"],
        seed=rep["seed"], mode=rep.get("mode", ""), sim_time=rep["sim_time"],
        wall_time=rep["wall_time"], agents=agents,
        collisions_agent_agent=col.get("agent_agent", 0),
        collisions_agent_obstacle=col.get("agent_obstacle", 0),
        min_separation=rep["min_separation"] if rep["min_separation"] is not None else np.inf,
        trajectories=np.array(rows) if rows else np.zeros((0, 6)), agent_ids=ids,
        planned_paths=paths, extra=extra, host=rep.get("host"),
        complete=bool(rep.get("complete", True)),
        incomplete_reason=str(rep.get("incomplete_reason") or ""),
    )  # fmt: skip


def dump_json(path: Path, data: object) -> None:
    """Write ``data`` as indented JSON."""
    path.write_text(json.dumps(data, indent=2) + "\n")
