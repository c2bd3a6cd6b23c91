"""``swarm run``: one world process plus one OS process per agent over Zenoh on this host.

The launcher picks a free TCP port on 127.0.0.1 and a unique world name, so concurrent runs
never hear each other. It starts ``python -m swarm world`` (listening on that port, writing the
run folder), connects its own Zenoh session to it, and then follows the world's ``schedule``
events: ``spawn`` starts ``python -m swarm agent`` for that agent (runtime injection, honouring
``spawn_at``), ``fail`` SIGKILLs that agent's process (``fail_at``). In lockstep the world holds
its clock until each of these has happened, so the run stays deterministic; a realtime world
holds it at the start until the agents due then are ready.

Starts are paced (:class:`swarm.runtime.pacing.StartQueue`: a few processes in their start-up
at a time, not a storm) and the start-up time is printed when the clock starts. With
``agents_per_process`` K > 1 the scenario's agents go, in order, K to a ``python -m swarm
agent-host`` process (:mod:`swarm.agent.host`), started when its first agent is due; the host
starts and drops its agents on the world's schedule itself.

Every child is started in its own session and kept in :class:`Children`; whatever happens
(end, Ctrl-C, SIGTERM, an exception in the launcher) every child still running is terminated,
then killed, by its pid. A launcher killed outright (SIGKILL, the OOM killer) runs no code: its
children then get SIGKILL from the kernel (:mod:`swarm.runtime.lifeline`, Linux). Logs of every
child go to ``DIR/logs/<name>.log``.
"""

from __future__ import annotations

import contextlib
import logging
import os
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from types import FrameType
from typing import Any

from swarm.results.report import load_report
from swarm.runtime.lifeline import parent_death_hook
from swarm.runtime.pacing import StartQueue
from swarm.runtime.progress import Progress
from swarm.scenario.spec import AgentSpec, Scenario
from swarm.wire import keys
from swarm.wire import messages as m

__all__ = ["Children", "LaunchOptions", "end_processes", "free_port", "launch"]

log = logging.getLogger(__name__)


def free_port() -> int:
    """A TCP port on 127.0.0.1 that was free a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


@dataclass(frozen=True)
class LaunchOptions:
    """How to launch: ``out`` run folder, ``seed``, optional overrides already applied to the
    scenario except ``controller`` (passed to the world), ``progress`` bar on stderr,
    ``agents_per_process`` (1: one process per agent; K: agent hosts of K), ``wall_limit``
    [s, wall]: end the run that long after its clock started (``None``: at its end)."""

    out: Path
    seed: int = 0
    controller: str | None = None
    progress: bool = True
    world_start_timeout: float = 60.0
    compensation: bool = True
    agents_per_process: int = 1
    wall_limit: float | None = None
    video: bool = False


class Children:
    """Pid bookkeeping of every child process; :meth:`end_all` ends them all by pid."""

    def __init__(self) -> None:
        self.procs: dict[str, subprocess.Popen[bytes]] = {}
        self._logs: list[object] = []
        self._lifeline = parent_death_hook()

    def start(self, name: str, argv: list[str], log: Path) -> subprocess.Popen[bytes]:
        """Start ``argv`` as child ``name`` in its own session, output to ``log``; it gets
        SIGKILL from the kernel if this process dies first (Linux)."""
        log.parent.mkdir(parents=True, exist_ok=True)
        fh = open(log, "wb")  # noqa: SIM115 - closed in end_all
        self._logs.append(fh)
        env = dict(os.environ)
        env.setdefault("PYTHONUNBUFFERED", "1")
        proc = subprocess.Popen(
            argv,
            stdout=fh,
            stderr=subprocess.STDOUT,
            stdin=subprocess.DEVNULL,
            start_new_session=True,
            env=env,
            preexec_fn=self._lifeline,  # prctl + getppid only: safe with threads (lifeline.py)
        )
        self.procs[name] = proc
        return proc

    def kill(self, name: str) -> None:
        """SIGKILL child ``name`` (a scheduled dropout)."""
        proc = self.procs.get(name)
        if proc is not None and proc.poll() is None:
            proc.kill()
            log.info(f"killed {name} (pid {proc.pid}) on schedule (fail_at)")

    def wait_all(self, timeout: float) -> None:
        """Wait up to ``timeout`` [s] for every child to exit by itself."""
        deadline = time.monotonic() + timeout
        for proc in self.procs.values():
            left = deadline - time.monotonic()
            if left <= 0:
                break
            with contextlib.suppress(subprocess.TimeoutExpired):
                proc.wait(timeout=left)

    def end_all(self, grace: float = 3.0) -> None:
        """SIGTERM every child still running, SIGKILL those left after ``grace`` [s]."""
        end_processes(self.procs.values(), grace)
        for fh in self._logs:
            fh.close()  # type: ignore[attr-defined]
        self._logs.clear()


def end_processes(
    procs: Iterable[subprocess.Popen[Any]], grace: float, *, terminate: bool = True
) -> None:
    """End ``procs`` by their pids: SIGTERM each one still running, in order (unless
    ``terminate`` is off: they were asked to end another way), wait up to ``grace`` [s] in all,
    SIGKILL those left."""
    alive = [p for p in procs if p.poll() is None]
    if terminate:
        for p in alive:
            with contextlib.suppress(ProcessLookupError):
                p.terminate()
    deadline = time.monotonic() + grace
    for p in alive:
        try:
            p.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def _python() -> list[str]:
    return [sys.executable, "-m", "swarm"]


def _common_argv(scenario: Scenario, options: LaunchOptions) -> list[str]:
    net = scenario.network
    extra = ["--seed", str(options.seed)]
    if net.delay_ms or net.jitter_ms or net.loss:
        extra += ["--net-delay", repr(net.delay_ms), "--net-jitter", repr(net.jitter_ms),
                  "--net-loss", repr(net.loss)]  # fmt: skip
    if not options.compensation:
        extra.append("--no-compensation")
    return extra


def _host_argv(
    ids: list[str], world: str, endpoint: str, scenario: Scenario, options: LaunchOptions
) -> list[str]:
    return [*_python(), "agent-host", "--scenario", str(scenario.source), "--agents",
            ",".join(ids), "--name", world, "--connect", endpoint,
            *_common_argv(scenario, options)]  # fmt: skip


def _agent_argv(
    spec: AgentSpec, world: str, endpoint: str, scenario: Scenario, options: LaunchOptions
) -> list[str]:
    extra = _common_argv(scenario, options)
    return [
        *_python(), "agent",
        "--id", spec.id,
        "--start", f"{spec.start[0]!r},{spec.start[1]!r}",
        "--goal", f"{spec.goal[0]!r},{spec.goal[1]!r}",
        "--radius", repr(spec.radius),
        "--max-speed", repr(spec.max_speed),
        "--name", world,
        "--connect", endpoint,
        *extra,
    ]  # fmt: skip


class _Interrupted(Exception):
    pass


def launch(scenario: Scenario, options: LaunchOptions) -> dict[str, object]:
    """Run ``scenario`` as processes; returns the loaded ``report.json`` of ``options.out``.

    Raises ``RuntimeError`` when the world process fails; ``KeyboardInterrupt`` after ending
    every child on Ctrl-C or SIGTERM.
    """
    from swarm.transport.zenoh import ZenohOptions, open_transport

    out = options.out
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    world = f"run-{os.getpid()}-{port}"
    logs = out / "logs"
    children = Children()
    specs = {a.id: a for a in scenario.agents}
    k = max(1, options.agents_per_process)
    order = [a.id for a in scenario.agents]
    groups = {f"host-{g + 1}": order[i : i + k] for g, i in enumerate(range(0, len(order), k))}
    process_of = {a: (name if k > 1 else a) for name, ids in groups.items() for a in ids}

    def start(name: str) -> None:
        if k > 1:
            argv = _host_argv(groups[name], world, endpoint, scenario, options)
        else:
            argv = _agent_argv(specs[name], world, endpoint, scenario, options)
        children.start(name, argv, logs / f"{name}.log")

    def on_term(signum: int, frame: FrameType | None) -> None:
        raise KeyboardInterrupt

    old = signal.signal(signal.SIGTERM, on_term)
    # SIGINT explicitly too: a run started in the background of a shell inherits SIGINT ignored
    # (Python then installs no KeyboardInterrupt), and `kill -INT` must still end it
    old_int = signal.signal(signal.SIGINT, on_term)
    transport = None
    sim_t = 0.0  # [s] the newest simulated time seen
    try:
        argv = [
            *_python(), "world",
            "--scenario", str(scenario.source),
            "--name", world,
            "--listen", endpoint,
            "--out", str(out),
            "--seed", str(options.seed),
            "--clock", scenario.world.mode,
        ]  # fmt: skip
        if options.controller:
            argv += ["--controller", options.controller]
        if options.video:
            argv.append("--video")
        wproc = children.start("world", argv, logs / "world.log")
        log.info(f"world {world!r} (pid {wproc.pid}) on {endpoint}; run folder {out}, "
                 f"each process's log in {logs}")  # fmt: skip
        # compile the planner and controller kernels once, here, while the world starts,
        # instead of in every agent process at once on a cold cache
        from swarm.runtime.warmup import warm_caches

        warm_caches(options.controller or scenario.controller.name)
        transport = open_transport(ZenohOptions(connect=(endpoint,)), "agent")
        events = transport.subscribe(keys.events_key(world), capacity=100_000)
        clock = transport.subscribe(keys.clock_key(world), capacity=2)
        alive = transport.subscribe_liveliness(keys.world_alive_key(world), history=True)
        deadline = time.monotonic() + options.world_start_timeout
        up = False
        while not up:
            up = any(c.alive for c in alive.drain())
            if wproc.poll() is not None:
                raise RuntimeError(_world_failed(wproc.returncode, logs / "world.log"))
            if time.monotonic() > deadline:
                raise RuntimeError(
                    f"the world process did not come up in "
                    f"{options.world_start_timeout:g} s (see {logs / 'world.log'})"
                )
            transport.wait(0.1)
        queue = StartQueue(start)
        started_wall = time.monotonic()
        limit = scenario.world.time_limit
        clock_started: float | None = None
        asked_end = False
        show = options.progress and sys.stderr.isatty()
        with Progress(limit, scenario.name, unit="s simulated", enabled=show) as bar:
            while wproc.poll() is None:
                for item in events.drain():
                    try:
                        ev = m.decode(item.payload)
                    except m.MessageError:
                        continue
                    if not isinstance(ev, m.Event):
                        continue
                    if ev.kind == "started":
                        clock_started = time.monotonic()
                        left = f"{queue.starting} still starting"
                        bar.say(f"swarm run: start-up: {ev.detail} ({left})")
                    elif ev.kind == "spawned" and ev.agent in process_of:
                        queue.spawned(process_of[ev.agent])
                    elif ev.kind != "schedule" or ev.agent not in process_of:
                        continue
                    elif ev.detail == "requested":  # its process is past its start-up
                        queue.spawned(process_of[ev.agent])
                    elif ev.detail == "spawn":
                        queue.want(process_of[ev.agent])
                    elif ev.detail == "fail" and k == 1:
                        children.kill(ev.agent)  # a host drops its failing agent itself
                queue.pump()
                wall = options.wall_limit
                due = clock_started is not None and wall is not None and not asked_end
                if due and time.monotonic() - (clock_started or 0.0) >= (wall or 0.0):
                    end = m.Control("end", f"wall limit of {wall:g} s")
                    transport.publish(keys.control_key(world), m.encode(end))
                    asked_end = True
                latest = clock.drain()
                if latest:
                    try:
                        tick = m.decode(latest[-1].payload)
                        if isinstance(tick, m.Clock):
                            bar.update(tick.time)
                            sim_t = tick.time
                    except m.MessageError:
                        pass
                transport.wait(0.2)
        if wproc.returncode != 0:
            raise RuntimeError(_world_died(wproc.returncode, out, scenario, options, started_wall))
        del children.procs["world"]
        children.wait_all(5.0)  # agents see the world's token go and exit by themselves
        return load_report(out)
    except KeyboardInterrupt:
        raise _interrupted(children, out, sim_t, scenario, options) from None
    finally:
        if transport is not None:
            transport.close()
        children.end_all()
        signal.signal(signal.SIGTERM, old)
        signal.signal(signal.SIGINT, old_int)


def _world_died(
    code: int | None, out: Path, scenario: Scenario, options: LaunchOptions, started_wall: float
) -> str:
    """Complete the folder of a world that died mid-run; the error message."""
    from swarm.results.recover import complete_run_folder

    if code is not None and code < 0:
        try:
            name = signal.Signals(-code).name
        except ValueError:
            name = f"signal {-code}"
        reason = f"the world process was killed by {name}"
    else:
        reason = f"the world process exited with status {code}"
    try:
        complete_run_folder(out, scenario.load_grid(), reason=reason, scenario=scenario,
                            wall_time=time.monotonic() - started_wall,
                            video=options.video)  # fmt: skip
        kept = f"{out / 'report.json'} is marked incomplete, with what was saved until then"
    except Exception as exc:  # the folder cannot be completed: say so, keep the first error
        kept = f"the run folder could not be completed: {exc}"
    return f"{reason} mid-run; {kept}. {_log_tail(out / 'logs' / 'world.log')}"


def _interrupted(
    children: Children, out: Path, sim_t: float, scenario: Scenario, options: LaunchOptions
) -> BaseException:
    """Ctrl-C or SIGTERM: end the world first, giving it time to write the run folder up to
    now (its agents then count as ``timeout``), complete the folder if it could not; the
    exception to raise (the agents are ended by the caller)."""
    from swarm.runtime.run import RunInterrupted

    world = children.procs.get("world")
    if world is not None and world.poll() is None:
        world.terminate()
        try:
            world.wait(timeout=30.0)
        except subprocess.TimeoutExpired:
            world.kill()
            world.wait()
    if world is not None and world.returncode != 0 and (out / "trajectories.csv").is_file():
        with contextlib.suppress(Exception):  # best effort: the interruption is the news
            _world_died(world.returncode, out, scenario, options, time.monotonic())
    folder = out if (out / "report.json").is_file() else None
    return RunInterrupted(sim_t, folder)


def _log_tail(log: Path) -> str:
    tail = ""
    with contextlib.suppress(OSError):
        tail = "\n".join(log.read_text(errors="replace").splitlines()[-15:])
    return f"The end of {log}:\n{tail}" if tail.strip() else f"{log} is empty."


def _world_failed(code: int | None, log: Path) -> str:
    return f"the world process exited with status {code}. {_log_tail(log)}"
