"""The streamed run folder: on disk while the run goes, readable after a SIGKILL, completed."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from mcapcheck import read_mcap

from swarm.core.grid import OccupancyGrid
from swarm.results.record import AgentOutcome, RunRecord
from swarm.results.recover import complete_run_folder, recover_mcap
from swarm.results.stream import SCENE_DT, RunStream
from swarm.wire import messages as m

ROOT = Path(__file__).resolve().parents[1]
GRID = OccupancyGrid(np.zeros((50, 80), dtype=bool), resolution=0.1)


def _state(tick: int, n: int = 3) -> m.State:
    t = tick * 0.05
    pos = [[1.0 + 0.05 * tick, 1.0 + k] for k in range(n)]
    return m.State(tick, t, tuple(f"a{k + 1}" for k in range(n)), pos, [[1.0, 0.0]] * n,
                   [0.3] * n, [m.FLAG_ACTIVE] * n)  # fmt: skip


def _record(t: float) -> RunRecord:
    agents = [AgentOutcome(f"a{k + 1}", status="running", spawn_time=0.0) for k in range(3)]
    return RunRecord("s", "flow", "zenoh", 0, "lockstep", sim_time=t, agents=agents)


def test_rows_are_on_disk_at_once_and_the_report_is_checkpointed(tmp_path: Path) -> None:
    clock = [0.0]
    stream = RunStream(tmp_path, GRID, meta={"scenario": "s"}, flush_every=1.0,
                       clock=lambda: clock[0])  # fmt: skip
    for tick in range(41):  # 2 s simulated
        stream.state(_state(tick), ["running"] * 3, [("agent_agent", 1.0, 2.0, 2.0)])
        rows = (tmp_path / "trajectories.csv").read_text().splitlines()
        assert len(rows) == 1 + 3 * (tick + 1)  # flushed with every broadcast
    assert not (tmp_path / "report.json").exists()
    assert not stream.due()
    clock[0] = 1.5
    assert stream.due()
    stream.checkpoint(_record(2.0))
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["complete"] is False and "still going" in rep["incomplete_reason"]
    assert rep["agents"][0]["path_length"] == pytest.approx(0.05 * 40)  # from the stream
    stream.event(m.Event("arrived", 2.0, 40, "a1", ""))
    stream.finish(_record(2.0), GRID, plot=False)
    got = read_mcap(tmp_path / "run.mcap")
    assert got.schemas == {"/world/map": "foxglove.Grid", "/world/bodies": "foxglove.SceneUpdate",
                           "/world/contacts": "foxglove.SceneUpdate",
                           "/world/events": "foxglove.Log"}  # fmt: skip
    assert got.counts["/world/bodies"] == 21 and got.counts["/world/contacts"] == 1  # 10 Hz
    assert (got.start, got.end) == (0.0, 2.0)
    assert got.per_agent_second["a2"] == {0, 1, 2}
    assert got.logs == ["arrived a1"] and got.map_size == (80, 50)
    assert got.metadata["run"]["scenario"] == "s"
    assert json.loads((tmp_path / "report.json").read_text())["complete"] is True


# A world stand-in: streams states at 20 Hz of simulated time, as fast as it can, and says on
# stdout each time a checkpoint (MCAP flush) is on disk.
_WRITER = r"""
import sys, time
from pathlib import Path
import numpy as np
sys.path.insert(0, sys.argv[2])
from test_stream import GRID, _record, _state
from swarm.results.stream import RunStream
stream = RunStream(Path(sys.argv[1]), GRID, flush_every=0.2)
tick = 0
while True:
    stream.state(_state(tick), ["running"] * 3)
    if stream.due():
        stream.checkpoint(_record(tick * 0.05))
        print(f"flushed {tick * 0.05:.2f}", flush=True)
    tick += 1
    time.sleep(0.002)
"""


def test_a_writer_killed_by_sigkill_leaves_a_folder_that_can_be_completed(tmp_path: Path) -> None:
    proc = subprocess.Popen([sys.executable, "-c", _WRITER, str(tmp_path), str(ROOT / "tests")],
                            stdout=subprocess.PIPE, text=True, cwd=ROOT)  # fmt: skip
    try:
        flushed = []
        assert proc.stdout is not None
        while len(flushed) < 5:
            line = proc.stdout.readline()
            assert line, "the writer ended early"
            flushed.append(float(line.split()[1]))
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    # what a SIGKILL leaves: MCAP without summary (cut mid-chunk), CSV, a checkpoint
    with pytest.raises(Exception):  # noqa: B017 - any reader error: the file is not complete
        read_mcap(tmp_path / "run.mcap")
    csv_last = float((tmp_path / "trajectories.csv").read_text().splitlines()[-1].split(",")[0])
    assert csv_last >= flushed[-1]
    rec = complete_run_folder(tmp_path, GRID, reason="the world process was killed by SIGKILL")
    got = read_mcap(tmp_path / "run.mcap")  # now complete
    assert got.end >= flushed[-1] - SCENE_DT - 1e-9  # everything up to the last flush is kept
    assert got.per_agent_second["a1"] >= set(range(int(flushed[-1]) + 1))
    rep = json.loads((tmp_path / "report.json").read_text())
    assert rep["complete"] is False
    assert rep["incomplete_reason"] == "the world process was killed by SIGKILL"
    assert rep["sim_time"] == pytest.approx(csv_last)
    assert {a["status"] for a in rep["agents"]} == {"timeout"}
    assert rep["agents"][0]["path_length"] == pytest.approx(0.05 * round(csv_last / 0.05), 1e-6)
    assert rec.complete is False
    assert (tmp_path / "replay.html").is_file() and (tmp_path / "trajectories.png").is_file()
    assert recover_mcap(tmp_path / "run.mcap") == sum(got.counts.values())  # idempotent
