"""What one agent process costs: CPU to its first command, memory, CPU per tick (for
``swarm bench scale``, the "lean agent" figures of ``docs/runtime.md``).

* :func:`startup_cost`: a ``swarm world --map`` on the open 24 m map and one ``swarm agent`` at a
  time (warm caches: the native kernels built, the files in the page cache after a first agent
  that is not counted); at the moment its first command arrives, the agent's CPU time
  (user + system, ``/proc/<pid>/stat``) and its PSS, private and RSS (``smaps_rollup``). The
  measuring session listens on an endpoint of its own, which the agent also connects to, so
  that it hears the agent's commands (peers do not relay).
* :func:`tick_cost`: one :class:`~swarm.agent.process.AgentProcess` over the in-memory bus, fed
  the world's state messages (:class:`world.broadcast.StateBroadcast`: the neighbourhood
  messages, or the tiles with ``near_size`` 0) of a crowd with ``neighbours`` peers within its
  radius, realtime; the CPU time of each :meth:`~swarm.agent.process.AgentProcess.poll` that
  drives a tick (receive and assemble the tiles, predict, the controller, the command), back
  to back ("hot") and with a tick period of sleep between ticks, as in a real process
  ("cold": every tick then starts on cold caches).
"""

from __future__ import annotations

import dataclasses
import os
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["TickDriver", "startup_cost", "tick_cost"]

ROOT = Path(__file__).resolve().parents[2]
_TICK = os.sysconf("SC_CLK_TCK") if hasattr(os, "sysconf") else 100


def _cpu_s(pid: int) -> float:
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / _TICK


def _memory(pid: int) -> dict[str, float]:
    out: dict[str, float] = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines()[1:]:
        key, _sep, value = line.partition(":")
        out[key.strip()] = int(value.split()[0]) / 1024.0
    return out


def startup_cost(agents: int = 4, timeout: float = 60.0) -> dict[str, Any]:
    """Median CPU [s] to the first command, PSS, private and RSS [MiB] then, over ``agents``
    agent processes started one after the other (plus one uncounted first one)."""
    from swarm.runtime.launcher import end_processes, free_port
    from swarm.transport.zenoh import ZenohOptions, open_transport
    from swarm.wire import keys
    from swarm.wire import messages as m

    ep, ep2 = f"tcp/127.0.0.1:{free_port()}", f"tcp/127.0.0.1:{free_port()}"
    name = f"cost-{os.getpid()}"
    py = [sys.executable, "-m", "swarm"]
    world = subprocess.Popen(
        [*py, "world", "--map", str(ROOT / "maps" / "open.png"), "--resolution", "0.1",
         "--name", name, "--listen", ep, "--clock", "realtime", "--controller", "dipole-flow"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    transport = open_transport(ZenohOptions(connect=(ep,), listen=(ep2,)), "agent")
    procs: list[subprocess.Popen[bytes]] = [world]
    rows = []
    try:
        cmds = transport.subscribe(keys.cmd_wildcard(name), capacity=10_000)
        alive = transport.subscribe_liveliness(keys.world_alive_key(name))
        deadline = time.monotonic() + timeout
        while not any(c.alive for c in alive.drain()):
            if time.monotonic() > deadline or world.poll() is not None:
                raise RuntimeError("the world process did not come up")
            transport.wait(0.1)
        for k in range(agents + 1):
            agent_id = f"c{k}"
            y = 2.0 + 2.0 * k
            t0 = time.monotonic()
            proc = subprocess.Popen(
                [*py, "agent", "--id", agent_id, "--start", f"3,{y}", "--goal", f"20,{y}",
                 "--name", name, "--connect", ep, "--connect", ep2],
                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
            )  # fmt: skip
            procs.append(proc)
            got = False
            while not got:
                got = any(m.decode(c.payload).id == agent_id for c in cmds.drain())  # type: ignore[union-attr]
                if not got:
                    if time.monotonic() - t0 > timeout:
                        raise RuntimeError(f"agent {agent_id} sent no command in {timeout:g} s")
                    transport.wait(0.005)
            wall = time.monotonic() - t0
            cpu = _cpu_s(proc.pid)
            mem = _memory(proc.pid)
            if k > 0:  # the first one warms the page cache
                private = mem.get("Private_Clean", 0.0) + mem.get("Private_Dirty", 0.0)
                rows.append((cpu, wall, mem.get("Pss", 0.0), private, mem.get("Rss", 0.0)))
    finally:
        transport.close()
        end_processes(list(reversed(procs)), 10.0)
    a = np.array(rows)
    med = np.median(a, axis=0)
    return {
        "agents_measured": len(rows),
        "startup_cpu_s_median": float(med[0]),
        "startup_wall_s_median": float(med[1]),
        "pss_mib_median": float(med[2]),
        "private_mib_median": float(med[3]),
        "rss_mib_median": float(med[4]),
        "backend": _backend(),
    }


def _backend() -> str:
    from swarm.core.native import backend

    return backend()


_BUILT_TICKS = 5  # ticks the world's messages are built for before they are resent


class _Recorder:
    """The world's endpoint, keeping what is published through it (``sent``)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner
        self.sent: list[tuple[str, bytes]] = []

    def publish(self, key: str, payload: bytes, *, droppable: bool = False) -> None:
        self.sent.append((key, payload))
        self.inner.publish(key, payload, droppable=droppable)

    def has_subscribers(self, key: str) -> bool:
        return bool(self.inner.has_subscribers(key))


class TickDriver:
    """One :class:`~swarm.agent.process.AgentProcess` over the in-memory bus, spawned on the
    open 40 m map and fed the world's state messages of a crowd with ``neighbours`` peers
    within its radius (of 50 bodies), realtime; :meth:`drive` publishes tick ``k`` and runs
    the agent's poll that answers it (module docstring)."""

    def __init__(self, neighbours: int = 10, rate: float = 20.0, near_size: float = 4.0) -> None:
        from swarm.agent.process import AgentConfig, AgentProcess
        from swarm.core.grid import OccupancyGrid
        from swarm.transport.inproc import InProcBus
        from swarm.wire import keys
        from swarm.wire import messages as m
        from world.broadcast import StateBroadcast

        self._m = m
        self.rate = rate
        bus = InProcBus()
        world = bus.endpoint()
        spawn = world.serve(keys.spawn_key("w"))
        maps = world.serve(keys.map_key("w"))
        self._cmds = world.subscribe(keys.cmd_wildcard("w"), capacity=16)
        grid = OccupancyGrid(np.zeros((400, 400), dtype=bool), resolution=0.1, source="open 40 m")
        self.agent = AgentProcess(
            AgentConfig("a0", (20.0, 20.0), (38.0, 38.0), world="w"), bus.endpoint()
        )
        rng = np.random.default_rng(0)
        ang = rng.uniform(0, 2 * np.pi, neighbours)
        dist = rng.uniform(1.0, 3.8, neighbours)
        near = np.c_[20 + dist * np.cos(ang), 20 + dist * np.sin(ang)]
        far = rng.uniform(0.5, 39.5, (40, 2))
        far = far[np.hypot(far[:, 0] - 20, far[:, 1] - 20) > 7.0]  # beyond the radius and margin
        self._pos = np.vstack([[20.0, 20.0], near, far])
        n = len(self._pos)
        self._ids = tuple(f"a{i}" for i in range(n))
        self._vel = rng.uniform(-0.3, 0.3, (n, 2))
        self._flags = np.full(n, m.FLAG_ACTIVE, dtype=np.uint8)
        reply = m.SpawnReply(
            "a0", True, mode="realtime", controller="dipole-flow", tile_size=8.0,
            near_size=near_size,
        )  # fmt: skip
        self._world = world
        self._recorder = _Recorder(world)
        self._states = StateBroadcast(self._recorder, "w", (0.0, 0.0), 8.0, near_size)  # type: ignore[arg-type]
        self._frames: list[tuple[str, Any]] = []  # what the world sends a tick, decoded
        self._built = 0
        for _ in range(100):
            self.agent.poll()
            for q in spawn.drain():
                q.reply(m.encode(reply))
            for q in maps.drain():
                q.reply(m.encode(m.MapData.from_grid(grid)))
            if self.agent._phase == "run":
                break

    def publish(self, k: int) -> None:
        """Send what the world sends for tick ``k``. The world's encoding (0.8 ms a tick) is done
        for the first ticks only, while the agent settles on its keys; later ticks resend those
        messages with the tick, time and stamp of ``k`` (the bodies do not move), so that a
        process that drives the agent spends its CPU on the agent's side only."""
        m = self._m
        stamp = time.time()
        if self._built < _BUILT_TICKS:
            n = len(self._pos)
            st = m.State(k, k / self.rate, self._ids, self._pos, self._vel, np.full(n, 0.3),
                         self._flags, stamp=stamp)  # fmt: skip
            self._recorder.sent.clear()
            self._states.publish(st)
            self._frames = [(key, m.decode(data)) for key, data in self._recorder.sent]
            self._built += 1
            return
        for key, msg in self._frames:
            again = dataclasses.replace(msg, tick=k, time=k / self.rate, stamp=stamp)
            self._world.publish(key, m.encode(again), droppable=True)

    def drive(self, k: int) -> float:
        """Publish tick ``k`` (:meth:`publish`) and run the poll that answers it; the poll's CPU
        [s] (this thread's: the bus has no threads of its own)."""
        self.publish(k)
        c0 = time.thread_time()
        self.agent.poll()
        spent = time.thread_time() - c0
        self._cmds.drain()
        return spent

    def close(self) -> None:
        self.agent.close()


def tick_cost(
    neighbours: int = 10, ticks: int = 300, rate: float = 20.0, near_size: float = 4.0
) -> dict[str, Any]:
    """Median CPU [ms] per driven tick of one agent with ``neighbours`` peers in reach (module
    docstring), hot and cold; the world's neighbourhood messages with ``near_size`` > 0 (the
    default world's), its tiles only with 0."""
    driver = TickDriver(neighbours, rate, near_size)
    agent, drive = driver.agent, driver.drive

    hot = [drive(k) for k in range(1, ticks + 1)]
    cold = []
    for k in range(ticks + 1, ticks + 1 + ticks // 3):
        time.sleep(1.0 / rate)
        cold.append(drive(k))
    msgs, _bytes = agent.traffic()
    answered = agent.ticks_answered
    agent.close()
    return {
        "neighbours": neighbours,
        "near_size": near_size,
        "tick_cpu_ms_median_hot": float(np.median(hot[20:]) * 1e3),
        "tick_cpu_ms_median_cold": float(np.median(cold) * 1e3),
        "ticks_answered": answered,
        "msgs_per_tick": msgs / max(answered, 1),
        "backend": _backend(),
    }
