"""Fixtures for the runtime tests: real processes, ended by pid whatever happens; the
hypothesis profile."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest
from hypothesis import settings

# Property tests draw the same examples on every run (CI must not fail at random); examples that
# once failed are pinned with @example where they are found.
settings.register_profile("repeatable", derandomize=True)
settings.load_profile("repeatable")

ROOT = Path(__file__).resolve().parents[1]
OPEN_MAP = ROOT / "maps" / "open.png"


class Procs:
    """Child processes of one test; :meth:`end_all` terminates then kills each by its pid."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[str]] = []

    def swarm(self, *args: str) -> subprocess.Popen[str]:
        """Start ``python -m swarm ARGS`` (stdout/stderr captured as text)."""
        return self.start([sys.executable, "-m", "swarm", *args])

    def start(self, argv: list[str], env: dict[str, str] | None = None) -> subprocess.Popen[str]:
        """Start ``argv`` (with ``env`` added to the environment) in a process group of its
        own, so that a wrapper (``faketime CMD``) and what it runs end together."""
        full = dict(os.environ, PYTHONUNBUFFERED="1", **(env or {}))
        proc = subprocess.Popen(
            argv, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            env=full, start_new_session=True,
        )  # fmt: skip
        self.procs.append(proc)
        return proc

    def end_all(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                _signal_group(p.pid, signal.SIGTERM)
        deadline = time.monotonic() + 5
        for p in self.procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _signal_group(p.pid, signal.SIGKILL)
                p.wait()
            # Any agent the launcher started is in the launcher's bookkeeping; an agent the
            # launcher could not end would show up in its log, not here.


def _signal_group(pid: int, sig: int) -> None:
    """Send ``sig`` to the process group that ``pid`` leads (it was started in a session of its
    own, so the group is the process and whatever it ran), or to ``pid`` alone."""
    try:
        if os.getpgid(pid) == pid:
            os.killpg(pid, sig)
        else:
            os.kill(pid, sig)
    except ProcessLookupError:
        pass


@pytest.fixture
def procs() -> Iterator[Procs]:
    """Start processes with ``procs.swarm(...)``; every one is ended at teardown."""
    p = Procs()
    try:
        yield p
    finally:
        p.end_all()


@pytest.fixture
def port() -> int:
    """A free TCP port on 127.0.0.1."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for(cond: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``cond`` until true; fail the test after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            pytest.fail(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.05)


def write_scenario(
    path: Path,
    agents: str,
    *,
    time_limit: float = 30.0,
    extra: str = "",
    controller: str = "flow",
    mode: str = "lockstep",
) -> Path:
    """A scenario on the open 24 m map with the ``[[agents]]`` tables ``agents``."""
    path.write_text(
        f'name = "{path.stem}"\n[map]\nfile = "{OPEN_MAP}"\nresolution = 0.1\n'
        f'[world]\ndt = 0.01\nrate = 20\ntime_limit = {time_limit}\nmode = "{mode}"\n'
        f'[controller]\nname = "{controller}"\n{extra}\n{agents}'
    )
    return path


THREE = """
[[agents]]
id = "a1"
start = [2.0, 2.0]
goal = [6.0, 2.0]
[[agents]]
id = "a2"
start = [2.0, 5.0]
goal = [6.0, 5.0]
[[agents]]
id = "a3"
start = [2.0, 8.0]
goal = [6.0, 8.0]
"""
