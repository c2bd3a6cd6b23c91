"""Fixtures for the runtime tests: real processes, ended by pid whatever happens; the
hypothesis profile."""

from __future__ import annotations

import contextlib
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
settings.register_profile("repeatable", derandomize=True, print_blob=True)
settings.load_profile("repeatable")

ROOT = Path(__file__).resolve().parents[1]
OPEN_MAP = ROOT / "maps" / "open.png"


def _stat(pid: int) -> tuple[int, int] | None:
    """(parent pid, start time in clock ticks) of process ``pid``, ``None`` once it is gone."""
    try:
        fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
        return int(fields[1]), int(fields[19])
    except (OSError, ValueError, IndexError):
        return None


def descendants(pid: int) -> list[tuple[int, int]]:
    """Every process below ``pid`` (children, their children, ...) as ``(pid, start time)``,
    from ``/proc``. Take it while ``pid`` runs: once a parent dies its children are re-parented
    and the tree is gone."""
    children: dict[int, list[tuple[int, int]]] = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and (st := _stat(int(entry.name))) is not None:
            children.setdefault(st[0], []).append((int(entry.name), st[1]))
    out: list[tuple[int, int]] = []
    todo = [pid]
    while todo:
        for child in children.get(todo.pop(), []):
            out.append(child)
            todo.append(child[0])
    return out


def alive(proc: tuple[int, int]) -> bool:
    """Whether the process ``(pid, start time)`` still runs (not a reused pid, not a zombie)."""
    st = _stat(proc[0])
    if st is None or st[1] != proc[1]:
        return False
    try:
        return Path(f"/proc/{proc[0]}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def end_tree(procs: list[tuple[int, int]], grace: float = 5.0) -> None:
    """SIGTERM every process of ``procs`` (``(pid, start time)``) still running, SIGKILL those
    left after ``grace`` [s]; by pid, checked against the start time (never a reused pid)."""
    for proc in procs:
        if alive(proc):
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc[0], signal.SIGTERM)
    deadline = time.monotonic() + grace
    while any(alive(p) for p in procs) and time.monotonic() < deadline:
        time.sleep(0.05)
    for proc in procs:
        if alive(proc):
            with contextlib.suppress(ProcessLookupError):
                os.kill(proc[0], signal.SIGKILL)


def _become_subreaper() -> bool:
    """Make this (the test) process the reaper of its orphans (Linux ``PR_SET_CHILD_SUBREAPER``):
    a process whose parent dies (a SIGKILLed ``swarm run``'s world and agents) is re-parented to
    us instead of to init, so it stays in our tree and a fixture can still find it."""
    try:
        import ctypes

        libc = ctypes.CDLL(None, use_errno=True)
        return int(libc.prctl(36, 1, 0, 0, 0)) == 0  # PR_SET_CHILD_SUBREAPER
    except (OSError, AttributeError):
        return False


SUBREAPER = _become_subreaper()


class Procs:
    """Child processes of one test; :meth:`end_all` ends each and every process below them (the
    world and agents a ``swarm run`` started in their own sessions, also after the launcher
    died: orphans come back to this process, the subreaper), by pid."""

    def __init__(self) -> None:
        self.procs: list[subprocess.Popen[str]] = []
        self._before = {pid for pid, _ in descendants(os.getpid())}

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
        own = {p.pid for p in self.procs}
        below = [d for d in descendants(os.getpid()) if d[0] not in self._before | own]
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
        end_tree(below)  # what a launcher could not end (or left behind when it was killed)
        for pid, _start in below:  # orphans re-parented to us: reap them (no zombies)
            st = _stat(pid)
            if st is not None and st[0] == os.getpid():
                with contextlib.suppress(ChildProcessError):
                    os.waitpid(pid, 0)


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


def stop_process(proc: subprocess.Popen[str], timeout: float, sig: int = signal.SIGTERM) -> str:
    """Send ``sig`` to a ``swarm`` process and wait up to ``timeout`` [s] for it to end,
    draining its pipes meanwhile (a process blocked on a full pipe would look hung); its stderr.
    If it does not end, fail with every thread's stack (``swarm`` dumps them on SIGUSR1) and
    what it said; the fixture ends it."""
    os.kill(proc.pid, sig)
    try:
        _out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.kill(proc.pid, signal.SIGUSR1)
        try:
            _out, err = proc.communicate(timeout=10)
        except subprocess.TimeoutExpired as exc:
            err = exc.stderr.decode(errors="replace") if isinstance(exc.stderr, bytes) else ""
        pytest.fail(f"pid {proc.pid} did not end {timeout:g} s after signal {sig}:\n{err}")
    return err or ""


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
