"""The outcome of a run and the run folder (CONTRACT.md "The run folder").

The world process fills a :class:`RunRecord` while it runs (it owns the physics and so the
trajectories, contacts and separations); the launcher adds what only it knows (agent pids, the
statuses of agents it killed on purpose) and calls :func:`write_run_folder`.

Optional ``RunRecord.extra`` entries that the report and the plot use when present:

* ``"radii"``: ``{id: radius [m]}``, ``"starts"`` / ``"goals"``: ``{id: [x, y]}`` [m, world
  frame] (:func:`annotate_from_scenario` fills all three from the scenario);
* ``"collision_points"``: ``[[x, y], ...]`` [m, world frame], where contacts began.

Every other JSON-serialisable entry of ``extra`` is copied into ``report.json`` under ``"extra"``.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

import numpy as np
from numpy.typing import NDArray

from swarm.core.errors import InputError

if TYPE_CHECKING:
    from rich.table import Table

    from swarm.core.grid import OccupancyGrid
    from swarm.scenario.loader import Scenario

__all__ = [
    "CSV_HEADER",
    "REPORT_FILE",
    "TRAJECTORIES_CSV",
    "TRAJECTORIES_PNG",
    "AgentOutcome",
    "AgentStatus",
    "RunRecord",
    "annotate_from_scenario",
    "driven_lengths",
    "load_report",
    "report_dict",
    "summary_table",
    "write_run_folder",
    "write_trajectories_csv",
]

AgentStatus = Literal["arrived", "timeout", "failed", "lost", "no_path", "refused", "running"]

REPORT_FILE = "report.json"
TRAJECTORIES_CSV = "trajectories.csv"
TRAJECTORIES_PNG = "trajectories.png"
CSV_HEADER = "t,id,x,y,vx,vy"


@dataclass
class AgentOutcome:
    """One agent's outcome. Lengths [m], times [s, simulated]."""

    id: str
    pid: int | None = None
    status: AgentStatus = "running"
    time_to_goal: float | None = None  # simulated time from its spawn to its arrival
    spawn_time: float | None = None
    path_length: float = 0.0  # driven
    planned_length: float | None = None  # Theta* length reported by the agent
    collisions: int = 0
    reason: str | None = None  # why it failed / was refused / was lost

    @property
    def arrived(self) -> bool:
        return self.status == "arrived"


@dataclass
class RunRecord:
    """Everything a finished run produced, before it is written to disk.

    ``trajectories`` rows are ``(t, agent_index, x, y, vx, vy)`` with ``agent_index`` into
    ``agent_ids``; one row per agent per state broadcast.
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


# ------------------------------------------------------------------------------ computations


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


def _success(record: RunRecord) -> bool:
    """Every agent that was not made to fail arrived, and there was no collision of any kind."""
    everyone = all(a.arrived for a in record.agents if a.status != "failed")
    clean = record.collisions_agent_agent == 0 and record.collisions_agent_obstacle == 0
    return everyone and clean


def _finite(x: float | None) -> float | None:
    if x is None or not math.isfinite(x):
        return None
    return float(x)


def _jsonable(value: object) -> object:
    """``value`` with numpy types turned into plain Python and non-finite floats into None;
    raises TypeError for what JSON cannot hold."""
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, np.generic):
        return _jsonable(value.item())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, Mapping):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    raise TypeError(f"not JSON-serialisable: {type(value).__name__}")


def report_dict(record: RunRecord) -> dict[str, Any]:
    """The content of ``report.json``: the CONTRACT keys plus extras.

    Extras: ``mode``; ``mean_time_to_goal`` [s] over arrived agents; ``path_ratio``, the mean of
    driven / planned length over arrived agents with a planned length; per agent ``spawn_time``,
    ``path_ratio`` and ``reason``; ``reasons`` ``{id: reason}`` of agents that did not arrive;
    ``statuses`` (count per status); ``extra`` (the record's JSON-serialisable extras).
    Non-finite numbers are written as ``null``: ``min_separation`` is ``null`` when fewer than two
    agents were ever in the world, ``makespan`` when no agent arrived.
    """
    driven = driven_lengths(record)
    agents: list[dict[str, Any]] = []
    ratios: list[float] = []
    times: list[float] = []
    finishes: list[float] = []
    statuses: dict[str, int] = {}
    for a in record.agents:
        length = a.path_length if a.path_length > 0 else driven.get(a.id, 0.0)
        ratio: float | None = None
        if a.arrived and a.planned_length and a.planned_length > 0:
            ratio = length / a.planned_length
            ratios.append(ratio)
        ttg = _finite(a.time_to_goal) if a.arrived else None
        if ttg is not None:
            times.append(ttg)
            finishes.append((a.spawn_time or 0.0) + ttg)
        statuses[a.status] = statuses.get(a.status, 0) + 1
        agents.append(
            {
                "id": a.id,
                "pid": a.pid,
                "arrived": a.arrived,
                "time_to_goal": ttg,
                "path_length": float(length),
                "planned_length": _finite(a.planned_length),
                "collisions": int(a.collisions),
                "status": a.status,
                "spawn_time": _finite(a.spawn_time),
                "path_ratio": ratio,
                "reason": a.reason,
            }
        )
    extra: dict[str, object] = {}
    for key, value in record.extra.items():
        try:
            extra[str(key)] = _jsonable(value)
        except TypeError:
            continue
    return {
        "scenario": record.scenario,
        "controller": record.controller,
        "transport": record.transport,
        "seed": int(record.seed),
        "sim_time": float(record.sim_time),
        "wall_time": float(record.wall_time),
        "success": _success(record),
        "arrived": sum(1 for a in record.agents if a.arrived),
        "total": len(record.agents),
        "collisions": {
            "agent_agent": int(record.collisions_agent_agent),
            "agent_obstacle": int(record.collisions_agent_obstacle),
        },
        "min_separation": _finite(record.min_separation),
        "makespan": max(finishes) if finishes else None,
        "agents": agents,
        "mode": record.mode,
        "mean_time_to_goal": float(np.mean(times)) if times else None,
        "path_ratio": float(np.mean(ratios)) if ratios else None,
        "statuses": statuses,
        "reasons": {a.id: a.reason for a in record.agents if not a.arrived and a.reason},
        "extra": extra,
    }


# ---------------------------------------------------------------------------------- writing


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
        lines.append(f"{row[0]:.6g},{agent_id},{row[2]:.6f},{row[3]:.6f},{row[4]:.6f},{row[5]:.6f}")
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def write_run_folder(
    out: Path, record: RunRecord, grid: OccupancyGrid | None, *, plot: bool = True
) -> Path:
    """Write the run folder: ``report.json``, ``trajectories.csv`` and (when ``plot``)
    ``trajectories.png`` of the map ``grid`` (``None``: trajectories without a map).

    Creates ``out`` if needed and returns it.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    report = report_dict(record)
    (out / REPORT_FILE).write_text(
        json.dumps(report, indent=2, allow_nan=False) + "\n", encoding="utf-8"
    )
    write_trajectories_csv(out / TRAJECTORIES_CSV, record)
    if plot:
        from swarm.results.plotting import save_run_plot

        save_run_plot(out / TRAJECTORIES_PNG, grid, record)
    return out


def load_report(run_dir: str | Path) -> dict[str, Any]:
    """Read ``report.json`` of a run folder (or the file itself). Raises :class:`InputError`
    naming the file when it is missing or not a JSON object."""
    path = Path(run_dir)
    if path.is_dir():
        path = path / REPORT_FILE
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise InputError(
            "no report.json", file=str(path), fix="point at a run folder written by swarm run"
        ) from None
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise InputError(f"cannot read the report: {exc}", file=str(path)) from None
    if not isinstance(data, dict):
        raise InputError("the report is not a JSON object", file=str(path))
    return data


def annotate_from_scenario(record: RunRecord, scenario: Scenario) -> RunRecord:
    """Put every agent's radius, start and goal of ``scenario`` into ``record.extra``
    (``"radii"``, ``"starts"``, ``"goals"``) for the plot; existing entries win. Returns
    ``record``."""
    radii = {a.id: a.radius for a in scenario.agents}
    starts = {a.id: list(a.start) for a in scenario.agents}
    goals = {a.id: list(a.goal) for a in scenario.agents}
    for key, value in (("radii", radii), ("starts", starts), ("goals", goals)):
        old = record.extra.get(key)
        merged: dict[str, object] = dict(value)
        if isinstance(old, Mapping):
            merged.update({str(k): v for k, v in old.items()})
        record.extra[key] = merged
    return record


# --------------------------------------------------------------------------------- the table


def _fmt(x: object, unit: str = "", digits: int = 2) -> str:
    if x is None:
        return "-"
    if isinstance(x, float):
        return f"{x:.{digits}f}{unit}"
    return f"{x}{unit}"


def summary_table(record: RunRecord | Mapping[str, Any]) -> Table:
    """A rich table of a run (a :class:`RunRecord` or a loaded ``report.json``): one row per
    agent, and the run's totals in the title and caption."""
    from rich.table import Table

    rep = report_dict(record) if isinstance(record, RunRecord) else record
    ok = bool(rep.get("success"))
    title = (
        f"{rep.get('scenario')} · {rep.get('controller')} · "
        f"{'[green]success[/green]' if ok else '[red]no success[/red]'} · "
        f"arrived {rep.get('arrived')}/{rep.get('total')}"
    )
    coll = rep.get("collisions") or {}
    caption = (
        f"collisions agent-agent {coll.get('agent_agent', 0)}, "
        f"agent-obstacle {coll.get('agent_obstacle', 0)} · "
        f"min separation {_fmt(rep.get('min_separation'), ' m', 3)} · "
        f"makespan {_fmt(rep.get('makespan'), ' s', 1)} · "
        f"sim {_fmt(rep.get('sim_time'), ' s', 1)}, wall {_fmt(rep.get('wall_time'), ' s', 1)}"
    )
    table = Table(title=title, caption=caption)
    for name, justify in (
        ("agent", "left"),
        ("status", "left"),
        ("time to goal [s]", "right"),
        ("driven [m]", "right"),
        ("planned [m]", "right"),
        ("collisions", "right"),
        ("reason", "left"),
    ):
        table.add_column(name, justify=justify)  # type: ignore[arg-type]
    for a in rep.get("agents", []):
        status = str(a.get("status"))
        style = "green" if status == "arrived" else ("yellow" if status == "failed" else "red")
        table.add_row(
            str(a.get("id")),
            f"[{style}]{status}[/{style}]",
            _fmt(a.get("time_to_goal"), digits=1),
            _fmt(a.get("path_length")),
            _fmt(a.get("planned_length")),
            str(a.get("collisions", 0)),
            str(a.get("reason") or ""),
        )
    return table
