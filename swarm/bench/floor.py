"""swarm bench floor: what N Python processes over Zenoh cost before any control, on this machine.

The floor under ``swarm bench scale``'s one process per agent: for each N in --processes, N
bare processes each open a session of the project's Zenoh transport
(:func:`swarm.transport.zenoh.open_transport`, as an agent does), subscribe to a key of their
own and, every tick, wake on the state the parent publishes to them (--bytes of payload, like a
neighbourhood message), decode it (msgpack), spin --work-ms of CPU (0: no control at all) or,
with --agent-tick, run one real agent tick (an agent with 10 neighbours on an in-process bus,
:class:`swarm.bench.agent_cost.TickDriver`), and publish an answer of a command's size. The
parent plays the world: it publishes to every process at --rate Hz and counts the answers that
come back before its next tick.

Per N (runs in the JSON): answered_fraction, the processes' CPU over the --seconds window
(cores, /proc) and per process tick [ms]: in total, on the main thread (Python), and on
Zenoh's own threads; the parent's CPU; the median CPU of one tick's work as it ran there
(``work_cpu_ms_median``; with --agent-tick, against ``swarm bench scale``'s one-agent "hot"
figure, what the running system does to the same Python). With --work-ms 0 it is what one
process per agent costs at that rate whatever the controller: 100 processes at 20 Hz on two
cores need ``100 x 20 x (floor + tick)`` of CPU (``docs/results.md``, "Scale").

Linux only (/proc). Prints a table and writes JSON (--json). Every child is ended by its pid.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from swarm.core.errors import InputError

__all__ = ["register", "run_floor"]

_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100
_ZENOH_THREADS = ("net-", "rx-", "tx-", "app-", "acc-")
_WARMUP = 2.0  # [s] of ticks before the window


def register(subparsers: Any) -> None:
    """Add ``bench floor``."""
    p = subparsers.add_parser(
        "floor",
        help="the CPU of N bare Python processes over Zenoh at a rate: the floor under one "
        "process per agent",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--processes", default="10,100", help="process counts, comma-separated")
    p.add_argument("--rate", type=float, default=20.0, help="ticks per second [Hz]")
    p.add_argument("--seconds", type=float, default=15.0, help="measurement window [s, wall]")
    p.add_argument("--bytes", type=int, default=2000, help="payload each process receives a tick")
    p.add_argument("--work-ms", type=float, default=0.0, help="CPU each process spins a tick [ms]")
    p.add_argument("--agent-tick", action="store_true",
                   help="each process runs one real agent tick a tick (not a spin)")  # fmt: skip
    p.add_argument("--json", default="runs/bench-floor.json", help="write the results here")
    p.set_defaults(func=main)


_ROLES = ("main", "zenoh", "other")


def _threads(pid: int) -> dict[str, float] | None:
    """CPU [s] of the threads of ``pid`` by role: ``main``, ``zenoh`` (its runtime's
    threads), ``other`` (Python threads: the pumps); ``None`` once it is gone."""
    out = dict.fromkeys(_ROLES, 0.0)
    try:
        tids = os.listdir(f"/proc/{pid}/task")
    except OSError:
        return None
    for tid in tids:
        try:
            name = Path(f"/proc/{pid}/task/{tid}/comm").read_text().strip()
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue  # a thread that ended meanwhile
        cpu = (int(stat[11]) + int(stat[12])) / _TICK
        role = (
            "main" if tid == str(pid) else "zenoh" if name.startswith(_ZENOH_THREADS) else "other"
        )
        out[role] += cpu
    return out


def child(endpoint: str, prefix: str, index: int, work_ms: float, agent_tick: bool = False) -> int:
    """One bare process: answer every state on ``prefix/in/index`` until ``prefix/end``; the
    answer carries the CPU [s] of this tick's work."""
    import msgpack

    from swarm.transport.zenoh import ZenohOptions, open_transport

    parent = os.getppid()
    driver = None
    if agent_tick:
        from swarm.bench.agent_cost import TickDriver

        driver = TickDriver()
        for k in range(1, 51):  # its first ticks (warm-up) are not what a tick costs
            driver.drive(k)
    t = open_transport(ZenohOptions(connect=(endpoint,)), "agent")
    try:
        inbox = t.subscribe(f"{prefix}/in/{index}", 4)
        end = t.subscribe(f"{prefix}/end", 4)
        out = f"{prefix}/cmd/{index}"
        t.publish(out, msgpack.packb([-1, 0.0, 0.0, "ready"]))
        while not end.drain() and os.getppid() == parent:
            t.wait(0.5)
            items = inbox.drain()
            if not items:
                continue
            tick, _blob = msgpack.unpackb(items[-1].payload)
            if tick < 0:  # the parent asks again who is ready
                t.publish(out, msgpack.packb([-1, 0.0, 0.0, "ready"]))
                continue
            c0 = time.thread_time()
            if driver is not None:  # the agent's poll (the world's resent messages apart)
                spent = driver.drive(100 + tick)
            else:
                until = c0 + work_ms / 1e3
                while time.thread_time() < until:
                    pass
                spent = time.thread_time() - c0
            t.publish(out, msgpack.packb([tick, 0.1, 0.2, "running", "", spent]))
    finally:
        t.close()
        if driver is not None:
            driver.close()
    return 0


def run_floor(
    n: int, *, rate: float, seconds: float, nbytes: int, work_ms: float, agent_tick: bool = False
) -> dict[str, Any]:
    """One run with ``n`` bare processes (module docstring); the result row."""
    import msgpack

    from swarm.runtime.launcher import end_processes, free_port
    from swarm.transport.zenoh import ZenohOptions, open_transport

    endpoint = f"tcp/127.0.0.1:{free_port()}"
    prefix = f"floor/{os.getpid()}"
    t = open_transport(ZenohOptions(listen=(endpoint,)), "world")
    cmds = t.subscribe(f"{prefix}/cmd/*", 100_000)
    args = [sys.executable, "-m", "swarm.bench.floor", endpoint, prefix]
    procs: list[subprocess.Popen[bytes]] = []
    try:
        tail = [str(work_ms), "tick" if agent_tick else "spin"]
        procs = [subprocess.Popen([*args, str(i), *tail]) for i in range(n)]
        ready: set[int] = set()
        deadline = time.monotonic() + 60.0 + 0.5 * n
        while len(ready) < n:  # every child subscribed and answering (asked again each second)
            if time.monotonic() > deadline:
                raise RuntimeError(f"bench floor: {n - len(ready)} of {n} processes not ready")
            for i in set(range(n)) - ready:
                t.publish(f"{prefix}/in/{i}", msgpack.packb([-1, b""]))
            t.wait(1.0)
            ready |= {int(x.key.rsplit("/", 1)[1]) for x in cmds.drain()}
        blob = os.urandom(nbytes)
        period = 1.0 / rate
        answered = expected = late = ticks = tick = 0
        work: list[float] = []
        start = next_at = time.monotonic()
        cpu0: dict[int, dict[str, float] | None] = {}
        w0 = m0 = 0.0
        window = False
        while True:
            now = time.monotonic()
            if not window and now - start >= _WARMUP:  # the window starts: counts from here
                window, answered, expected, late, ticks = True, 0, 0, 0, 0
                work.clear()
                cpu0 = {p.pid: _threads(p.pid) for p in procs}
                w0, m0 = time.process_time(), now
            if window and now - m0 >= seconds:
                break
            for x in cmds.drain():  # the answers that came before the next tick
                answer = msgpack.unpackb(x.payload)
                if answer[0] == tick and window:
                    answered += 1
                if answer[0] >= 0 and window:
                    work.append(float(answer[5]))
            tick += 1
            ticks += 1
            expected += n
            payload = msgpack.packb([tick, blob])
            for i in range(n):
                t.publish(f"{prefix}/in/{i}", payload)
            next_at += period
            wait = next_at - time.monotonic()
            if wait > 0:
                time.sleep(wait)  # the world's clock: the period, not a wait for a condition
            else:
                late += 1
        wall = time.monotonic() - m0
        cpu1 = {p.pid: _threads(p.pid) for p in procs}
        parent = (time.process_time() - w0) / wall
    finally:
        t.publish(f"{prefix}/end", b"1")  # they end on it; by their pids if they do not
        end_processes(procs, 10.0, terminate=False)
        t.close()
    both: list[tuple[dict[str, float], dict[str, float]]] = []
    for pid, after in cpu1.items():
        before = cpu0.get(pid)
        if before is not None and after is not None:  # a process that died early: left out
            both.append((before, after))
    roles = {r: sum(a[r] - b[r] for b, a in both) for r in _ROLES}
    per_tick = 1e3 / (n * ticks) if ticks else 0.0  # [ms] per process tick, of CPU seconds
    return {
        "processes": n,
        "rate_hz": rate,
        "bytes": nbytes,
        "work_ms": work_ms,
        "agent_tick": agent_tick,
        "work_cpu_ms_median": float(statistics.median(work)) * 1e3 if work else None,
        "answered_fraction": answered / expected if expected else None,
        "parent_late_ticks": late,
        "ticks": ticks,
        "cores": sum(roles.values()) / wall,
        "cpu_ms_per_tick": sum(roles.values()) * per_tick,
        "main_ms_per_tick": roles["main"] * per_tick,
        "zenoh_ms_per_tick": roles["zenoh"] * per_tick,
        "other_ms_per_tick": roles["other"] * per_tick,
        "parent_cores": parent,
    }


def main(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    try:
        counts = [int(x) for x in str(args.processes).split(",") if x.strip()]
    except ValueError:
        raise InputError(f"not a list of integers: {args.processes!r}", field="--processes",
                         fix="e.g. --processes 10,100") from None  # fmt: skip
    if not counts or min(counts) < 1:
        raise InputError("need process counts >= 1", field="--processes")
    if not (args.rate > 0 and args.seconds > 0 and args.bytes >= 0 and args.work_ms >= 0):
        raise InputError("need --rate, --seconds > 0 and --bytes, --work-ms >= 0",
                         field="--rate/--seconds/--bytes/--work-ms")  # fmt: skip
    if args.agent_tick and args.work_ms > 0:
        raise InputError("--agent-tick is the work: no --work-ms with it", field="--work-ms")
    runs = []
    for n in counts:
        print(f"bench floor: {n} processes ...", file=sys.stderr, flush=True)
        runs.append(run_floor(n, rate=args.rate, seconds=args.seconds, nbytes=args.bytes,
                              work_ms=args.work_ms, agent_tick=args.agent_tick))  # fmt: skip
    what = "one agent tick" if args.agent_tick else f"{args.work_ms:g} ms"
    table = Table(title=f"floor: bare processes over Zenoh at {args.rate:g} Hz, {args.bytes} B in, "
                  f"{what} of work, {os.cpu_count()} cores")  # fmt: skip
    cols = ("processes", "answered", "cores", "CPU / tick [ms]", "main thread", "Zenoh threads",
            "other threads", "work / tick [ms]", "parent [cores]")  # fmt: skip
    for col in cols:
        table.add_column(col, justify="right")
    for r in runs:
        table.add_row(str(r["processes"]), f"{r['answered_fraction']:.3f}", f"{r['cores']:.2f}",
                      f"{r['cpu_ms_per_tick']:.3f}", f"{r['main_ms_per_tick']:.3f}",
                      f"{r['zenoh_ms_per_tick']:.3f}", f"{r['other_ms_per_tick']:.3f}",
                      "-" if r["work_cpu_ms_median"] is None else f"{r['work_cpu_ms_median']:.3f}",
                      f"{r['parent_cores']:.2f}")  # fmt: skip
    Console(width=None if sys.stdout.isatty() else 140).print(table)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"benchmark": "floor", "runs": runs}, indent=2) + "\n")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":  # a child: python -m swarm.bench.floor ENDPOINT PREFIX INDEX WORK KIND
    sys.exit(child(sys.argv[1], sys.argv[2], int(sys.argv[3]), float(sys.argv[4]),
                   sys.argv[5] == "tick"))  # fmt: skip
