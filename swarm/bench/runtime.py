"""``swarm bench runtime``: the distributed runtime's latency and cost per agent process.

For each N in ``--agents`` (10, 25, 50): one world process (``swarm world --map`` on the open
24 m map, realtime clock at ``--rate`` Hz, peer listening on a free loopback port) and N
``swarm agent`` processes (one OS process each, in rows, driving slowly upwards so that none
arrives during the measurement). After every agent has its body (seen in the state
broadcast) and ``--warmup`` seconds more, it measures for ``--seconds``:

* latency [ms] as the world sees it: from broadcasting the state of tick k to receiving an
  agent's command for tick k (the world's own record, ``extra.latency_ms``: median and p99 over
  the whole run, warm-up included; commands answering an older tick are not counted);
* with ``--topology router`` (world and agents as clients of a ``swarm router``), latency [ms]
  as an observer sees it, in the window only: this process subscribes to the state and to
  every command and takes, per command, its arrival minus the arrival of the state tick it
  answers (also commands answering an older tick). In the default ``peer`` star the agents
  talk to the world only and peers do not relay, so an observer cannot see the commands;
* CPU [% of one core] of each agent process over the window (``/proc/<pid>/stat``), and of the
  world;
* resident memory [MiB] of each agent process at the end of the window (``VmRSS``);
* with ``--view on`` (or ``both``: each N without and then with, side by side), a ``swarm view``
  process watches the world during the whole run, with one browser stand-in reading its event
  stream and one that connects and never reads (a stalled browser): the world's latency and CPU
  with and without it, and the view's own CPU.

Prints a table and writes JSON (``--json``). Linux only (``/proc``). Timings on a shared
machine vary; quote medians.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm.core.errors import EXIT_OK, InputError

__all__ = ["main", "register", "run_one"]

ROOT = Path(__file__).resolve().parents[2]
OPEN_MAP = ROOT / "maps" / "open.png"
_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def register(subparsers: Any) -> None:
    """Add ``bench runtime``."""
    p = subparsers.add_parser(
        "runtime",
        help="latency broadcast -> command, CPU and memory per agent process",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--agents", default="10,25,50", metavar="N,N", help="agent counts")
    p.add_argument("--rate", type=float, default=20.0, help="state broadcasts per second [Hz]")
    p.add_argument("--seconds", type=float, default=20.0, help="measurement window [s]")
    p.add_argument("--warmup", type=float, default=3.0, help="wait after every spawn [s]")
    p.add_argument(
        "--topology",
        choices=["peer", "router"],
        default="peer",
        help="peer: agents connect to the world (as `swarm run`); router: all are clients "
        "of a `swarm router` (adds a hop, allows the observer latency)",
    )
    p.add_argument(
        "--view",
        choices=["off", "on", "both"],
        default="off",
        help="a `swarm view` watching the world (with a reading and a stalled browser); "
        "both: every count without and with it, side by side",
    )
    p.add_argument("--json", default="runs/bench-runtime.json", metavar="FILE", help="results")
    p.set_defaults(func=main)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _cpu_seconds(pid: int) -> float:
    """User + system CPU time [s] of process ``pid``."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / _TICK


def _rss_mib(pid: int) -> float:
    """Resident memory [MiB] of process ``pid``."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _slots(n: int) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """Start and goal [m] of ``n`` agents: rows of 10, 2 m apart, each going up 12 m."""
    out = []
    for k in range(n):
        col, row = k % 10, k // 10
        x, y = 2.5 + 2.0 * col, 2.0 + 1.8 * row
        out.append(((x, y), (x, y + 12.0)))
    return out


def _observe(transport: Any, states: Any, cmds: Any, until: float) -> list[float]:
    """Latencies [s]: arrival of each command minus arrival of the state tick it answers,
    until the monotonic time ``until``."""
    from swarm.wire import messages as m

    seen: dict[int, float] = {}
    out: list[float] = []
    states.drain()
    cmds.drain()
    while (now := time.monotonic()) < until:
        transport.wait(min(0.01, until - now))
        now = time.monotonic()
        for item in states.drain():
            st = m.decode(item.payload)
            if isinstance(st, m.State):
                seen.setdefault(st.tick, now)
        for item in cmds.drain():
            cmd = m.decode(item.payload)
            if isinstance(cmd, m.Command) and cmd.tick in seen:
                out.append(now - seen[cmd.tick])
    return out


def _end(procs: list[subprocess.Popen[bytes]]) -> None:
    for p in procs:
        if p.poll() is None:
            os.kill(p.pid, signal.SIGTERM)
    deadline = time.monotonic() + 10
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            os.kill(p.pid, signal.SIGKILL)
            p.wait()


class _Browsers:
    """Stand-ins for two browsers of a ``swarm view`` page: one reads its event stream in a
    thread, one connects and never reads (a stalled tab)."""

    def __init__(self, url: str) -> None:
        import threading
        import urllib.parse

        u = urllib.parse.urlsplit(url)
        self.frames = 0
        self._stop = False
        self._stalled = socket.create_connection((u.hostname or "127.0.0.1", u.port or 80))
        self._stalled.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self._stalled.sendall(b"GET /stream HTTP/1.1\r\nHost: x\r\n\r\n")
        self._reader = threading.Thread(target=self._read, args=(url + "stream",), daemon=True)
        self._reader.start()

    def _read(self, url: str) -> None:
        import urllib.request

        try:
            with urllib.request.urlopen(url, timeout=30) as resp:
                while not self._stop:
                    line = resp.readline()
                    if not line:
                        return
                    if line.startswith(b"data: "):
                        self.frames += 1
        except OSError:
            return

    def close(self) -> None:
        self._stop = True
        self._stalled.close()


def run_one(
    n: int,
    *,
    rate: float,
    seconds: float,
    warmup: float,
    topology: str = "peer",
    view: bool = False,
) -> dict[str, Any]:
    """One measurement with ``n`` agent processes (and a watching ``swarm view`` when
    ``view``); returns the result row."""
    from swarm.transport.zenoh import ZenohOptions, open_transport
    from swarm.wire import keys
    from swarm.wire import messages as m

    if n > 50:
        raise InputError("at most 50 agents fit the rows of the open map", field="--agents")
    port = _free_port()
    ep = f"tcp/127.0.0.1:{port}"
    name = f"bench-{os.getpid()}-{port}"
    py = [sys.executable, "-m", "swarm"]
    procs: list[subprocess.Popen[bytes]] = []
    with tempfile.TemporaryDirectory(prefix="swarm-bench-") as tmp:
        out = Path(tmp) / "run"
        logs = open(Path(tmp) / "log.txt", "wb")  # noqa: SIM115 (closed below)
        transport = None
        if topology == "router":
            world_net = ["--mode", "client", "--connect", ep]
            agent_net = world_net
            options = ZenohOptions(mode="client", connect=(ep,))
        else:
            world_net, agent_net = ["--listen", ep], ["--connect", ep]
            options = ZenohOptions(connect=(ep,))
        try:
            if topology == "router":
                router = subprocess.Popen([*py, "router", "--listen", ep], stdout=subprocess.PIPE,
                                          stderr=logs, cwd=ROOT, text=True)  # fmt: skip
                procs.append(router)  # type: ignore[arg-type]
                assert router.stdout is not None
                while not router.stdout.readline().startswith("swarm router: ready"):
                    if router.poll() is not None:
                        raise RuntimeError("the router did not start")
            world = subprocess.Popen(
                [*py, "world", "--map", str(OPEN_MAP), "--resolution", "0.1", "--name", name,
                 "--clock", "realtime", "--rate", str(rate), *world_net, "--out", str(out),
                 "--controller", "flow"],
                stdout=logs, stderr=logs, cwd=ROOT,
            )  # fmt: skip
            procs.append(world)
            viewer = browsers = None
            if view:
                viewer = subprocess.Popen([*py, "view", "--name", name, *agent_net, "--port", "0"],
                                          stdout=subprocess.PIPE, stderr=logs, cwd=ROOT,
                                          text=True)  # fmt: skip
                procs.append(viewer)  # type: ignore[arg-type]
                assert viewer.stdout is not None
                line = viewer.stdout.readline()
                if not line.startswith("swarm view: http"):
                    raise RuntimeError(f"the view did not start: {line!r}")
                browsers = _Browsers(line.split()[2])
            transport = open_transport(options, "agent")
            states = transport.subscribe(keys.state_key(name), capacity=64)
            cmds = transport.subscribe(keys.cmd_wildcard(name), capacity=100_000)
            agents = []
            for k, (start, goal) in enumerate(_slots(n)):
                argv = [*py, "agent", "--id", f"b{k + 1}", "--start", f"{start[0]},{start[1]}",
                        "--goal", f"{goal[0]},{goal[1]}", "--max-speed", "0.15", "--name", name,
                        *agent_net, "--connect-timeout", "120"]  # fmt: skip
                agents.append(subprocess.Popen(argv, stdout=logs, stderr=logs, cwd=ROOT))
            procs.extend(agents)
            spawned: set[str] = set()
            deadline = time.monotonic() + 180
            while len(spawned) < n:
                for item in states.drain():  # bodies in the world's state broadcast
                    st = m.decode(item.payload)
                    if isinstance(st, m.State):
                        spawned.update(st.ids)
                if time.monotonic() > deadline or world.poll() is not None:
                    logs.flush()
                    tail = (Path(tmp) / "log.txt").read_text(errors="replace")[-2000:]
                    raise RuntimeError(f"only {len(spawned)} of {n} agents spawned; log:\n{tail}")
                transport.wait(0.1)
            time.sleep(warmup)
            pids = [a.pid for a in agents if a.poll() is None]
            watched = [world.pid, *pids] + ([viewer.pid] if viewer is not None else [])
            cpu0 = {p: _cpu_seconds(p) for p in watched}
            frames0 = browsers.frames if browsers is not None else 0
            t0 = time.monotonic()
            observed = _observe(transport, states, cmds, t0 + seconds)
            wall = time.monotonic() - t0
            cpu1 = {p: _cpu_seconds(p) for p in cpu0 if Path(f"/proc/{p}").exists()}
            frames = (browsers.frames - frames0) if browsers is not None else 0
            if browsers is not None:
                browsers.close()
            rss = [_rss_mib(p) for p in pids if p in cpu1]
            transport.publish(keys.control_key(name), m.encode(m.Control("end", "benchmark done")))
            world.wait(60)
            report = json.loads((out / "report.json").read_text())
        finally:
            if transport is not None:
                transport.close()
            _end(procs)
            logs.close()
    agent_cpu = [100.0 * (cpu1[p] - cpu0[p]) / wall for p in pids if p in cpu1]
    lat = report.get("extra", {}).get("latency_ms", {})
    obs = np.array(observed) * 1e3
    return {
        "agents": n,
        "topology": topology,
        "rate_hz": rate,
        "window_s": round(wall, 2),
        "latency_median_ms": lat.get("median"),
        "latency_p99_ms": lat.get("p99"),
        "latency_count": lat.get("count"),
        "observer_latency_median_ms": float(np.median(obs)) if len(obs) else None,
        "observer_latency_p99_ms": float(np.percentile(obs, 99)) if len(obs) else None,
        "observer_commands_per_s": round(len(obs) / wall, 1),
        "agent_cpu_pct_median": float(np.median(agent_cpu)) if agent_cpu else None,
        "agent_cpu_pct_max": float(np.max(agent_cpu)) if agent_cpu else None,
        "agent_rss_mib_median": float(np.median(rss)) if rss else None,
        "world_cpu_pct": 100.0 * (cpu1.get(world.pid, cpu0[world.pid]) - cpu0[world.pid]) / wall,
        "agents_alive": len(agent_cpu),
        "cores": os.cpu_count(),
        "view": view,
        "view_cpu_pct": (100.0 * (cpu1[viewer.pid] - cpu0[viewer.pid]) / wall
                         if viewer is not None and viewer.pid in cpu1 else None),
        "view_frames_per_s": round(frames / wall, 1) if view else None,
    }  # fmt: skip


def main(args: argparse.Namespace) -> int:
    """``swarm bench runtime``: run each agent count, print the table, write the JSON."""
    from rich.console import Console
    from rich.table import Table

    try:
        counts = [int(v) for v in args.agents.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"not a list of integers: {args.agents!r}", field="--agents") from None
    if not counts or min(counts) < 1 or not (args.rate > 0 and args.seconds > 0):
        raise InputError("need agent counts >= 1, rate and seconds > 0", field="--agents")
    rows = []
    from swarm.runtime.progress import Progress

    views = {"off": [False], "on": [True], "both": [False, True]}[args.view]
    with Progress(len(counts) * len(views), "bench runtime", unit="runs") as bar:
        for n in counts:
            for v in views:
                rows.append(run_one(n, rate=args.rate, seconds=args.seconds, warmup=args.warmup,
                                    topology=args.topology, view=v))  # fmt: skip
                bar.advance(note=f"{n} agents{' with a view' if v else ''} done")
    table = Table(title=f"runtime ({args.topology}), realtime at {args.rate:g} Hz, "
                  f"{os.cpu_count()} cores")  # fmt: skip
    cols = ("agents", "world lat. median [ms]", "world p99 [ms]", "observer median [ms]",
            "observer p99 [ms]", "agent CPU median [%]", "agent CPU max [%]",
            "agent RSS [MiB]", "world CPU [%]", "view", "view CPU [%]",
            "view frames/s")  # fmt: skip
    for col in cols:
        table.add_column(col, justify="right")

    def f(v: Any, nd: int = 1) -> str:
        return "-" if v is None else f"{v:.{nd}f}"

    for r in rows:
        table.add_row(str(r["agents"]), f(r["latency_median_ms"], 2), f(r["latency_p99_ms"], 2),
                      f(r["observer_latency_median_ms"], 2), f(r["observer_latency_p99_ms"], 2),
                      f(r["agent_cpu_pct_median"]), f(r["agent_cpu_pct_max"]),
                      f(r["agent_rss_mib_median"]), f(r["world_cpu_pct"]),
                      "on" if r["view"] else "off", f(r["view_cpu_pct"]),
                      f(r["view_frames_per_s"]))  # fmt: skip
    Console(width=None if sys.stdout.isatty() else 160).print(table)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"benchmark": "runtime", "rows": rows}, indent=2) + "\n")
    print(f"wrote {path}")
    return EXIT_OK
