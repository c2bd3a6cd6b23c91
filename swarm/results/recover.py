"""Completing the run folder of a world that died mid-run (SIGKILL, a crash, the host gone).

A world process streams its folder (:mod:`swarm.results.stream`): ``trajectories.csv`` up to its
last broadcast, ``run.mcap`` up to its last flush (at most a second old) and a ``report.json``
checkpoint of at most a second ago. :func:`complete_run_folder` (called by ``swarm run`` when its
world exits abnormally) turns that into a complete folder:

* ``run.mcap`` is rewritten from every record that can be read (the chunk being written when the
  process died is lost), with its index and summary, so any MCAP tool opens it;
* ``report.json`` is the last checkpoint with ``"complete": false`` and ``incomplete_reason``
  (why the world ended), ``sim_time`` the last time in the CSV, driven lengths from the CSV, and
  every agent that was still driving marked ``timeout`` with that reason (as a run ended early);
* ``trajectories.png`` and ``replay.html`` are drawn from what was saved.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import TYPE_CHECKING

from swarm.results.folder import RUN_MCAP, TRAJECTORIES_CSV, load_record, write_run_folder
from swarm.results.record import AgentOutcome, RunRecord
from swarm.results.report import REPORT_FILE

if TYPE_CHECKING:
    from swarm.core.grid import OccupancyGrid
    from swarm.scenario.spec import Scenario

__all__ = ["complete_run_folder", "recover_mcap"]


def recover_mcap(path: Path) -> int:
    """Rewrite the MCAP file ``path`` from every record that can be read (a file cut off
    mid-chunk, without summary, becomes a complete indexed file); returns the number of
    messages kept. A missing file is left missing (0)."""
    from mcap.exceptions import McapError
    from mcap.records import Channel, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader
    from mcap.writer import CompressionType, Writer

    path = Path(path)
    if not path.is_file():
        return 0
    schemas: dict[int, Schema] = {}
    channels: dict[int, Channel] = {}
    messages: list[Message] = []
    metadata: list[Metadata] = []
    with open(path, "rb") as f:
        try:
            for rec in StreamReader(f, skip_magic=False).records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = rec
                elif isinstance(rec, Channel):
                    channels[rec.id] = rec
                elif isinstance(rec, Message):
                    messages.append(rec)
                elif isinstance(rec, Metadata):
                    metadata.append(rec)
        except (McapError, EOFError, ValueError, OSError):
            pass  # the record being written when the process died: everything before it is kept
    tmp = path.with_name(f".{path.name}.recovered")
    with open(tmp, "wb") as out:
        w = Writer(out, compression=CompressionType.ZSTD)
        w.start(profile="", library="dipole-swarm recover")
        schema_ids = {sid: w.register_schema(s.name, s.encoding, s.data) for sid, s in
                      schemas.items()}  # fmt: skip
        channel_ids = {
            cid: w.register_channel(c.topic, c.message_encoding, schema_ids.get(c.schema_id, 0),
                                    dict(c.metadata))
            for cid, c in channels.items()
        }  # fmt: skip
        for md in metadata:
            w.add_metadata(md.name, dict(md.metadata))
        kept = 0
        for msg in messages:
            cid = channel_ids.get(msg.channel_id)
            if cid is None:
                continue
            w.add_message(cid, msg.log_time, msg.data, msg.publish_time, msg.sequence)
            kept += 1
        w.finish()  # type: ignore[no-untyped-call]
    os.replace(tmp, path)
    return kept


def _last_csv_time(out: Path) -> float | None:
    """The time of the last complete line of ``trajectories.csv`` (a line cut off is ignored)."""
    path = out / TRAJECTORIES_CSV
    if not path.is_file():
        return None
    with open(path, "rb") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        f.seek(max(0, size - 4096))
        tail = f.read().decode("utf-8", errors="replace")
    for line in reversed(tail.splitlines()[1:]):  # the first may be cut (or the header)
        parts = line.split(",")
        if len(parts) == 6:
            try:
                return float(parts[0])
            except ValueError:
                continue
    return None


def _drop_partial_csv_line(out: Path) -> None:
    """Cut ``trajectories.csv`` after its last newline (a row half written at the kill)."""
    path = out / TRAJECTORIES_CSV
    if not path.is_file():
        return
    with open(path, "rb+") as f:
        f.seek(0, os.SEEK_END)
        size = f.tell()
        if size == 0:
            return
        f.seek(max(0, size - 4096))
        tail = f.read()
        if tail.endswith(b"\n"):
            return
        cut = tail.rfind(b"\n")
        f.truncate(size - len(tail) + cut + 1 if cut >= 0 else 0)


def complete_run_folder(
    out: Path,
    grid: OccupancyGrid | None,
    *,
    reason: str,
    scenario: Scenario | None = None,
    wall_time: float | None = None,
    video: bool = False,
) -> RunRecord:
    """Complete the folder ``out`` of a world that died (see the module docstring); ``reason``
    says why (e.g. ``the world process was killed by SIGKILL``). ``scenario`` names the agents
    when the world died before its first checkpoint. Returns the record written."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    recover_mcap(out / RUN_MCAP)
    _drop_partial_csv_line(out)
    if not (out / TRAJECTORIES_CSV).is_file():
        (out / TRAJECTORIES_CSV).write_text("t,id,x,y,vx,vy\n", encoding="utf-8")
    if (out / REPORT_FILE).is_file():
        record = load_record(out)
        for o in record.agents:
            o.path_length = 0.0  # recomputed from the CSV by the report
    else:
        name = scenario.name if scenario is not None else out.name
        record = RunRecord(scenario=name, controller=scenario.controller.name if scenario else "",
                           transport="zenoh", seed=0, mode=scenario.world.mode if scenario
                           else "")  # fmt: skip
        record = load_record_rows(out, record)
    last = _last_csv_time(out)
    if last is not None:
        record.sim_time = max(record.sim_time, last)
    if wall_time is not None:
        record.wall_time = wall_time
    known = {o.id for o in record.agents}
    for o in record.agents:
        if o.status == "running":
            o.status = "timeout"
            o.reason = reason
            o.end_time = record.sim_time
    if scenario is not None:
        for spec in scenario.agents:
            if spec.id not in known:
                record.agents.append(
                    AgentOutcome(id=spec.id, status="lost", reason=f"never spawned: {reason}")
                )
    record.complete = False
    record.incomplete_reason = reason
    extra = dict(record.extra)
    extra["end_reason"] = reason
    record.extra = extra
    write_run_folder(out, record, grid, csv=False, mcap=False, video=video)
    return record


def load_record_rows(out: Path, record: RunRecord) -> RunRecord:
    """``record`` with the trajectories of ``out/trajectories.csv``."""
    import numpy as np

    ids: list[str] = []
    index: dict[str, int] = {}
    rows: list[list[float]] = []
    for line in (out / TRAJECTORIES_CSV).read_text(encoding="utf-8").splitlines()[1:]:
        t, agent_id, x, y, vx, vy = line.split(",")
        if agent_id not in index:
            index[agent_id] = len(ids)
            ids.append(agent_id)
        rows.append([float(t), index[agent_id], float(x), float(y), float(vx), float(vy)])
    record.agent_ids = ids
    record.trajectories = np.array(rows) if rows else np.zeros((0, 6))
    return record
