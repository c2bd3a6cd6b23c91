"""``swarm bench scale``: the runtime at 100, 300 and 1000 agents, as a user runs it.

For each N in ``--agents`` a scenario is written (``N.toml`` and its map in a temporary
folder): N agents on a square grid 2.5 m apart (eight neighbours within the 4 m neighbour
radius: the same density at every N, on a map that grows with N), all driving the same way at
0.3 m/s so that the crowd keeps its density and nobody arrives during the measurement. It runs
through ``swarm run`` in realtime at ``--rate`` Hz (``python -m swarm run ... --wall-limit``):
the world process plus, up to ``--single-max`` agents, one ``swarm agent`` process per agent,
beyond that ``swarm agent-host`` processes of ``--host-size`` agents each. ``--warmup``
seconds after the clock started, the benchmark samples ``/proc`` for ``--seconds`` seconds.

Per run (``runs`` in the JSON):

* ``ticks_answered_fraction``: commands answering the tick then current, over the ticks each
  agent was running (the world's count, whole run from the clock's start);
* ``latency_p50_ms`` / ``latency_p99_ms``: the world's, from broadcasting tick k to receiving a
  command for tick k (whole run);
* ``bytes_in_per_agent_tick`` / ``msgs_in_per_agent_tick``: state received by each agent
  (what its own subscriptions got: its tiles; in a host, what it would have received alone)
  over the ticks it was running, from its ``swarm-agent-stats`` line;
* ``agent_cpu_pct_median`` [% of one core] and ``agent_pss_mib_median`` [MiB] per agent over the
  window (a host's CPU and PSS divided among its agents); ``world_cpu_pct``;
* ``agent_tick_cpu_ms``: what an agent's own thread spends per answered tick in the running
  system [ms of CPU, median over the agents], in ``total`` and in parts (``receive``,
  ``control``, ``send``, ``other``: :class:`swarm.agent.report.TickCpu`); Zenoh's threads are
  not in it;
* ``startup_s``: from the world's start to its clock's start (every agent spawned and
  answered), the launcher's pacing included;
* ``lost``: agents the world declared lost (``lost_reasons``: how many for each reason);
  ``link_flaps``: tokens that went while the world was
  starved and came back within its ``overload_grace`` (a link reopened, not a loss:
  ``docs/runtime.md``, "Late or gone").

First, unless ``--no-agent-cost``, the cost of one agent process alone (``agent`` in the JSON,
:mod:`swarm.bench.agent_cost`): CPU and wall time from ``swarm agent`` to its first command,
its PSS then, and its CPU per tick with 10 neighbours.

Prints a table and writes JSON (``--json``). Linux only (``/proc``). One run per N: read the
figures as a trend on a shared machine.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from swarm.core.errors import EXIT_OK, InputError

__all__ = ["main", "register", "run_one", "write_scenario"]

SPACING = 2.5  # [m] between neighbours of the grid
SPEED = 0.3  # [m/s]
TRAVEL = 40.0  # [m] each goal lies this far ahead
MARGIN = 4.0  # [m] free border around the crowd
RESOLUTION = 0.5  # [m/cell] of the generated map
_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def register(subparsers: Any) -> None:
    """Add ``bench scale``."""
    p = subparsers.add_parser(
        "scale",
        help="the runtime at 100, 300, 1000 agents: ticks answered, latency, bytes, CPU, PSS",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--agents", default="100,300,1000", help="agent counts, comma-separated")
    p.add_argument("--rate", type=float, default=20.0, help="state broadcasts per second [Hz]")
    p.add_argument("--seconds", type=float, default=20.0, help="measurement window [s, wall]")
    p.add_argument("--warmup", type=float, default=5.0, help="after the clock started [s]")
    p.add_argument(
        "--single-max", type=int, default=100, help="up to N agents: one process per agent (100)"
    )
    p.add_argument("--host-size", type=int, default=100, help="agents per host beyond that (100)")
    p.add_argument(
        "--no-agent-cost",
        action="store_true",
        help="skip the one-agent figures (CPU to the first command, PSS, CPU per tick)",
    )
    p.add_argument(
        "--scenario",
        action="append",
        default=[],
        metavar="FILE",
        help="instead of --agents: run this scenario (repeatable) in realtime to its end, one "
        "process per agent up to --single-max, and add its outcome (arrived, contacts)",
    )
    p.add_argument("--json", default="runs/bench-scale.json", help="write the results here")
    p.set_defaults(func=main)


def write_scenario(folder: Path, n: int, rate: float) -> Path:
    """The scenario of ``n`` agents (module docstring) and its map, in ``folder``."""
    from PIL import Image

    side = math.ceil(math.sqrt(n))
    rows = math.ceil(n / side)
    width = 2 * MARGIN + (side - 1) * SPACING + TRAVEL
    height = 2 * MARGIN + (rows - 1) * SPACING
    w, h = math.ceil(width / RESOLUTION), math.ceil(height / RESOLUTION)
    img = np.full((h, w), 255, dtype=np.uint8)
    img[0, :] = img[-1, :] = 0
    img[:, 0] = img[:, -1] = 0
    Image.fromarray(img).save(folder / f"hall{n}.png")
    lines = [
        f'name = "scale-{n}"',
        f'[map]\nfile = "hall{n}.png"\nresolution = {RESOLUTION}',
        f'[world]\ndt = 0.01\nrate = {rate:g}\ntime_limit = 3600\nmode = "realtime"',
    ]
    for k in range(n):
        row, col = divmod(k, side)
        x, y = MARGIN + col * SPACING, MARGIN + row * SPACING
        lines.append(f'[[agents]]\nid = "s{k + 1}"\nstart = [{x:.3f}, {y:.3f}]\n'
                     f'goal = [{x + TRAVEL - 1.0:.3f}, {y:.3f}]\nmax_speed = {SPEED}')  # fmt: skip
    path = folder / f"scale{n}.toml"
    path.write_text("\n".join(lines) + "\n")
    return path


def _children(pid: int) -> list[tuple[int, str]]:
    """``(pid, command line)`` of the child processes of ``pid``."""
    out = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            stat = (d / "stat").read_text()
            if int(stat.rsplit(")", 1)[1].split()[1]) != pid:
                continue
            cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except (OSError, ValueError, IndexError):
            continue
        out.append((int(d.name), cmd))
    return out


def _cpu(pid: int) -> float | None:
    try:
        f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    except OSError:
        return None
    return (int(f[11]) + int(f[12])) / _TICK


def _pss_mib(pid: int) -> float | None:
    try:
        for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines():
            if line.startswith("Pss:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        return None
    return None


def _hosted(cmd: str) -> int:
    """How many agents the process of command line ``cmd`` drives."""
    if " agent-host " not in cmd:
        return 1
    ids = cmd.split(" --agents ", 1)[1].split()[0]
    return len(ids.split(","))


def _tick_cpu(stats: list[dict[str, Any]]) -> dict[str, float] | None:
    """The median over the agents of their own thread's CPU per answered tick [ms], in total
    and per part (``cpu_ms`` of their stats lines: :class:`swarm.agent.report.TickCpu`)."""
    per = [s["cpu_ms"] for s in stats if s.get("cpu_ms")]
    if not per:
        return None
    return {k: round(float(np.median([p[k] for p in per])), 3) for k in per[0]}


def _reasons(report: dict[str, Any], status: str) -> dict[str, int]:
    """How many agents of ``status`` ended for each reason (the report's, as given)."""
    out: dict[str, int] = {}
    for a in report.get("agents", []):
        if a.get("status") == status:
            why = str(a.get("reason") or "")
            out[why] = out.get(why, 0) + 1
    return out


def run_one(
    n: int, *, rate: float, seconds: float, warmup: float, single_max: int, host_size: int
) -> dict[str, Any]:
    """One run with ``n`` agents on the generated grid (module docstring); the result row."""
    k = 1 if n <= single_max else host_size
    with tempfile.TemporaryDirectory(prefix="swarm-scale-") as tmp:
        folder = Path(tmp)
        scenario = write_scenario(folder, n, rate)
        limit = ["--wall-limit", str(warmup + seconds)]
        return _measure(scenario, folder / "run", n, k, rate=rate, seconds=seconds,
                        warmup=warmup, extra_args=limit)  # fmt: skip


def run_scenario_file(
    path: Path, *, seconds: float, warmup: float, single_max: int, host_size: int
) -> dict[str, Any]:
    """The scenario ``path`` in realtime to its end (its own rate); the result row with its
    outcome: ``arrived``, ``contacts`` (agent-agent and agent-obstacle), ``makespan_s``."""
    from swarm.scenario.loader import load_scenario

    sc = load_scenario(path)
    n = len(sc.agents)
    k = 1 if n <= single_max else host_size
    with tempfile.TemporaryDirectory(prefix="swarm-scale-") as tmp:
        row = _measure(path, Path(tmp) / "run", n, k, rate=float(sc.world.rate), seconds=seconds,
                       warmup=warmup, extra_args=["--mode", "realtime"])  # fmt: skip
    row["scenario"] = sc.name
    return row


def _measure(
    scenario: Path,
    out: Path,
    n: int,
    k: int,
    *,
    rate: float,
    seconds: float,
    warmup: float,
    extra_args: list[str],
) -> dict[str, Any]:
    """Run ``scenario`` with ``swarm run`` into ``out``, sample /proc for ``seconds`` from
    ``warmup`` after its clock started; the result row."""
    argv = [sys.executable, "-m", "swarm", "run", str(scenario), "--out", str(out),
            "--agents-per-process", str(k), *extra_args, "--no-progress"]  # fmt: skip
    launcher = subprocess.Popen(argv, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                                text=True)  # fmt: skip
    try:
        assert launcher.stderr is not None
        started = None
        for line in launcher.stderr:
            if "start-up:" in line:
                started = time.monotonic()
                break
        if started is None:
            raise RuntimeError(f"the run of {n} agents did not start (exit "
                               f"{launcher.wait()})")  # fmt: skip
        time.sleep(max(0.0, started + warmup - time.monotonic()))
        procs = _children(launcher.pid)
        cpu0 = {pid: _cpu(pid) for pid, _ in procs}
        t0 = time.monotonic()
        time.sleep(seconds * 0.9)
        wall = time.monotonic() - t0
        cpu1 = {pid: _cpu(pid) for pid, _ in procs}
        pss = {pid: _pss_mib(pid) for pid, _ in procs}
        launcher_pss = _pss_mib(launcher.pid)
        rest = launcher.stderr.read()
        code = launcher.wait(timeout=600)
    finally:
        if launcher.poll() is None:
            launcher.terminate()
            launcher.wait(timeout=60)
    if code != 0:
        raise RuntimeError(f"swarm run exited {code}: {rest[-2000:]}")
    report = json.loads((out / "report.json").read_text())
    stats = []
    for log in (out / "logs").glob("*.log"):
        for line in log.read_text(errors="replace").splitlines():
            at = line.find("swarm-agent-stats {")
            if at >= 0:  # the agent's last log line (swarm.agent.process.report_exit)
                stats.append(json.loads(line[at:].split(" ", 1)[1]))
    agent_cpu: list[float] = []
    agent_pss: list[float] = []
    world_cpu = world_pss = None
    for pid, cmd in procs:
        c0, c1, p = cpu0.get(pid), cpu1.get(pid), pss.get(pid)
        if c0 is None or c1 is None:
            continue
        pct = 100.0 * (c1 - c0) / wall
        if " world " in cmd:
            world_cpu, world_pss = pct, p
            continue
        per = _hosted(cmd)
        agent_cpu += [pct / per] * per
        if p is not None:
            agent_pss += [p / per] * per
    extra = report.get("extra", {})
    answered = extra.get("ticks_answered", {})
    lat = extra.get("latency_ms", {})
    expected = answered.get("expected") or 0
    msgs = sum(s["msgs"] for s in stats)
    nbytes = sum(s["bytes"] for s in stats)
    coll = report.get("collisions", {})
    return {
        "agents": n,
        "processes": math.ceil(n / k),
        "agents_per_process": k,
        "rate_hz": rate,
        "ticks_answered_fraction": answered.get("fraction"),
        "latency_p50_ms": lat.get("median"),
        "latency_p99_ms": lat.get("p99"),
        "bytes_in_per_agent_tick": nbytes / expected if expected else None,
        "msgs_in_per_agent_tick": msgs / expected if expected else None,
        "agent_cpu_pct_median": float(np.median(agent_cpu)) if agent_cpu else None,
        "agent_cpu_ms_per_tick": float(np.median(agent_cpu)) * 10.0 / rate if agent_cpu else None,
        "agent_tick_cpu_ms": _tick_cpu(stats),
        "agent_pss_mib_median": float(np.median(agent_pss)) if agent_pss else None,
        "agent_pss_mib_total": float(np.sum(agent_pss)) if agent_pss else None,
        "world_cpu_pct": world_cpu,
        "world_pss_mib": world_pss,
        "total_pss_mib": sum(v for v in [*pss.values(), launcher_pss] if v is not None),
        "startup_s": extra.get("startup_s"),
        "arrived_or_driving": sum(a["status"] in ("arrived", "timeout") for a in report["agents"]),
        "lost": report.get("statuses", {}).get("lost", 0),
        "link_flaps": extra.get("link_flaps", 0),
        "lost_reasons": _reasons(report, "lost"),
        "coverage_short_ticks": sum(s["coverage_short"] for s in stats),
        "world_late_ticks": extra.get("world_late_ticks"),
        "world_ticks": extra.get("world_ticks"),
        "arrived": report.get("arrived", 0),
        "contacts": coll.get("agent_agent", 0) + coll.get("agent_obstacle", 0),
        "makespan_s": report.get("makespan"),
        "wall_s": report.get("wall_time"),
        "window_s": round(wall, 1),
        "cores": os.cpu_count(),
    }


def main(args: argparse.Namespace) -> int:
    """``swarm bench scale``: each agent count, the table, the JSON."""
    from rich.console import Console
    from rich.table import Table

    try:
        counts = [int(v) for v in args.agents.split(",") if v.strip()]
    except ValueError:
        raise InputError(f"not a list of integers: {args.agents!r}", field="--agents") from None
    for file in args.scenario:
        if not Path(file).is_file():
            raise InputError("no such scenario file", file=file, field="--scenario")
    if not counts or min(counts) < 1:
        raise InputError("need agent counts >= 1", field="--agents")
    if not (args.rate > 0 and args.seconds > 0 and args.warmup >= 0):
        raise InputError("need --rate, --seconds > 0 and --warmup >= 0", field="--rate/--seconds")
    if args.host_size < 1 or args.single_max < 0:
        raise InputError("need --host-size >= 1, --single-max >= 0", field="--host-size")
    agent: dict[str, Any] = {}
    if not args.no_agent_cost:
        from swarm.bench.agent_cost import startup_cost, tick_cost

        print("bench scale: one agent alone ...", file=sys.stderr, flush=True)
        agent = {"startup": startup_cost(), "tick": tick_cost(rate=args.rate)}
        st, tk = agent["startup"], agent["tick"]
        print(f"one agent: {st['startup_cpu_s_median']:.2f} s CPU "
              f"({st['startup_wall_s_median']:.2f} s wall) to its first command, "
              f"PSS {st['pss_mib_median']:.0f} MiB, private "
              f"{st['private_mib_median']:.0f} MiB; {tk['tick_cpu_ms_median_hot']:.3f} ms CPU per "
              f"tick with {tk['neighbours']} neighbours ({tk['tick_cpu_ms_median_cold']:.3f} ms "
              f"with a tick period between ticks); kernels: {st['backend']}")  # fmt: skip
    runs = []
    for file in args.scenario:
        print(f"bench scale: {file} in realtime ...", file=sys.stderr, flush=True)
        runs.append(run_scenario_file(Path(file), seconds=args.seconds, warmup=args.warmup,
                                      single_max=args.single_max,
                                      host_size=args.host_size))  # fmt: skip
    for n in [] if args.scenario else counts:
        print(f"bench scale: {n} agents ...", file=sys.stderr, flush=True)
        runs.append(run_one(n, rate=args.rate, seconds=args.seconds, warmup=args.warmup,
                            single_max=args.single_max, host_size=args.host_size))  # fmt: skip
    title = "scenarios" if args.scenario else f"at {args.rate:g} Hz"
    table = Table(title=f"scale: realtime {title}, {os.cpu_count()} cores")
    cols = ("agents", "processes", "answered", "lat. p50 [ms]", "p99 [ms]", "bytes/agent/tick",
            "msgs/agent/tick", "agent CPU [%]", "tick CPU [ms]", "agent PSS [MiB]", "world CPU [%]",
            "total PSS [MiB]", "start-up [s]", "lost", "arrived", "contacts")  # fmt: skip
    for col in cols:
        table.add_column(col, justify="right")

    def f(v: Any, nd: int = 1) -> str:
        return "-" if v is None else f"{v:.{nd}f}"

    for r in runs:
        table.add_row(str(r["agents"]), str(r["processes"]), f(r["ticks_answered_fraction"], 3),
                      f(r["latency_p50_ms"]), f(r["latency_p99_ms"]),
                      f(r["bytes_in_per_agent_tick"], 0), f(r["msgs_in_per_agent_tick"]),
                      f(r["agent_cpu_pct_median"], 2),
                      f((r["agent_tick_cpu_ms"] or {}).get("total"), 3),
                      f(r["agent_pss_mib_median"]),
                      f(r["world_cpu_pct"]), f(r["total_pss_mib"], 0), f(r["startup_s"]),
                      str(r["lost"]) + (f" ({r['link_flaps']} back)" if r["link_flaps"] else ""),
                      str(r["arrived"]), str(r["contacts"]))  # fmt: skip
    Console(width=None if sys.stdout.isatty() else 170).print(table)
    path = Path(args.json)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps({"benchmark": "scale", "agent": agent, "runs": runs}, indent=2)
                    + "\n")  # fmt: skip
    print(f"wrote {path}")
    return EXIT_OK
