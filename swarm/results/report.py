"""``report.json`` and the summary table of a run (``docs/contract.md`` "The run folder").

The record itself is :class:`~swarm.results.record.RunRecord`; the folder is written by
:mod:`swarm.results.folder`.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.core.errors import InputError
from swarm.results.record import RunRecord, driven_lengths

if TYPE_CHECKING:
    from rich.console import RenderableType

    from swarm.scenario.spec import Scenario

__all__ = [
    "REPORT_FILE",
    "annotate_from_scenario",
    "load_report",
    "report_dict",
    "summary_table",
    "timeliness",
    "verdict",
]

IN_TIME = 0.95
"""Below this share of ticks answered in time a realtime run is reported as overloaded."""

REPORT_FILE = "report.json"


def _success(record: RunRecord) -> bool:
    """Every agent that was not made to fail arrived, and there was no collision of any kind."""
    everyone = all(a.arrived for a in record.agents if a.status != "failed")
    clean = (
        record.collisions_agent_agent == 0
        and record.collisions_agent_obstacle == 0
        and record.collisions_agent_mover == 0
    )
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
    """The content of ``report.json``: the keys of ``docs/contract.md`` plus extras.

    Extras: ``mode``; ``mean_time_to_goal`` [s] over arrived agents; ``path_ratio``, the mean of
    driven / planned length over arrived agents with a planned length; per agent ``spawn_time``,
    ``path_ratio`` and ``reason``; ``reasons`` ``{id: reason}`` of agents that did not arrive;
    ``statuses`` (count per status); ``extra`` (the record's JSON-serialisable extras);
    ``complete`` (``False`` for a checkpoint of a run still going or cut short, with
    ``incomplete_reason``); per agent ``end_time`` [s], when its status became final.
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
                "end_time": _finite(a.end_time),
                "path_ratio": ratio,
                "reason": a.reason,
                "replans": int(a.replans),
                "planning_s": float(a.planning_s),
                "host": a.host,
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
            "agent_mover": int(record.collisions_agent_mover),
        },
        "min_separation": _finite(record.min_separation),
        "makespan": max(finishes) if finishes else None,
        "agents": agents,
        "mode": record.mode,
        "mean_time_to_goal": float(np.mean(times)) if times else None,
        "path_ratio": float(np.mean(ratios)) if ratios else None,
        "statuses": statuses,
        "reasons": {a.id: a.reason for a in record.agents if not a.arrived and a.reason},
        "host": record.host,
        "extra": extra,
        "complete": bool(record.complete),
        **({"incomplete_reason": record.incomplete_reason} if not record.complete else {}),
    }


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


def verdict(report: Mapping[str, Any]) -> str:
    """Why a run (a loaded ``report.json``) is or is not a success, in words: ``"success"`` or
    e.g. ``"no success: 5 contacts (3 agent-agent, 2 agent-obstacle); 1 of 3 agents did not
    arrive (a3 no_path)"``."""
    if report.get("success"):
        return "success"
    why = []
    coll = report.get("collisions") or {}
    counts = [(int(coll.get(key, 0) or 0), key.replace("_", "-"))
              for key in ("agent_agent", "agent_obstacle", "agent_mover")]  # fmt: skip
    total = sum(n for n, _ in counts)
    if total:
        kinds = ", ".join(f"{n} {k}" for n, k in counts if n)
        why.append(f"{total} contact{'s' if total > 1 else ''} ({kinds})")
    agents = report.get("agents") or []
    short = [a for a in agents if a.get("status") not in ("arrived", "failed")]
    if short:
        who = ", ".join(f"{a.get('id')} {a.get('status')}" for a in short[:5])
        more = f", {len(short) - 5} more" if len(short) > 5 else ""
        n = len([a for a in agents if a.get("status") != "failed"])
        why.append(f"{len(short)} of {n} agents did not arrive ({who}{more})")
    if report.get("complete") is False:
        why.append(f"incomplete: {report.get('incomplete_reason') or 'the run did not end'}")
    return "no success: " + ("; ".join(why) if why else "see report.json")


def timeliness(report: Mapping[str, Any]) -> tuple[str, bool] | None:
    """How a realtime run kept time, in words, and whether the machine was overloaded (fewer
    than :data:`IN_TIME` of the ticks answered in time, or the world late on more than one tick
    in twenty); ``None`` for lockstep or without the world's counts."""
    extra = report.get("extra") or {}
    answered = (extra.get("ticks_answered") or {}).get("fraction")
    ticks, late = extra.get("world_ticks"), extra.get("world_late_ticks")
    if report.get("mode") != "realtime" or answered is None or not ticks:
        return None
    p99 = (extra.get("latency_ms") or {}).get("p99")
    text = (f"realtime: {answered:.0%} of the ticks answered in time"
            + (f" (p99 {p99:.0f} ms)" if p99 is not None else "")
            + f"; the world late on {late or 0} of its {ticks} ticks")  # fmt: skip
    flaps = int(extra.get("link_flaps") or 0)
    if flaps:
        text += f"; {flaps} tokens went and came back (starved links, not lost)"
    overloaded = answered < IN_TIME or (late or 0) > ticks / 20
    if overloaded:
        text += (" -- overloaded: host the agents in fewer processes (--agents-per-process K), "
                 "lower the [world] rate or use more cores (docs/runtime.md)")  # fmt: skip
    return text, overloaded


def summary_table(record: RunRecord | Mapping[str, Any]) -> RenderableType:
    """The summary of a run (a :class:`RunRecord` or a loaded ``report.json``) for a terminal:
    one row per agent (units in the headers), the totals in the caption, then the verdict
    (:func:`verdict`) and the reasons of the agents that did not arrive, one line each."""
    from rich.console import Group
    from rich.markup import escape
    from rich.table import Table
    from rich.text import Text

    rep = report_dict(record) if isinstance(record, RunRecord) else record
    ok = bool(rep.get("success"))
    title = escape(
        f"{rep.get('scenario')} · {rep.get('controller')} · arrived "
        f"{rep.get('arrived')}/{rep.get('total')} · {'success' if ok else 'no success'}"
    )
    coll = rep.get("collisions") or {}
    caption = (
        f"contacts agent-agent {coll.get('agent_agent', 0)}, "
        f"agent-obstacle {coll.get('agent_obstacle', 0)}"
        + (f", agent-mover {coll['agent_mover']}" if coll.get("agent_mover") else "")
        + " · "
        f"min separation {_fmt(rep.get('min_separation'), ' m', 3)} · "
        f"makespan {_fmt(rep.get('makespan'), ' s', 1)} · "
        f"simulated {_fmt(rep.get('sim_time'), ' s', 1)}, "
        f"wall {_fmt(rep.get('wall_time'), ' s', 1)}"
    )
    table = Table(title=title, caption=caption)
    for name, justify in (
        ("agent", "left"),
        ("status", "left"),
        ("time to goal [s]", "right"),
        ("driven [m]", "right"),
        ("planned [m]", "right"),
        ("contacts", "right"),
    ):
        table.add_column(escape(name), justify=justify)  # type: ignore[arg-type]
    below = Text(verdict(rep) + "\n", style="green" if ok else "red")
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
        )
        if a.get("reason") and status != "arrived":
            below.append(f"{a.get('id')} ({status}): ", style=style)
            below.append(f"{a.get('reason')}\n")
    kept = timeliness(rep)
    if kept is not None:
        below.append(kept[0] + "\n", style="yellow" if kept[1] else "")
    below.rstrip()
    return Group(table, below)
