"""The launcher's cleanup: SIGINT (Ctrl-C) or SIGTERM of `swarm run` mid-run ends every child and
says where the run stopped and what it wrote; SIGKILL of `swarm run` (which cannot clean up) as
main does it: the children, in their own sessions, end by themselves with the run. Every
process below the test is watched through /proc by pid, never by name."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import Procs, alive, descendants, end_tree, wait_for, write_scenario

THREE_FAR = "\n".join(
    f'[[agents]]\nid = "a{k + 1}"\nstart = [2.0, {3.0 + 4 * k}]\ngoal = [21.0, {3.0 + 4 * k}]\n'
    "max_speed = 0.5\n"
    for k in range(3)
)  # 19 m at 0.5 m/s: about 40 s, long enough to interrupt (in realtime)


def _all_driving(out: Path) -> bool:
    """Every agent has its body (the world's report checkpoint says so)."""
    try:
        rep = json.loads((out / "report.json").read_text())
    except (OSError, ValueError):
        return False
    return len(rep.get("agents", [])) == 3 and all(a["status"] == "running" for a in rep["agents"])


def _start(
    tmp_path: Path, procs: Procs
) -> tuple[subprocess.Popen[str], Path, list[tuple[int, int]]]:
    sc = write_scenario(tmp_path / "far.toml", THREE_FAR, time_limit=80)
    out = tmp_path / "run"
    # realtime: 40 s of wall time to interrupt (in lockstep the run may end within 3 s)
    run = procs.swarm("run", str(sc), "--out", str(out), "--no-progress", "--mode", "realtime")
    wait_for(lambda: _all_driving(out), 120, "every agent driving")
    tree = descendants(run.pid)  # the world and three agents, each in its own session
    assert len(tree) == 4, tree
    return run, out, tree


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_an_interrupted_run_ends_every_child_and_says_where_it_stopped(
    tmp_path: Path, procs: Procs, sig: signal.Signals
) -> None:
    run, out, tree = _start(tmp_path, procs)
    os.kill(run.pid, sig)
    _, err = run.communicate(timeout=60)
    assert run.returncode == 130, err
    left = [p for p in tree if alive(p)]
    assert not left, f"children left running after {sig.name}: {left}"
    assert "swarm run: interrupted at t = " in err and f"partial run folder: {out}" in err, err
    rep = json.loads((out / "report.json").read_text())  # the world wrote it up to then
    assert rep["complete"] is True and rep["extra"]["end_reason"] == "stopped by a signal"
    assert {a["status"] for a in rep["agents"]} <= {"timeout", "arrived"}
    said = float(err.split("interrupted at t = ")[1].split(" s")[0])
    assert abs(said - rep["sim_time"]) < 2.0, (said, rep["sim_time"])
    assert "run ended at t = " in (out / "logs" / "world.log").read_text()
    for name in ("trajectories.csv", "run.mcap", "replay.html", "trajectories.png"):
        assert (out / name).is_file(), name


def test_sigkill_of_swarm_run_leaves_children_that_end_with_the_run(
    tmp_path: Path, procs: Procs
) -> None:
    """What main does: SIGKILL gives the launcher no chance to clean up, and its children run
    in their own sessions, so they live on, but only as long as the run: the world ends at the
    end of its scenario (here every agent arrives), the agents with it. (Issue 10 adds
    PR_SET_PDEATHSIG in the launcher, so that they end at once.)"""
    run, out, tree = _start(tmp_path, procs)
    os.kill(run.pid, signal.SIGKILL)
    run.wait(timeout=10)
    deadline = time.monotonic() + 150
    while any(alive(p) for p in tree) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not [p for p in tree if alive(p)], "orphans of a SIGKILLed swarm run outlived the run"
    assert (out / "report.json").is_file()


@pytest.mark.parametrize("parent", ["running", "killed"])
def test_the_fixture_ends_the_whole_tree(parent: str) -> None:
    """`Procs.end_all` ends what its processes started in their own sessions too, also when the
    parent was killed first (the old fixture ended only its own pids: a killed launcher's world
    and agents ran on)."""
    code = (
        "import subprocess, sys, time\n"
        "subprocess.Popen([sys.executable, '-c', 'import time; time.sleep(600)'],"
        " start_new_session=True)\n"
        "time.sleep(600)\n"
    )
    procs = Procs()
    top = subprocess.Popen(
        [sys.executable, "-c", code], start_new_session=True, text=True,
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    procs.procs.append(top)
    wait_for(lambda: len(descendants(top.pid)) == 1, 30, "the grandchild")
    grandchild = descendants(top.pid)[0]
    try:
        if parent == "killed":
            top.kill()
            top.wait()
            assert alive(grandchild)  # an orphan now
        procs.end_all()
        assert top.poll() is not None
        assert not alive(grandchild), "the grandchild outlived the fixture"
    finally:  # a failing fixture must not leave the grandchild behind
        end_tree([grandchild])
        with contextlib.suppress(ChildProcessError):
            os.waitpid(grandchild[0], 0)
