"""The run folder written as the run goes, so that a world killed mid-run loses at most a second.

:class:`RunStream` is what the world process writes into its run folder while it runs
(``swarm world --out DIR``, and so every ``swarm run``):

* ``trajectories.csv``: the header at the start, then the rows of every state broadcast appended
  and flushed to the operating system at once (a SIGKILL loses nothing the world broadcast);
* ``run.mcap``: the Foxglove scene of :mod:`swarm.results.scene` (map, paths, contacts, events,
  and the bodies at most every :data:`SCENE_DT` simulated seconds: 10 per simulated second, which
  keeps the cost per broadcast down with many agents), its chunk finished and flushed every
  ``flush_every`` [s, wall] (1 s);
* ``report.json``: a checkpoint of the record every ``flush_every`` (``"complete": false``,
  written to a temporary file and renamed, so a reader never sees half a file).

:meth:`RunStream.finish` closes the MCAP file (its index and summary) and writes the rest of the
folder from the final record (:func:`swarm.results.folder.write_run_folder`). A folder whose world
died is completed by :func:`swarm.results.recover.complete_run_folder`.

:func:`write_mcap` writes ``run.mcap`` after the fact from a finished
:class:`~swarm.results.record.RunRecord` (in-process runs, the benchmarks' folders).
"""

from __future__ import annotations

import json
import math
import os
import time
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

from swarm.results.folder import CSV_HEADER, RUN_MCAP, TRAJECTORIES_CSV, csv_row
from swarm.results.record import RunRecord
from swarm.results.report import REPORT_FILE, report_dict

if TYPE_CHECKING:
    from swarm.core.grid import OccupancyGrid
    from swarm.wire.messages import Event, State

__all__ = ["SCENE_DT", "RunStream", "open_mcap_writer", "write_json", "write_mcap"]

SCENE_DT = 0.1
"""[s, simulated] between two ``/world/bodies`` messages of ``run.mcap`` (at least)."""


def write_json(path: Path, data: object) -> None:
    """Write ``data`` as indented JSON atomically (temporary file, then rename)."""
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(json.dumps(data, indent=2, allow_nan=False) + "\n", encoding="utf-8")
    os.replace(tmp, path)


def open_mcap_writer(path: Path) -> tuple[Any, Any]:
    """A foxglove-sdk MCAP writer at ``path`` (overwritten) on a new context: ``(writer,
    context)``; zstd chunks of 1 MiB."""
    import foxglove
    from foxglove.mcap import MCAPCompression, MCAPWriteOptions

    context = foxglove.Context()
    options = MCAPWriteOptions(compression=MCAPCompression.Zstd, profile="", chunk_size=1 << 20)
    writer = foxglove.open_mcap(
        str(path), allow_overwrite=True, context=context, writer_options=options
    )
    return writer, context


def _run_metadata(record_or_meta: Mapping[str, object]) -> dict[str, str]:
    return {str(k): str(v) for k, v in record_or_meta.items()}


class RunStream:
    """The streamed run folder ``out`` of one world (see the module docstring).

    Args:
        out: the run folder (created).
        grid: the world's map (logged once to ``run.mcap``).
        meta: strings for the MCAP ``run`` metadata (scenario, controller, world, seed, ...).
        flush_every: [s, wall] between MCAP flushes and report checkpoints.
        clock: wall clock [s] (monotonic), injectable for tests.
    """

    def __init__(
        self,
        out: Path,
        grid: OccupancyGrid,
        *,
        meta: Mapping[str, object] | None = None,
        flush_every: float = 1.0,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        from swarm.results.scene import FoxgloveScene

        self.out = Path(out)
        self.out.mkdir(parents=True, exist_ok=True)
        self.flush_every = flush_every
        self.clock = clock
        self._csv = open(self.out / TRAJECTORIES_CSV, "w", encoding="utf-8")  # noqa: SIM115
        self._csv.write(CSV_HEADER + "\n")
        self._csv.flush()
        self._writer, context = open_mcap_writer(self.out / RUN_MCAP)
        started = time.strftime("%Y-%m-%dT%H:%M:%S%z")
        self._writer.write_metadata("run", _run_metadata({"started": started, **(meta or {})}))
        self.scene = FoxgloveScene(context)
        self.scene.map(grid)
        self._contacts = 0
        self._scene_t = -float("inf")  # simulated time of the last bodies message
        self._skipped: tuple[Any, ...] | None = None
        self._last_flush = clock()
        self._last: dict[str, tuple[float, float]] = {}
        self.driven: dict[str, float] = {}  # [m] driven length per agent so far
        self.time = 0.0  # [s, simulated] of the last state written
        self.closed = False

    # ------------------------------------------------------------------ while running
    def state(
        self,
        msg: State,
        statuses: Sequence[str],
        contacts: Sequence[tuple[str, float, float, float]] = (),
    ) -> None:
        """Append the bodies of one state broadcast (every body of the tick) with their
        ``statuses``; ``contacts`` is the world's whole list of ``(kind, t, x, y)``, of which
        the ones not written yet are logged."""
        t = float(msg.time)
        pos, vel = msg.positions, msg.velocities
        lines = []
        for k, agent_id in enumerate(msg.ids):
            x, y = float(pos[k, 0]), float(pos[k, 1])
            lines.append(csv_row(t, agent_id, x, y, float(vel[k, 0]), float(vel[k, 1])))
            last = self._last.get(agent_id)
            if last is not None:
                self.driven[agent_id] = self.driven.get(agent_id, 0.0) + math.hypot(
                    x - last[0], y - last[1]
                )
            self._last[agent_id] = (x, y)
        if lines:
            self._csv.write("\n".join(lines) + "\n")
            self._csv.flush()
        if t >= self._scene_t + SCENE_DT - 1e-9:
            self.scene.bodies(t, msg.ids, pos, msg.radii, statuses)
            self._scene_t = t
            self._skipped = None
        else:  # kept, so that the last state is in the file whatever its time
            self._skipped = (t, msg.ids, pos, msg.radii, list(statuses))
        for kind, tc, xc, yc in contacts[self._contacts :]:
            self.scene.contact(tc, xc, yc, kind)
        self._contacts = max(self._contacts, len(contacts))
        self.time = t

    def event(self, ev: Event) -> None:
        """Log a world event (``schedule`` events are the launcher's business: skipped)."""
        if ev.kind != "schedule":
            self.scene.event(ev.time, ev.kind, ev.agent, ev.detail)

    def plan(
        self, t: float, agent_id: str, waypoints: NDArray[np.float64], goal: tuple[float, float]
    ) -> None:
        """Log an agent's planned path, received at ``t`` [s, simulated]."""
        self.scene.path(t, agent_id, waypoints, goal)

    def due(self, now: float | None = None) -> bool:
        """Whether a checkpoint is due (``flush_every`` since the last one)."""
        now = self.clock() if now is None else now
        return now - self._last_flush >= self.flush_every

    def checkpoint(self, record: RunRecord) -> None:
        """Flush ``run.mcap`` and write ``report.json`` of ``record`` (the run so far, without
        trajectories: the driven lengths come from the stream), marked incomplete."""
        self._last_flush = self.clock()
        self._writer.flush()
        for o in record.agents:
            if o.path_length == 0.0:
                o.path_length = self.driven.get(o.id, 0.0)
        record.complete = False
        record.incomplete_reason = f"the run was still going (checkpoint at t={self.time:.2f} s)"
        write_json(self.out / REPORT_FILE, report_dict(record))

    # ------------------------------------------------------------------ the end
    def close(self) -> None:
        """Close the CSV and finish ``run.mcap`` (index and summary); idempotent."""
        if self.closed:
            return
        self.closed = True
        self._csv.close()
        if self._skipped is not None:
            self.scene.bodies(*self._skipped)
        self._writer.close()

    def finish(
        self,
        record: RunRecord,
        grid: OccupancyGrid | None,
        *,
        plot: bool = True,
        video: bool = False,
    ) -> Path:
        """Close the stream and write the rest of the folder from the final ``record``
        (``report.json``, ``trajectories.png``, ``replay.html``, the animation when ``video``).
        The CSV and ``run.mcap`` are the streamed ones. Returns the folder."""
        from swarm.results.folder import write_run_folder

        self.close()
        return write_run_folder(
            self.out, record, grid, plot=plot, video=video, csv=False, mcap=False
        )


# ------------------------------------------------------------------------- after the fact
def _status_at(final: str, end: float | None, t: float) -> str:
    """An agent's status at ``t``: ``running`` until its ``end`` time, then ``final``."""
    return final if end is not None and t + 1e-9 >= end else "running"


def write_mcap(path: Path, record: RunRecord, grid: OccupancyGrid | None) -> Path:
    """Write ``run.mcap`` of a finished ``record`` (the same topics as a streamed one): the map,
    the bodies of every broadcast with the status each agent had then (from its spawn and end
    times), the planned paths at each agent's spawn, the contacts, and the spawn and end of
    every agent as events. Returns ``path``."""
    from swarm.results.scene import FoxgloveScene

    writer, context = open_mcap_writer(path)
    try:
        writer.write_metadata(
            "run",
            _run_metadata({"scenario": record.scenario, "controller": record.controller,
                           "seed": record.seed, "mode": record.mode,
                           "transport": record.transport}),
        )  # fmt: skip
        scene = FoxgloveScene(context)
        if grid is not None:
            scene.map(grid)
        outcomes = {o.id: o for o in record.agents}
        extra = record.extra
        radii_raw = extra.get("radii")
        radii = dict(radii_raw) if isinstance(radii_raw, Mapping) else {}
        goals_raw = extra.get("goals")
        goals = dict(goals_raw) if isinstance(goals_raw, Mapping) else {}
        events: list[tuple[float, str, str, str]] = []
        for o in record.agents:
            if o.spawn_time is not None:
                events.append((o.spawn_time, "spawned", o.id, ""))
            if o.end_time is not None:
                events.append((o.end_time, o.status, o.id, o.reason or ""))
        for agent_id, wp in record.planned_paths.items():
            po = outcomes.get(agent_id)
            goal = goals.get(agent_id)
            g = (float(goal[0]), float(goal[1])) if goal is not None else None
            t_plan = po.spawn_time if po is not None and po.spawn_time is not None else 0.0
            scene.path(t_plan, agent_id, np.asarray(wp), g)
        contacts_raw = extra.get("contacts")
        contacts = list(contacts_raw) if isinstance(contacts_raw, list) else []
        ci = 0
        contacts.sort(key=lambda c: float(c["t"]))
        traj = np.asarray(record.trajectories, dtype=np.float64).reshape(-1, 6)
        order = np.lexsort((traj[:, 1], traj[:, 0]))
        traj = traj[order]
        ids = record.agent_ids
        events.sort(key=lambda e: e[0])
        ei = 0
        if len(traj):
            cuts = np.flatnonzero(np.diff(traj[:, 0])) + 1
            scene_t = -float("inf")
            blocks = np.split(traj, cuts)
            for n_block, block in enumerate(blocks):
                t = float(block[0, 0])
                while ei < len(events) and events[ei][0] <= t + 1e-9:
                    scene.event(*events[ei])
                    ei += 1
                while ci < len(contacts) and float(contacts[ci]["t"]) <= t + 1e-9:
                    c = contacts[ci]
                    scene.contact(float(c["t"]), float(c["x"]), float(c["y"]), str(c["kind"]))
                    ci += 1
                if t < scene_t + SCENE_DT - 1e-9 and n_block != len(blocks) - 1:
                    continue
                scene_t = t
                bids = [ids[int(k)] for k in block[:, 1]]
                statuses = []
                for agent_id in bids:
                    bo = outcomes.get(agent_id)
                    statuses.append(
                        "running" if bo is None
                        else _status_at(bo.status, bo.end_time, t)
                    )  # fmt: skip
                rad = np.array([float(radii.get(a, 0.3)) for a in bids])
                scene.bodies(t, bids, block[:, 2:4], rad, statuses)
        for e in events[ei:]:
            scene.event(*e)
        for c in contacts[ci:]:
            scene.contact(float(c["t"]), float(c["x"]), float(c["y"]), str(c["kind"]))
    finally:
        writer.close()
    return path
