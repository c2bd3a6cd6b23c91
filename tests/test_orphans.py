"""No orphans: the children of ``swarm run`` end when the launcher is killed outright.

``swarm run`` is SIGKILLed (as ``kill -9`` or the OOM killer would) while its world and agent
processes run; every one of them must be gone within 2 s (``swarm/runtime/lifeline.py``:
``PR_SET_PDEATHSIG``, Linux). The children are found by pid in ``/proc`` and, should the test
fail, ended by pid.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from conftest import ROOT, wait_for, write_scenario

pytestmark = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="Linux (/proc, prctl)")

LONG = """
[[agents]]
id = "a1"
start = [2.0, 2.0]
goal = [22.0, 2.0]
[[agents]]
id = "a2"
start = [2.0, 6.0]
goal = [22.0, 6.0]
"""


def _children(pid: int) -> set[int]:
    """Pids of the world and agent processes among the children of ``pid`` (every thread's;
    a short-lived helper a library might start is not one of them)."""
    out: set[int] = set()
    try:
        for tid in os.listdir(f"/proc/{pid}/task"):
            with open(f"/proc/{pid}/task/{tid}/children") as fh:
                out.update(int(c) for c in fh.read().split())
    except (FileNotFoundError, ProcessLookupError):
        pass
    return {c for c in out if _command(c)[2:4] in (["swarm", "world"], ["swarm", "agent"])}


def _command(pid: int) -> list[str]:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return [a.decode() for a in fh.read().split(b"\0") if a]
    except (FileNotFoundError, ProcessLookupError):
        return []


def _alive(pid: int) -> bool:
    """Whether ``pid`` still runs (a zombie waiting to be reaped has ended)."""
    try:
        with open(f"/proc/{pid}/stat") as fh:
            state = fh.read().rsplit(")", 1)[1].split()[0]
    except (FileNotFoundError, ProcessLookupError):
        return False
    return state not in ("Z", "X")


def test_children_end_when_the_launcher_is_killed(tmp_path: Path) -> None:
    sc = write_scenario(tmp_path / "long.toml", LONG, time_limit=120, mode="realtime")
    launcher = subprocess.Popen(
        [sys.executable, "-m", "swarm", "run", str(sc), "--out", str(tmp_path / "run"),
         "--no-progress"],
        cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, start_new_session=True,
    )  # fmt: skip
    children: set[int] = set()
    try:
        # The world and both agents, all started (their logs exist) and running.
        def started() -> bool:
            children.update(_children(launcher.pid))
            logs = tmp_path / "run" / "logs"
            return len(children) >= 3 and all((logs / f"{a}.log").exists() for a in ("a1", "a2"))

        wait_for(started, 120, "the world and both agent processes")
        children.update(_children(launcher.pid))
        assert launcher.poll() is None
        assert all(_alive(c) for c in children)
        os.kill(launcher.pid, signal.SIGKILL)
        launcher.wait(10)
        t0 = time.monotonic()
        wait_for(lambda: not any(_alive(c) for c in children), 2.0,
                 f"children {sorted(c for c in children if _alive(c))} to end")  # fmt: skip
        print(f"{len(children)} children gone {time.monotonic() - t0:.3f} s after SIGKILL")
    finally:
        if launcher.poll() is None:
            os.kill(launcher.pid, signal.SIGKILL)
            launcher.wait(10)
        for c in children:
            if _alive(c):
                os.kill(c, signal.SIGKILL)
