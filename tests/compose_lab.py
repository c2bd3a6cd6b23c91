"""Helpers of the container tests (tests/test_compose_up.py): compose projects on a real Docker
engine, the command blocks of docs/deploy.md, a host-side listener on a router's published port.

Every project gets a unique name (``dsw<pid>-<what>``), its own published port (a free one) and
its own subnets inside 198.19.0.0/16; :meth:`Project.down` removes its containers and networks
by their compose labels, whichever Compose (v1 or v2) made them, so teardown never depends on
the files or the version. Nothing here starts or stops the engine (``docker/test-compose.sh``
does, for ``make test-compose``).
"""

from __future__ import annotations

import contextlib
import ipaddress
import json
import os
import re
import signal
import socket
import subprocess
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from swarm.transport.zenoh import ZenohOptions, open_transport
from swarm.wire import keys
from swarm.wire import messages as m

ROOT = Path(__file__).resolve().parents[1]
IMAGE = "dipole-swarm:latest"
DEPLOY = ROOT / "docs" / "deploy.md"
POOL = ipaddress.ip_network("198.19.0.0/16")  # our daemon's address pool (docker/engine.sh)
LABEL = "com.docker.compose.project"


def docker(*args: str, timeout: float = 120, check: bool = True) -> str:
    """Run ``docker ARGS``; its stdout (stderr in the error when it fails)."""
    p = subprocess.run(["docker", *args], capture_output=True, text=True, timeout=timeout)
    if check and p.returncode != 0:
        raise RuntimeError(f"docker {' '.join(args)} failed ({p.returncode}): {p.stderr.strip()}")
    return p.stdout


def engine_reason() -> str | None:
    """Why the container tests cannot run here, or ``None``."""
    try:
        subprocess.run(["docker", "info"], capture_output=True, timeout=20, check=True)
    except (OSError, subprocess.SubprocessError):
        return "no Docker engine answers (make test-compose starts one)"
    if subprocess.run(["docker", "image", "inspect", IMAGE], capture_output=True).returncode:
        return f"no image {IMAGE} (make image builds it)"
    return None


def compose_clis() -> dict[str, list[str]]:
    """The Compose command lines that work here: ``v2`` (``docker compose``), ``v1``
    (``docker-compose``)."""
    out: dict[str, list[str]] = {}
    for name, cli in (("v2", ["docker", "compose"]), ("v1", ["docker-compose"])):
        try:
            ok = subprocess.run([*cli, "version"], capture_output=True, timeout=30).returncode == 0
        except OSError:
            ok = False
        if ok:
            out[name] = cli
    return out


def free_port() -> int:
    """A TCP port of this host that was free a moment ago."""
    with socket.socket() as s:
        s.bind(("0.0.0.0", 0))
        return int(s.getsockname()[1])


class Subnets:
    """Distinct /24 networks inside 198.19.0.0/16 that no Docker network uses yet."""

    def __init__(self, first: int = 100) -> None:
        self._next = first

    def take(self) -> str:
        used = set()
        for net in docker("network", "ls", "-q").split():
            info = json.loads(docker("network", "inspect", net))[0]
            for conf in (info.get("IPAM") or {}).get("Config") or []:
                if conf.get("Subnet"):
                    used.add(conf["Subnet"])
        while True:
            cand = f"198.19.{self._next}.0/24"
            self._next += 1
            assert self._next < 255, "out of test subnets"
            if cand not in used:
                assert ipaddress.ip_network(cand).subnet_of(POOL)
                return cand


def gateway(subnet: str) -> str:
    """The host's address on a Docker network of ``subnet`` (its first address)."""
    return str(next(ipaddress.ip_network(subnet).hosts()))


def doc_blocks(path: Path = DEPLOY) -> dict[str, str]:
    """The command blocks of ``path`` marked for the tests: a line ``<!-- test: NAME -->``
    followed by a fenced ``sh`` block."""
    text = path.read_text()
    found = re.findall(r"<!-- test: ([\w-]+) -->\s*\n```sh\n(.*?)\n```", text, re.S)
    return dict(found)


@dataclass
class Project:
    """One compose project: ``cli`` (v1 or v2), ``files`` (``-f``), ``cwd`` (the project
    directory), ``env`` (the host-side variables)."""

    name: str
    cli: list[str]
    cwd: Path
    env: dict[str, str] = field(default_factory=dict)
    files: tuple[str, ...] = ()
    _blocks: list[Block] = field(default_factory=list)

    @property
    def environ(self) -> dict[str, str]:
        return dict(os.environ, COMPOSE_PROJECT_NAME=self.name, **self.env)

    def compose(self, *args: str, timeout: float = 300) -> str:
        """Run ``compose -f ... ARGS`` in the project; its stdout."""
        argv = [*self.cli, *(a for f in self.files for a in ("-f", f)), *args]
        p = subprocess.run(argv, cwd=self.cwd, env=self.environ, capture_output=True, text=True,
                           timeout=timeout)  # fmt: skip
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(argv)} failed ({p.returncode}):\n{p.stderr[-3000:]}")
        return p.stdout

    def run_block(self, text: str) -> Block:
        """Start the shell block ``text`` as written (bash -e), in the project's directory and
        environment, in a process group of its own (ended by :meth:`down`)."""
        if self.cli == ["docker-compose"]:  # Debian's v1: the other spelling of every command
            text = re.sub(r"\bdocker compose\b", "docker-compose", text)
        block = Block(text, self.cwd, self.environ)
        self._blocks.append(block)
        return block

    def containers(self, service: str) -> list[str]:
        """Ids of the project's containers of ``service`` (running or not), by label."""
        out = docker("ps", "-a", "-q", "--no-trunc", "--filter", f"label={LABEL}={self.name}",
                     "--filter", f"label=com.docker.compose.service={service}")  # fmt: skip
        return out.split()

    def wait_for_containers(self, service: str, n: int, timeout: float) -> list[str]:
        """The ids of ``n`` containers of ``service``, once they exist."""
        deadline = time.monotonic() + timeout
        while len(ids := self.containers(service)) < n:
            self._check_blocks()
            if time.monotonic() > deadline:
                raise AssertionError(f"{self.name}: {len(ids)} of {n} {service} containers")
            time.sleep(0.5)
        return ids

    def _check_blocks(self) -> None:
        for b in self._blocks:
            if b.proc.poll() not in (None, 0):
                raise AssertionError(f"the block failed ({b.proc.returncode}):\n{b.output}")

    def wait_exit(self, container: str, timeout: float) -> int:
        """The exit status of ``container`` once it exited."""
        deadline = time.monotonic() + timeout
        while True:
            state = json.loads(docker("inspect", "--format", "{{json .State}}", container))
            if state["Status"] in ("exited", "dead"):
                return int(state["ExitCode"])
            self._check_blocks()
            if time.monotonic() > deadline:
                raise AssertionError(f"{container[:12]} still {state['Status']} after {timeout} s")
            time.sleep(0.5)

    def logs(self, container: str) -> str:
        p = subprocess.run(["docker", "logs", container], capture_output=True, text=True)
        return p.stdout + p.stderr

    def down(self) -> None:
        """Remove every container and network of the project (by label), end its blocks."""
        for b in self._blocks:
            b.signal(signal.SIGTERM)
        ids = docker("ps", "-a", "-q", "--filter", f"label={LABEL}={self.name}").split()
        if ids:
            docker("rm", "-f", "-v", *ids, check=False)
        nets = docker("network", "ls", "-q", "--filter", f"label={LABEL}={self.name}").split()
        if nets:
            docker("network", "rm", *nets, check=False)
        for b in self._blocks:
            try:
                b.proc.wait(30)
            except subprocess.TimeoutExpired:
                b.signal(signal.SIGKILL)
                b.proc.wait()


class Block:
    """A shell block running in a process group of its own; its last output lines are kept
    (read by a thread, so that a full pipe never blocks it)."""

    def __init__(self, text: str, cwd: Path, env: dict[str, str]) -> None:
        self.text = text
        self.proc = subprocess.Popen(
            ["bash", "-euo", "pipefail", "-c", text], cwd=cwd, env=env,
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, start_new_session=True,
        )  # fmt: skip
        self._lines: list[str] = []
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._lines.append(line)
            del self._lines[:-300]

    @property
    def output(self) -> str:
        return "".join(self._lines)

    def signal(self, sig: int) -> None:
        if self.proc.poll() is None:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.proc.pid, sig)


class Watcher:
    """A zenoh client on a router's published port that timestamps every event of a world
    (monotonic clock, the same one the test reads) and keeps the newest state, from a thread
    of its own."""

    def __init__(self, endpoint: str, world: str, user: str | None = None,
                 password: str | None = None) -> None:  # fmt: skip
        self.t = open_transport(
            ZenohOptions(mode="client", connect=(endpoint,), user=user, password=password,
                         give_up=60.0), "agent",
        )  # fmt: skip
        self._events = self.t.subscribe(keys.events_key(world), capacity=10_000)
        self._states = self.t.subscribe(keys.state_key(world), capacity=8)
        self.events: list[tuple[float, m.Event]] = []
        self.state: m.State | None = None
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.is_set():
            self.t.wait(0.02)
            now = time.monotonic()
            for item in self._events.drain():
                ev = m.decode(item.payload)
                if isinstance(ev, m.Event):
                    with self._lock:
                        self.events.append((now, ev))
            for item in self._states.drain():
                st = m.decode(item.payload)
                if isinstance(st, m.State) and not st.tile:
                    with self._lock:
                        self.state = st

    def first(self, kind: str, agent: str = "", after: float = 0.0) -> float | None:
        """When the first ``kind`` event about ``agent`` after ``after`` arrived."""
        with self._lock:
            for t, ev in self.events:
                if t >= after and ev.kind == kind and (not agent or ev.agent == agent):
                    return t
        return None

    def positions(self) -> dict[str, tuple[float, float]]:
        with self._lock:
            st = self.state
        if st is None:
            return {}
        return {i: (float(p[0]), float(p[1])) for i, p in zip(st.ids, st.positions, strict=True)}

    def close(self) -> None:
        self._stop.set()
        self._thread.join(5)
        self.t.close()


def wait_until(cond: Callable[[], bool], timeout: float, what: str) -> None:
    """Poll ``cond`` (every 50 ms) until true; AssertionError after ``timeout`` [s]."""
    deadline = time.monotonic() + timeout
    while not cond():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out after {timeout:g} s waiting for {what}")
        time.sleep(0.05)
