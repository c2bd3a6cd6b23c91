"""The commands that make the README's first output and its figures, run as a user runs them
(``python -m swarm ...``, real processes over Zenoh) on tiny inputs: ``swarm demo`` (as it is:
the README's first command), ``swarm bench faults`` (one short scenario, delay 0 and 100 ms)
and ``swarm bench runtime`` (two agents, a 2 s window). Only what they write and print is
checked, never a timing."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from conftest import ROOT, write_scenario

TWO_SHORT = """
[[agents]]
id = "a1"
start = [2.0, 2.0]
goal = [5.0, 2.0]
[[agents]]
id = "a2"
start = [2.0, 5.0]
goal = [5.0, 5.0]
"""


def _swarm(*args: str, timeout: float) -> subprocess.CompletedProcess[str]:
    """``python -m swarm ARGS``; subprocess.run ends it (by its pid) on the timeout."""
    return subprocess.run(
        [sys.executable, "-m", "swarm", *args], cwd=ROOT, capture_output=True, text=True,
        timeout=timeout,
    )  # fmt: skip


def test_swarm_demo_writes_both_runs_and_the_figure(tmp_path: Path) -> None:
    out = tmp_path / "demo"
    done = _swarm("demo", "--out", str(out), "--quiet", timeout=400)
    assert done.returncode == 0, done.stderr
    for ctrl in ("flow", "dipole-flow"):
        rep = json.loads((out / ctrl / "report.json").read_text())
        assert rep["complete"] is True and rep["total"] == 3, rep
        assert (out / ctrl / "trajectories.csv").is_file()
        assert (out / f"replay-{ctrl}.html").is_file()  # beside the figure, as the README says
        flat = "".join(done.stdout.split())  # rich wraps long lines at 80 columns in a pipe
        assert f"runfolder:{out / ctrl}" in flat
    assert (out / "fig2.png").stat().st_size > 10_000
    # The paper's point: with the dipole field every agent arrives without a contact.
    dip = json.loads((out / "dipole-flow" / "report.json").read_text())
    assert dip["arrived"] == 3, dip


def test_swarm_bench_faults_on_a_tiny_sweep(tmp_path: Path) -> None:
    sc = write_scenario(tmp_path / "two.toml", TWO_SHORT, time_limit=40)
    out = tmp_path / "faults"
    done = _swarm(
        "bench", "faults", "--scenarios", str(sc), "--delays", "0", "100", "--losses", "0",
        "--controllers", "dipole-flow", "--compensation", "on", "--out", str(out), "--quiet",
        timeout=400,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = json.loads((out / "faults.json").read_text())["rows"]
    assert [(r["delay_ms"], r["loss"], r["compensation"]) for r in rows] == [
        (0, 0, True),
        (100, 0, True),
    ], rows
    for r in rows:
        assert r["total"] == 2 and r["arrived"] == 2 and r["collisions"] == 0, r
        assert (Path(r["run_folder"]) / "report.json").is_file()
    assert (out / "faults.png").stat().st_size > 5_000
    assert f"wrote {out / 'faults.json'}" in done.stdout


def test_swarm_bench_runtime_on_two_agents(tmp_path: Path) -> None:
    path = tmp_path / "runtime.json"
    done = _swarm(
        "bench", "runtime", "--agents", "2", "--seconds", "2", "--warmup", "1",
        "--json", str(path), "--quiet", timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    rows = json.loads(path.read_text())["rows"]
    assert len(rows) == 1, rows
    r = rows[0]
    assert r["agents"] == 2 and r["agents_alive"] == 2, r
    assert r["latency_median_ms"] is not None and r["latency_median_ms"] > 0, r
    assert r["latency_count"] > 0 and r["agent_rss_mib_median"] > 0, r
    assert f"wrote {path}" in done.stdout


def test_swarm_bench_floor_on_two_processes(tmp_path: Path) -> None:
    path = tmp_path / "floor.json"
    done = _swarm(
        "bench", "floor", "--processes", "1,2", "--rate", "4", "--seconds", "2",
        "--json", str(path), timeout=300,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    runs = json.loads(path.read_text())["runs"]
    assert [r["processes"] for r in runs] == [1, 2], runs
    for r in runs:  # 250 ms to answer a tick: even a loaded machine answers most in time
        assert r["ticks"] >= 4 and 0.5 <= r["answered_fraction"] <= 1, r
        assert r["main_ms_per_tick"] >= 0 and r["cpu_ms_per_tick"] >= r["main_ms_per_tick"], r
    assert f"wrote {path}" in done.stdout
    assert all(r["agent_tick"] is False for r in runs), runs


def test_swarm_bench_floor_runs_a_real_agent_tick_in_each_process(tmp_path: Path) -> None:
    """--agent-tick: each process drives one agent (10 neighbours, in-process bus) a tick and
    says what that tick cost it; the spin of --work-ms is what it says it is."""
    ticked, spun = tmp_path / "tick.json", tmp_path / "spin.json"
    slow = ("--processes", "1", "--rate", "4", "--seconds", "2")  # 250 ms to answer a tick
    done = _swarm("bench", "floor", *slow, "--agent-tick", "--json", str(ticked), timeout=300)
    assert done.returncode == 0, done.stderr
    (r,) = json.loads(ticked.read_text())["runs"]
    assert r["agent_tick"] is True and 0.5 <= r["answered_fraction"] <= 1, r
    assert r["work_cpu_ms_median"] is not None and r["work_cpu_ms_median"] > 0.05, r
    assert "one agent tick of work" in done.stdout
    done = _swarm("bench", "floor", *slow, "--work-ms", "2", "--json", str(spun), timeout=300)
    assert done.returncode == 0, done.stderr
    (r,) = json.loads(spun.read_text())["runs"]
    assert r["agent_tick"] is False and r["work_cpu_ms_median"] is not None, r
    assert 2.0 <= r["work_cpu_ms_median"] < 2.5, r  # thread CPU: a preemption does not count
    both = _swarm("bench", "floor", "--processes", "1", "--agent-tick", "--work-ms", "1",
                  timeout=60)  # fmt: skip
    assert both.returncode == 2 and "--work-ms" in both.stderr, both


def test_swarm_bench_floor_refuses_counts_it_cannot_run() -> None:
    for bad, said in (("0", "need process counts >= 1"), ("x", "not a list of integers")):
        done = _swarm("bench", "floor", "--processes", bad, timeout=60)
        assert done.returncode == 2 and "--processes" in done.stderr and said in done.stderr, done


def test_tick_driver_answers_every_tick_after_it_resends_the_worlds_messages() -> None:
    """The bench's agent keeps answering once the world's messages are resent rather than
    built (after the first ticks), one neighbourhood message a tick, with its 10 peers."""
    from swarm.bench.agent_cost import _BUILT_TICKS, TickDriver

    driver = TickDriver(neighbours=10)
    try:
        for k in range(1, 3 * _BUILT_TICKS + 1):
            assert driver.drive(k) > 0
            assert driver.agent._last_tick == k  # this tick was driven, not an older one
        assert driver.agent.ticks_answered == 3 * _BUILT_TICKS
        held = driver.agent._view.held if driver.agent._view is not None else None
        assert held is not None and held.tick == 3 * _BUILT_TICKS
        msgs, _ = driver.agent.traffic()
        assert msgs <= 3 * _BUILT_TICKS + 2  # one message a tick (a hand-over may add one)
    finally:
        driver.close()
