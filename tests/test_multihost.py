"""Multi-host deployment, emulated: one network namespace per host, joined by a bridge.

Hosts: ``router`` (``swarm router``), ``world`` (``swarm world``, client of the router) and two
agent hosts (``swarm agent --scenario S --slot auto``, clients connecting only by TCP to the
router's address), all with the command lines and environment of ``docker-compose.yml`` (host
names replaced by addresses, the scenario by a small one). The bridge lives in a namespace of
its own, so the test adds nothing to the host's own network: every link, address and nft rule
is inside namespaces it created (addresses in 198.18.0.0/15, the range reserved for benchmarks), and
the host's links, addresses and ruleset are compared before and after.

Then one agent host is cut off with nft (drop everything in its namespace): the world must
mark that agent lost (after about one lease, 2 s: measured and printed, not asserted) and the
other agent must still arrive.

Needs root, ``ip netns`` and ``nft`` (``.ci/run`` installs nftables); skipped otherwise.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numpy as np
import pytest
from conftest import wait_for, write_scenario
from test_compose import compose, service_argv, service_env

pytestmark = pytest.mark.netns

ROOT = Path(__file__).resolve().parents[1]
PYTHON = sys.executable
SUBNET = "198.18.0"  # /24 inside 198.18.0.0/15; only inside namespaces this test creates
HOSTS = {"router": 1, "world": 2, "agent1": 3, "agent2": 4, "watch": 5}
TIMEOUT = 90

TWO = """
[[agents]]
id = "a1"
start = [2.0, 2.0]
goal = [10.0, 2.0]
[[agents]]
id = "a2"
start = [2.0, 8.0]
goal = [20.0, 8.0]
"""

# Prints the world's events and (4 Hz) its state, one JSON object a line, stamped with the
# monotonic clock (one clock for every namespace of this machine).
WATCH = """
import json, sys, time
from swarm.wire import keys
from swarm.wire import messages as m
from swarm.transport.zenoh import ZenohOptions, open_transport
t = open_transport(ZenohOptions(mode="client", connect=(sys.argv[1],)), "agent")
ev = t.subscribe(keys.events_key(sys.argv[2]), capacity=1024)
st = t.subscribe(keys.state_key(sys.argv[2]), capacity=4)
print(json.dumps({"t": time.monotonic(), "kind": "ready", "agent": ""}), flush=True)
last = 0.0
try:
    while True:
        t.wait(0.05)
        now = time.monotonic()
        for item in ev.drain():
            e = m.decode(item.payload)
            print(json.dumps({"t": now, "kind": e.kind, "agent": e.agent}), flush=True)
        for item in st.drain():
            if now - last >= 0.25:
                s = m.decode(item.payload)
                last = now
                pos = {i: [float(v) for v in s.positions[k]] for k, i in enumerate(s.ids)}
                print(json.dumps({"t": now, "kind": "state", "pos": pos}), flush=True)
finally:
    t.close()
"""


def _run(*cmd: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(cmd, capture_output=True, text=True, check=check, timeout=30)


def _host_network() -> tuple[str, str, str]:
    """The host's own links, addresses and nft ruleset (to check they are untouched)."""
    # Link names and addresses (not their counters or queueing state, which other users of
    # the machine may change meanwhile).
    links = " ".join(sorted(line.split(":")[1].strip() for line in
                            _run("ip", "-o", "link", "show").stdout.splitlines()))  # fmt: skip
    addrs = _run("ip", "-o", "addr", "show").stdout
    rules = _run("nft", "list", "ruleset").stdout
    return links, addrs, rules


def _skip_reason() -> str | None:
    if os.geteuid() != 0:
        return "needs root (network namespaces)"
    if shutil.which("ip") is None:
        return "needs iproute2 (`ip netns`)"
    if shutil.which("nft") is None:
        return "needs nftables (`nft`); .ci/run installs it"
    probe = f"dsprobe{os.getpid()}"
    made = _run("ip", "netns", "add", probe, check=False)
    if made.returncode != 0:
        return f"`ip netns add` failed: {made.stderr.strip()}"
    _run("ip", "netns", "del", probe, check=False)
    return None


class Lab:
    """Namespaces (``<tag>-<host>``), one bridge namespace, and the processes started in them.

    :meth:`teardown` ends every process by its pid (SIGTERM, then SIGKILL), then any other
    process still inside one of the namespaces (by pid, from ``ip netns pids``), then deletes
    the namespaces, which removes their links, the bridge and the nft rules with them."""

    def __init__(self) -> None:
        self.tag = f"ds{uuid.uuid4().hex[:6]}"
        self.spaces: list[str] = []
        self.procs: list[subprocess.Popen[str]] = []
        self.logs: dict[int, list[str]] = {}

    def ns(self, host: str) -> str:
        return f"{self.tag}-{host}"

    def ip(self, host: str) -> str:
        return f"{SUBNET}.{HOSTS[host]}"

    def build(self) -> None:
        switch = self.ns("switch")
        _run("ip", "netns", "add", switch)
        self.spaces.append(switch)
        _run("ip", "-n", switch, "link", "add", "br0", "type", "bridge")
        _run("ip", "-n", switch, "link", "set", "br0", "up")
        for host in HOSTS:
            space = self.ns(host)
            _run("ip", "netns", "add", space)
            self.spaces.append(space)
            port = f"p{HOSTS[host]}"
            # Both ends are created directly inside their namespaces: nothing on the host.
            _run("ip", "link", "add", "eth0", "netns", space, "type", "veth",
                 "peer", "name", port, "netns", switch)  # fmt: skip
            _run("ip", "-n", switch, "link", "set", port, "master", "br0")
            _run("ip", "-n", switch, "link", "set", port, "up")
            _run("ip", "-n", space, "link", "set", "lo", "up")
            _run("ip", "-n", space, "addr", "add", f"{self.ip(host)}/24", "dev", "eth0")
            _run("ip", "-n", space, "link", "set", "eth0", "up")

    def start(
        self,
        host: str,
        argv: list[str],
        env: dict[str, str],
        lines: list[dict[str, Any]] | None = None,
    ) -> subprocess.Popen[str]:
        """Run ``argv`` (``swarm ...`` or ``python -m ...``) inside ``host``'s namespace.

        Its pipes are read all along (a full pipe would stop the process mid-run): stderr and
        other output into :meth:`err`, JSON lines on stdout into ``lines`` when given."""
        if argv[0] == "swarm":
            argv = [PYTHON, "-m", "swarm", *argv[1:]]
        elif argv[0] == "python":
            argv = [PYTHON, *argv[1:]]
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", **env}
        proc = subprocess.Popen(
            ["ip", "netns", "exec", self.ns(host), *argv],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
            env=full_env, start_new_session=True,
        )  # fmt: skip
        self.procs.append(proc)
        log = self.logs.setdefault(proc.pid, [])
        threading.Thread(target=_drain, args=(proc.stderr, log), daemon=True).start()
        threading.Thread(target=_drain, args=(proc.stdout, log, lines), daemon=True).start()
        return proc

    def err(self, proc: subprocess.Popen[str]) -> str:
        """What ``proc`` printed so far that is not a JSON line (its log, mostly)."""
        return "".join(list(self.logs.get(proc.pid, []))[-200:])

    def cut(self, host: str) -> None:
        """Drop every packet into and out of ``host`` (nft, inside its namespace)."""
        rules = (
            "table inet cut {\n"
            "  chain in { type filter hook input priority -300; policy drop; }\n"
            "  chain out { type filter hook output priority -300; policy drop; }\n"
            "}\n"
        )
        subprocess.run(["ip", "netns", "exec", self.ns(host), "nft", "-f", "-"],
                       input=rules, text=True, check=True, timeout=30)  # fmt: skip

    def teardown(self) -> None:
        for p in self.procs:
            if p.poll() is None:
                os.kill(p.pid, signal.SIGTERM)
        deadline = time.monotonic() + 5
        for p in self.procs:
            try:
                p.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.kill(p.pid, signal.SIGKILL)
                p.wait()
        for space in self.spaces:
            left = _run("ip", "netns", "pids", space, check=False).stdout.split()
            for pid in left:
                os.kill(int(pid), signal.SIGKILL)
        for space in reversed(self.spaces):
            _run("ip", "netns", "del", space, check=False)


@pytest.fixture
def lab() -> Iterator[Lab]:
    reason = _skip_reason()
    if reason:
        pytest.skip(reason)
    before = _host_network()
    lab = Lab()
    try:
        lab.build()
        yield lab
    finally:
        lab.teardown()
        mine = [s for s in _run("ip", "netns", "list").stdout.split() if s.startswith(lab.tag)]
        assert not mine, f"namespaces left behind: {mine}"
    assert _host_network() == before, "the host's own network configuration changed"


def _drain(pipe: IO[str] | None, log: list[str], lines: list[dict[str, Any]] | None = None) -> None:
    if pipe is None:
        return
    for line in pipe:
        if lines is not None and line.startswith("{"):
            lines.append(json.loads(line))
        else:
            log.append(line)


def _end_world(world: subprocess.Popen[str]) -> None:
    if world.poll() is None:
        os.kill(world.pid, signal.SIGTERM)
        world.wait(30)


def _watch(lab: Lab, router_ep: str, name: str) -> list[dict[str, Any]]:
    """Start the watcher on its own host and wait until it subscribed: what it prints (events
    and a few states) goes into the list returned. Started before the world and the agents so
    that it sees every event from the first."""
    seen: list[dict[str, Any]] = []
    watch = lab.start("watch", ["python", "-c", WATCH, router_ep, name], {}, lines=seen)
    wait_for(lambda: any(e["kind"] == "ready" for e in list(seen)) or watch.poll() is not None,
             TIMEOUT, "the watcher subscribed")  # fmt: skip
    assert watch.poll() is None, lab.err(watch)
    return seen


def test_router_world_agents_on_separate_hosts(tmp_path: Path, lab: Lab) -> None:
    services = compose()["services"]
    router_ep = f"tcp/{lab.ip('router')}:7447"

    def env_of(svc: str) -> dict[str, str]:
        env = service_env(services[svc])
        env["SWARM_CONNECT"] = env["SWARM_CONNECT"].replace("router", lab.ip("router"))
        return env

    def argv_of(svc: str, **replace: str) -> list[str]:
        argv = service_argv(services[svc])
        for opt, value in replace.items():
            argv[argv.index(opt) + 1] = value
        return argv

    scenario = write_scenario(tmp_path / "two.toml", TWO, time_limit=60, mode="realtime")
    out = tmp_path / "run"
    name = env_of("world")["SWARM_NAME"]
    lab.start("router", service_argv(services["router"]), {})
    seen = _watch(lab, router_ep, name)
    world = lab.start("world", argv_of("world", **{"--scenario": str(scenario),
                                                  "--out": str(out)}), env_of("world"))  # fmt: skip
    agents = {}
    for host, aid in (("agent1", "a1"), ("agent2", "a2")):
        # Pinned slots (compose uses auto) so that the test knows which agent it cuts off.
        argv = argv_of("agent", **{"--scenario": str(scenario), "--slot": aid})
        agents[aid] = lab.start(host, argv, env_of("agent"))

    def spawned(aid: str) -> bool:
        return any(e["kind"] == "spawned" and e["agent"] == aid for e in list(seen))

    def moved(aid: str, start: tuple[float, float]) -> bool:
        for e in reversed(list(seen)):
            if e["kind"] == "state" and aid in e["pos"]:
                x, y = e["pos"][aid]
                return bool(abs(x - start[0]) + abs(y - start[1]) > 0.5)
        return False

    wait_for(lambda: spawned("a1") and spawned("a2"), TIMEOUT, "both agents spawned via router")
    wait_for(lambda: moved("a2", (2.0, 8.0)), TIMEOUT, "agent a2 driving")
    lab.cut("agent2")
    cut_at = time.monotonic()

    def lost_event() -> dict[str, Any] | None:
        return next((e for e in list(seen) if e["kind"] == "lost" and e["agent"] == "a2"), None)

    deadline = time.monotonic() + 30
    while lost_event() is None and time.monotonic() < deadline and world.poll() is None:
        time.sleep(0.05)
    event = lost_event()
    if event is None:
        kinds = [(round(e["t"] - cut_at, 2), e["kind"], e.get("agent")) for e in seen
                 if e["kind"] != "state"]  # fmt: skip
        states = [e for e in seen if e["kind"] == "state"][-2:]
        _end_world(world)
        pytest.fail(f"no lost event for a2 within 30 s of the cut; events {kinds}; "
                    f"last states {states}; world stderr: {lab.err(world)}")  # fmt: skip
    detect = event["t"] - cut_at
    assert agents["a1"].wait(TIMEOUT) == 0, lab.err(agents["a1"])
    assert world.wait(TIMEOUT) == 0, lab.err(world)
    rep = json.loads((out / "report.json").read_text())
    status = {a["id"]: a["status"] for a in rep["agents"]}
    assert status == {"a1": "arrived", "a2": "lost"}, status
    print(f"\nnetns: cut-off agent marked lost {detect:.2f} s after the cut (lease 2 s)")


DOORS = """name = "edit_doors"
[map]
file = "{root}/maps/two_doors.png"
resolution = 0.1
[world]
time_limit = 90
mode = "realtime"
[[groups]]
kind = "line"
count = 3
max_speed = 0.5  # door A is 7 m away: 14 s for `swarm edit` to start and close it, under load
starts = [[1.5, 1.5], [1.5, 4.5]]
goals = [[13.5, 1.5], [13.5, 4.5]]
"""


def test_swarm_edit_from_another_host_makes_remote_agents_replan(tmp_path: Path, lab: Lab) -> None:
    """``swarm edit`` on one host closes a door in front of agents on another host, whose world
    runs on a third: the agents replan through the other door and arrive; bad edits exit 2."""
    router_ep = f"tcp/{lab.ip('router')}:7447"
    client = ["--mode", "client", "--connect", router_ep]
    scenario = tmp_path / "doors.toml"
    scenario.write_text(DOORS.format(root=ROOT))
    out = tmp_path / "run"
    lab.start("router", ["swarm", "router", "--listen", "tcp/0.0.0.0:7447"], {})
    seen = _watch(lab, router_ep, "edits")
    world = lab.start("world", ["swarm", "world", "--scenario", str(scenario), "--name", "edits",
                                "--out", str(out), *client], {})  # fmt: skip
    agent_argv = ["swarm", "agent", "--scenario", str(scenario), "--name", "edits", *client]
    agents = [lab.start("agent1", [*agent_argv, "--slot", aid], {}) for aid in ("a1", "a2", "a3")]
    wait_for(
        lambda: sum(e["kind"] == "spawned" for e in list(seen)) == 3 or world.poll() is not None,
        TIMEOUT,
        "three agents spawned on the agent host",
    )
    assert world.poll() is None, lab.err(world)

    def edit(*args: str) -> subprocess.CompletedProcess[str]:
        return subprocess.run(["ip", "netns", "exec", lab.ns("watch"), PYTHON, "-m", "swarm",
                               "edit", "--name", "edits", *client, *args], capture_output=True,
                              text=True, timeout=60, cwd=ROOT)  # fmt: skip

    done = edit("--add", "8.2,2.0,8.4,3.2")  # door A closes
    assert done.returncode == 0 and "map version 1" in done.stdout, done.stdout + done.stderr
    outside = edit("--add", "20,0,30,1")
    assert outside.returncode == 2 and "outside the map" in outside.stderr, outside.stderr
    malformed = edit("--add", "1,2,3")
    assert malformed.returncode == 2 and "X0,Y0,X1,Y1" in malformed.stderr, malformed.stderr
    for p in agents:
        assert p.wait(TIMEOUT) == 0, lab.err(p)
    _end_world(world)
    rep = json.loads((out / "report.json").read_text())
    assert {a["status"] for a in rep["agents"]} == {"arrived"}, rep["agents"]
    assert all(a["replans"] >= 1 for a in rep["agents"]), rep["agents"]
    assert rep["collisions"] == {"agent_agent": 0, "agent_obstacle": 0, "agent_mover": 0}
    assert rep["extra"]["map_version"] == 1
    for aid, path in rep["extra"]["planned_paths"].items():
        pts = np.array(path)
        assert not np.any((pts[:, 1] > 1.9) & (pts[:, 1] < 3.3) & (abs(pts[:, 0] - 8.3) < 0.5)), aid
