"""The world process: the pymunk :class:`~world.physics.World` behind the runtime's messages.

:class:`WorldProcess` is a non-blocking state machine: :meth:`WorldProcess.poll` drains every
inbox once, maybe advances the clock by one tick, and returns. A thin driver calls it in a loop
(:func:`serve` for a real process, :mod:`swarm.runtime.inproc` for the in-process runner), so both
drivers run the very same code.

One tick ``k`` (``steps_per_tick = round(1 / (rate * dt))`` physics steps):

1. *Boundary*: apply due spawn requests (``World.check_spawn`` validates them; the world also
   refuses beyond ``max_agents``), then broadcast :class:`~swarm.wire.messages.State` ``k``.
   In lockstep the boundary *holds* while the scenario schedule says an agent is due to spawn
   (until its request arrives) or to fail (until its liveliness token is gone), each bounded
   by a wall timeout; a ``schedule`` event tells the launcher what to do.
2. *Collect*: commands answering tick ``k``. Lockstep: until every running agent answered
   (or ``lockstep_timeout`` [s, wall] passed; a new agent gets ``first_command_timeout`` for
   planning). Realtime: until the wall clock reaches the next tick (``realtime_factor``).
3. *Apply* every command at once (two phases), ``World.step(steps_per_tick)``.

The run is over at the time limit, when every scheduled agent is done, or on a ``Control``
"end": the world then says so (an ``ended`` event) and its agents exit. A world stopped by a
signal says nothing: to its agents it is gone, and they wait for it to come back (a restart).

An agent whose token disappears is ``lost`` (``failed`` when the schedule made it fail), its
body parked where it stops: a dead robot does not vanish (a starved realtime world waits
``overload_grace`` for the token to come back: :mod:`world.timeliness`). Arrived agents are
parked too. In realtime a running agent whose commands stop is braked to zero once its last
command was applied for its ``hold`` (what its safety filter assumed), at the latest after
``stale_after`` [s, wall] (a robot's watchdog), and declared ``lost`` after
``silence_timeout``: a second signal besides its liveliness token. A lost agent whose token
comes back (a frozen process resumed) is not re-admitted: the world repeats the ``lost`` event
("declared lost") and keeps its body parked; the agent exits 3 when it sees that.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from swarm.control.params import DEFAULT_NEIGHBOUR_RADIUS
from swarm.planning.reach import Reachability
from swarm.results.record import AgentStatus, RunRecord
from swarm.transport.base import IncomingQuery, Transport
from swarm.wire import keys
from swarm.wire import messages as m
from world.agents import WorldAgent
from world.broadcast import StateBroadcast
from world.config import WorldConfig, controller_radius
from world.edits import MapEditor
from world.movers import Movers
from world.physics import World
from world.plans import PlanRelay
from world.record import build_record
from world.serve import serve
from world.timeliness import POLL_EVERY, Timeliness

if TYPE_CHECKING:
    from swarm.results.stream import RunStream

__all__ = ["WorldConfig", "WorldProcess", "controller_radius", "serve"]

log = logging.getLogger(__name__)

_EPS = 1e-9
_REPEAT_AFTER_SPAWN = 0.01  # [s, wall] a new agent subscribes to its tiles after its reply


class WorldProcess:
    """The world's side of the runtime (see the module docstring).

    Args:
        config: the world parameters and the scenario schedule.
        transport: an open transport (closed by :meth:`close`).
        clock: wall clock [s] (monotonic); injectable for tests.
    """

    def __init__(
        self,
        config: WorldConfig,
        transport: Transport,
        *,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.config = config
        self.transport = transport
        self.clock = clock
        self.world = World(config.grid, dt=config.dt, max_agents=config.max_agents)
        self._reach = Reachability(config.grid)  # start and goal checked before a body is made
        w = config.name
        self.tick = 0
        self.finished = False
        self.end_reason = ""
        self.agents: dict[str, WorldAgent] = {}
        self.drops = m.DropCounter(f"world {w}")
        self.latencies: list[float] = []  # [s] state broadcast -> command received, realtime
        n = max(64, 4 * len(config.schedule))
        self._cmd = transport.subscribe(keys.cmd_wildcard(w), capacity=4 * n)
        self._plans = transport.subscribe(keys.plan_wildcard(w), capacity=n)
        self._control = transport.subscribe(keys.control_key(w), capacity=8)
        self._spawn = transport.serve(keys.spawn_key(w))
        self._map = transport.serve(keys.map_key(w))
        self._stats = transport.serve(keys.stats_key(w))
        self._edit = transport.serve(keys.edit_key(w))
        self.editor = MapEditor(self.world, list(config.map_changes))
        self.movers = Movers(config.movers)
        self._alive = transport.subscribe_liveliness(keys.alive_prefix(w), history=True)
        self._token = transport.declare_token(keys.world_alive_key(w))
        self._pending: list[tuple[m.SpawnRequest, IncomingQuery]] = []
        self._schedule = {a.id: a for a in config.schedule}
        self._gone: set[str] = set()  # tokens seen disappearing
        self._phase = "boundary"
        self._tick_wall = clock()  # wall time of the current tick's broadcast
        self._hold_since: dict[str, float] = {}
        self._announced: dict[str, float] = {}
        self._last_beat = -math.inf
        self._spawned_wall: float | None = None  # a spawn answered: repeat the tick soon
        self._held = False  # the last poll held the boundary (for the schedule)
        self._states = StateBroadcast(
            transport, w, config.grid.origin, config.tile_edge(), config.near_edge()
        )
        self._rows: list[NDArray[np.float64]] = []
        self._index: dict[str, int] = {}
        self._started_wall = time.monotonic()
        self._ended_wall: float | None = None
        period = 1.0 / (config.rate * config.realtime_factor)
        self.timeliness = Timeliness(period, 0.5 * period, config.silence_timeout)
        self._born = clock()  # on the injectable clock, for the start-up time
        self._map_bytes = m.encode(m.MapData.from_grid(config.grid))
        self.stream: RunStream | None = None  # the run folder written as the run goes
        self._relay = PlanRelay(transport, w, clock())  # plans relayed to observers

    # ------------------------------------------------------------------ properties
    @property
    def time(self) -> float:
        """Simulated time [s] of the current tick."""
        return self.world.time

    def _running(self) -> list[WorldAgent]:
        return [a for a in self.agents.values() if a.status == "running"]

    def _paced(self) -> bool:
        """Whether the wall clock paces the ticks: realtime once the clock started (before, the
        world waits for the agents due at the start, as in lockstep), or nobody is driving."""
        started = self.timeliness.started is not None
        return (self.config.mode == "realtime" and started) or not self._running()

    # ------------------------------------------------------------------ main step
    def poll(self) -> bool:
        """Handle everything received, maybe advance one tick. ``False`` once the run ended."""
        if self.finished:
            return False
        now = self.clock()
        self.timeliness.on_poll(now)
        self._read_commands(now)
        self._read_plans(now)
        self._read_liveliness(now)
        self._read_control()
        self._serve_maps()
        self._serve_stats()
        self._announce_maps(self.editor.serve(self._edit.drain(), self.time, self.drops))
        self._check_silence(now)
        self._pending.extend(self._read_spawns())
        if self.finished:
            return False
        for _ in range(2):  # after an advance, go straight on to the next boundary
            if self._phase == "boundary":
                if self._at_end():
                    self._broadcast(now)  # the final state is part of the record
                    self._end("time limit" if self._time_up() else "every agent done")
                    return False
                if self._holding(now):
                    if self.config.mode == "realtime" and self.timeliness.started is None:
                        self._spawn_while_waiting(now)
                    self._beat(now)
                    self._held = True
                    return True
                self._held = False
                self._announce_maps(self.editor.due(self.time))
                for mover in self.movers.spawn_due(self.world, self.time):
                    self._event("spawned", mover, "mover (non-cooperative)")
                self._apply_spawns()
                self._broadcast(now)
                self._phase = "collect"
            if not self._tick_done(now):
                self._beat(now)
                return True
            self._advance(now)
            self._phase = "boundary"
            now = self.clock()
        return True

    def next_wakeup(self) -> float:
        """Wall seconds the driver may sleep before the next :meth:`poll` is due."""
        if self._paced() and not self._held:  # holding: it waits for a request (it wakes on one)
            period = 1.0 / (self.config.rate * self.config.realtime_factor)
            return max(0.0, min(POLL_EVERY, self._tick_wall + period - self.clock()))
        return POLL_EVERY

    # ------------------------------------------------------------------ inputs
    def _read_commands(self, now: float) -> None:
        for item in self._cmd.drain():
            try:
                msg = m.decode(item.payload)
            except m.MessageError as exc:
                self.drops.drop(exc, item.key)
                continue
            if not isinstance(msg, m.Command):
                self.drops.drop(m.MessageError("type", f"{msg.TAG} on a command key"), item.key)
                continue
            a = self.agents.get(msg.id)
            if a is None or a.status != "running" or msg.tick > self.tick:
                continue
            if msg.tick < a.answered:
                continue
            current = msg.tick == self.tick and msg.tick > a.answered
            if self.config.mode == "realtime" and msg.tick == self.tick and self._paced():
                self.latencies.append(now - self._tick_wall)  # not while it waits to start
            self.timeliness.on_command(a.id, current=current)
            a.answered = msg.tick
            a.last_wall = now
            a.velocity = msg.velocity
            a.hold, a.applied_from = msg.hold, None
            a.waiting = msg.status == "running" and msg.reason.startswith("no path")
            if msg.status == "arrived":
                self._finish(a, "arrived", "arrived")
                a.arrival_time = self.time
            elif msg.status == "no_path":
                self._finish(a, "no_path", "no_path", msg.reason or "no path")
            elif msg.status == "gave_up":
                self._finish(a, "lost", "lost", msg.reason or "gave up")

    def _read_plans(self, now: float) -> None:
        for msg, payload in self._relay.take(self._plans.drain(), self.drops):
            if msg.id in self.agents:
                a = self.agents[msg.id]
                a.replans += int(msg.replan)
                a.planning_s += msg.planning_s
                a.planned = np.array(msg.waypoints)
                a.planned_length = msg.length
                self._relay.relay(msg.id, payload)
                if self.stream is not None:
                    self.stream.plan(self.time, msg.id, msg.waypoints, a.request.goal)
        self._relay.repeat(now)

    def _read_liveliness(self, now: float) -> None:
        prefix = keys.alive_key(self.config.name, "")
        grace = self.config.overload_grace if self.config.mode == "realtime" else 0.0
        for change in self._alive.drain():
            agent_id = change.key[len(prefix) :] if change.key.startswith(prefix) else ""
            a = self.agents.get(agent_id)
            running = a is not None and a.status == "running"
            if change.alive:
                self._gone.discard(agent_id)
                waited = self.timeliness.token_back(agent_id, now, running)
                if a is not None:
                    a.token_seen = True
                    if a.status in ("lost", "failed"):  # a frozen process resumed: too late
                        self._event("lost", a.id, f"declared lost: {a.reason or a.status}")
                    elif waited is not None:
                        log.info(f"agent {a.id}: its token came back after {waited:.1f} s")
                continue
            self._gone.add(agent_id)
            if not running or a is None:
                continue
            share = None if self._fail_due(a) else self.timeliness.token_went(agent_id, now, grace)
            if share is not None:
                # a link starved for its lease: Zenoh reopens it (world.timeliness)
                log.warning(f"agent {agent_id}: its token went while the world is starved "
                            f"(at {share:.0%} of its pace); waiting {grace:g} s")  # fmt: skip
            else:
                self._token_gone(a, "its process died or went silent")
        for agent_id in self.timeliness.tokens_not_back(now, grace):
            if self.agents[agent_id].status == "running":  # braked by the watchdog meanwhile
                self._token_gone(self.agents[agent_id], "its process died or went silent (its "
                                 f"token did not come back in {grace:g} s)")  # fmt: skip

    def _fail_due(self, a: WorldAgent) -> bool:
        """Whether the schedule makes ``a`` fail by now (its ``fail_at``)."""
        spec = self._schedule.get(a.id)
        return spec is not None and spec.fail_at is not None and self.time + _EPS >= spec.fail_at

    def _token_gone(self, a: WorldAgent, why: str) -> None:
        """``a``'s token is gone for good: ``failed`` when its ``fail_at`` is due, else lost."""
        if self._fail_due(a):
            self._finish(a, "failed", "failed", "killed on schedule (fail_at)")
        else:
            self._finish(a, "lost", "lost", why)

    def _read_control(self) -> None:
        for item in self._control.drain():
            try:
                msg = m.decode(item.payload)
            except m.MessageError as exc:
                self.drops.drop(exc, item.key)
                continue
            if isinstance(msg, m.Control) and msg.command == "end":
                self._end(msg.reason or "ended by request")

    def _serve_maps(self) -> None:
        for q in self._map.drain():
            q.reply(self._map_bytes)

    def _announce_maps(self, changes: list[m.MapChange]) -> None:
        """Publish each new map version (the diff, and the map for the queryable)."""
        for change in changes:
            self._announce_map(change)

    def _announce_map(self, change: m.MapChange) -> None:
        self._map_bytes = m.encode(m.MapData.from_grid(self.world.grid, change.version))
        self._reach = Reachability(self.world.grid)  # spawns are checked on the map as it is
        self.transport.publish(keys.map_changes_key(self.config.name), m.encode(change))
        what = "replaced" if change.full else change.edit.describe()
        log.info(f"world: map version {change.version} at t = {self.time:.2f} s: {what}")
        self._event("map_changed", "", f"version {change.version}: {what}")

    def _serve_stats(self) -> None:
        for q in self._stats.drain():
            st = m.Stats(self.config.name, dict(self.drops.counts), len(self.agents), self.tick,
                         self.time)  # fmt: skip
            q.reply(m.encode(st))

    def _check_silence(self, now: float) -> None:
        """Realtime: a running agent silent for ``silence_timeout`` [s, wall] while the world
        kept time is lost (hung); on an overloaded machine it is only late
        (:mod:`world.timeliness`)."""
        if self.config.mode != "realtime":
            return
        talking = [a.id for a in self._running() if a.answered >= 0]
        for agent_id, silent in self.timeliness.silence(talking, now):
            a = self.agents[agent_id]
            self._finish(a, "lost", "lost", f"no command for {silent:.1f} s (the world kept time)")

    def _read_spawns(self) -> list[tuple[m.SpawnRequest, IncomingQuery]]:
        out = []
        for q in self._spawn.drain():
            try:
                msg = m.decode(q.payload)
            except m.MessageError as exc:
                self.drops.drop(exc, q.key)
                q.reply_error(f"bad spawn request: {exc}")
                continue
            if not isinstance(msg, m.SpawnRequest):
                q.reply_error(f"expected a spawn request, got {msg.TAG}")
                continue
            out.append((msg, q))
            self._event("schedule", msg.id, "requested")  # its process is up (the launcher paces)
        return out

    # ------------------------------------------------------------------ the clock
    def _time_up(self) -> bool:
        limit = self.config.time_limit
        return limit is not None and self.time + _EPS >= limit

    def _at_end(self) -> bool:
        if self._time_up():
            return True
        if not self.config.end_when_done or not self._schedule:
            return False
        if self._pending or self._running():
            return False
        return all(i in self.agents for i in self._schedule)

    def _holding(self, now: float) -> bool:
        """Whether the lockstep boundary must wait for the schedule (see module docstring)."""
        hold = False
        t = self.time
        requested = {r.id for r, _q in self._pending}
        for spec in self._schedule.values():
            if spec.id not in self.agents and spec.spawn_at <= t + _EPS:
                if spec.id in requested:
                    continue
                self._announce(spec.id, "spawn", now)
                wait = self.config.mode == "lockstep" or self.timeliness.started is None
                if wait and not self._timed_out(spec.id, now, "spawn"):
                    hold = True
            a = self.agents.get(spec.id)
            if (
                spec.fail_at is not None
                and spec.fail_at <= t + _EPS
                and a is not None
                and a.status == "running"
            ):
                self._announce(spec.id, "fail", now)
                if self._timed_out(spec.id, now, "fail"):
                    self._finish(a, "failed", "failed", "fail_at reached; the world parked it")
                elif self.config.mode == "lockstep" or spec.id not in self._gone:
                    hold = hold or self.config.mode == "lockstep"
        return hold

    def _timed_out(self, agent_id: str, now: float, what: str) -> bool:
        key = f"{what}:{agent_id}"
        since = self._hold_since.setdefault(key, now)
        limit = self.config.spawn_timeout if what == "spawn" else self.config.fail_timeout
        if now - since > limit:
            if what == "spawn" and agent_id not in self.agents:
                self._note_missing(agent_id)
            return True
        return False

    def _note_missing(self, agent_id: str, status: AgentStatus = "lost",
                      why: str = "its process never asked for a body") -> None:  # fmt: skip
        """A scheduled agent never got a body (it never asked, or was refused): its outcome."""
        spec = self._schedule[agent_id]
        req = m.SpawnRequest(agent_id, spec.start, spec.goal, spec.radius, spec.max_speed, "")
        a = WorldAgent(agent_id, req, self.tick, self.time, status=status)
        a.reason = why
        a.end_time = self.time
        self.agents[agent_id] = a
        self._event("lost" if status == "lost" else status, agent_id, a.reason)

    def _announce(self, agent_id: str, what: str, now: float) -> None:
        key = f"{what}:{agent_id}"
        last = self._announced.get(key)
        if last is None or now - last >= 0.5:
            self._announced[key] = now
            self._event("schedule", agent_id, what)

    def _tick_done(self, now: float) -> bool:
        cfg = self.config
        if self._paced():
            period = 1.0 / (cfg.rate * cfg.realtime_factor)
            return now - self._tick_wall >= period
        waited = now - self._tick_wall
        for a in self._running():
            if a.answered >= self.tick:
                continue
            limit = cfg.first_command_timeout if a.answered < 0 else cfg.lockstep_timeout
            if waited < limit:
                return False
        return True

    # ------------------------------------------------------------------ actions
    def _apply_spawns(self) -> None:
        keep: list[tuple[m.SpawnRequest, IncomingQuery]] = []
        order = {a.id: k for k, a in enumerate(self.config.schedule)}
        # Deterministic body order: the schedule's order, then injected agents by id.
        self._pending.sort(key=lambda rq: (order.get(rq[0].id, len(order)), rq[0].id))
        for req, q in self._pending:
            spec = self._schedule.get(req.id)
            if spec is not None and spec.spawn_at > self.time + _EPS:
                keep.append((req, q))  # early: answered when it is due
                continue
            reason = self.world.check_spawn(req.id, req.start, req.radius, req.max_speed)
            # start and goal as the planner sees them, before any body is made (bad input: exit 2)
            bad = None if req.id in self.world else self._reach.refusal(req.start, req.goal,
                                                                        req.radius)  # fmt: skip
            reason = bad.reason if bad is not None else reason
            if reason is None and req.id in self.agents:
                reason = f"agent id {req.id!r} was already used in this run"
            a = self.agents.get(req.id)
            if reason is not None and a is not None and a.status == "running" and (
                    req.pid is not None and a.request.pid == req.pid):  # fmt: skip
                q.reply(m.encode(m.SpawnReply(req.id, False, reason)))  # "already": it goes on
                log.info("agent %s asked again for its body (its link came back)", req.id)
                continue
            if reason is not None:
                wrong = bool(bad and bad.bad_input)
                q.reply(m.encode(m.SpawnReply(req.id, False, reason, bad_input=wrong)))
                self._event("refused", req.id, reason)
                log.warning("refused agent %s (pid %s): %s", req.id, req.pid, reason)
                if spec is not None and req.id not in self.agents:  # scheduled: its outcome
                    self._note_missing(req.id, "no_path" if bad and not bad.bad_input else "lost",
                                       f"spawn refused: {reason}")  # fmt: skip
                continue
            self.world.add_agent(req.id, req.start, req.radius, req.max_speed)
            self.agents[req.id] = WorldAgent(req.id, req, self.tick, self.time)
            if req.id in self._gone:
                self._gone.discard(req.id)
            cfg = self.config
            q.reply(m.encode(m.SpawnReply(
                req.id, True, "", dt=cfg.dt, rate=cfg.rate, mode=cfg.mode, tick=self.tick,
                time=self.time, seed=cfg.seed, controller=cfg.controller, params=dict(cfg.params),
                neighbour_radius=DEFAULT_NEIGHBOUR_RADIUS, realtime_factor=cfg.realtime_factor,
                tile_size=self._states.tile_size, tile_origin=self._states.origin,
                near_size=self._states.near_size)))  # fmt: skip
            self._event("spawned", req.id, f"pid {req.pid}")
            self._spawned_wall = self.clock()
            log.info(f"spawned agent {req.id} at {req.start}, goal {req.goal}, radius "
                     f"{req.radius:g} m, pid {req.pid}, t = {self.time:.2f} s")  # fmt: skip
        self._pending = keep

    def _spawn_while_waiting(self, now: float) -> None:
        """A realtime world waiting for the agents due at the start answers each request as it
        comes, so that every agent plans while the rest are still starting (answering them all
        at once made 100 processes plan at the same moment: a CPU storm in which links lapse)."""
        if self._pending:
            n = len(self.agents)
            self._apply_spawns()
            if len(self.agents) > n:
                self._broadcast(now, record=False)  # tick 0 again, with the newcomers

    def _broadcast(self, now: float, record: bool = True) -> None:
        """Send the state of this tick and (``record``) add it to the run's record."""
        st = self.world.state()
        flags = np.zeros(len(st.ids), dtype=np.uint8)
        for k, agent_id in enumerate(st.ids):
            a = self.agents.get(agent_id)
            if a is not None and a.status == "running":
                flags[k] |= m.FLAG_ACTIVE
            if self.world.is_parked(agent_id):
                flags[k] |= m.FLAG_PARKED
            if agent_id in self.movers.ids:
                flags[k] |= m.FLAG_MOVER
        vmax = (
            float(np.max(np.hypot(st.velocities[:, 0], st.velocities[:, 1]))) if len(flags) else 0.0
        )
        msg = m.State(self.tick, st.time, st.ids, st.positions, st.velocities, st.radii, flags,
                      stamp=time.time(), vmax=vmax)  # fmt: skip
        self._states.publish(msg)
        self._tick_wall = now
        self._last_beat = now
        if not record:
            return
        if st.ids:  # one block per tick: (t, agent index, x, y, vx, vy) per body
            idx = [self._index.setdefault(agent_id, len(self._index)) for agent_id in st.ids]
            block = np.empty((len(idx), 6))
            block[:, 0] = st.time
            block[:, 1] = idx
            block[:, 2:4] = st.positions
            block[:, 4:6] = st.velocities
            self._rows.append(block)
        if self.stream is not None:  # swarm/results/stream.py: flushed as it goes
            status = [self.agents[i].status if i in self.agents else "running" for i in st.ids]
            self.stream.state(msg, status, self.world.contact_points)
            if self.stream.due(now):
                self.stream.checkpoint(build_record(self, trajectories=False))

    def _beat(self, now: float) -> None:
        """Repeat the last state while waiting, so late joiners and lost samples recover."""
        soon = self._spawned_wall is not None and now - self._spawned_wall >= _REPEAT_AFTER_SPAWN
        if soon or now - self._last_beat >= self.config.heartbeat:
            self._states.repeat()
            self._last_beat = now
            self._spawned_wall = None

    def _advance(self, now: float) -> None:
        cfg = self.config
        t = self.timeliness
        if t.started is None:
            t.start(now, self._born)
            n = len(self._running())
            self._event("started", "", f"{n} agents ready after {t.startup or 0.0:.1f} s")
        late = now - self._tick_wall - t.period if cfg.mode == "realtime" else 0.0
        t.on_tick([a.id for a in self._running()], late, now)
        ids: list[str] = []
        vel: list[tuple[float, float]] = []
        for a in self._running():
            fresh = a.answered >= 0 and (
                a.answered == self.tick
                or (
                    cfg.mode == "realtime"
                    and now - a.last_wall <= cfg.stale_after
                    and a.holds(self.time)
                )
            )
            a.applied_from = self.time if fresh and a.applied_from is None else a.applied_from
            ids.append(a.id)
            vel.append(a.velocity if fresh else (0.0, 0.0))
        mover_ids, mover_vel = self.movers.commands(self.world, 1.0 / cfg.rate)
        if ids or mover_ids:
            v = np.concatenate([np.array(vel, dtype=np.float64).reshape(-1, 2), mover_vel])
            self.world.set_commands(ids + mover_ids, v)
        before = {
            a.id: self.world.agent_collisions(a.id)
            for a in self.agents.values()
            if a.id in self.world
        }
        self.world.step(cfg.steps_per_tick)
        self.tick += 1
        for agent_id, n0 in before.items():
            n1 = self.world.agent_collisions(agent_id)
            if n1 > n0:
                self._event("collision", agent_id, f"{n1 - n0} new contact(s)")
                log.info("agent %s: %d new contact(s) at t = %.2f s", agent_id, n1 - n0, self.time)

    def _finish(
        self, a: WorldAgent, status: AgentStatus, event: str, reason: str | None = None
    ) -> None:
        a.status = status
        a.reason = reason
        a.end_time = self.time
        if status == "no_path" and a.id in self.world:  # it never moved: no ghost in the way
            self.world.remove_agent(a.id)
        elif a.id in self.world and not self.world.is_parked(a.id):
            self.world.park(a.id)
        self._event(event, a.id, reason or "")
        say = log.info if status == "arrived" else log.warning
        say(f"agent {a.id} {status} at t = {self.time:.2f} s, {self.time - a.spawn_time:.1f} s "
            f"after its spawn{': ' + reason if reason else ''}")  # fmt: skip

    def _event(self, kind: str, agent_id: str = "", detail: str = "") -> None:
        ev = m.Event(kind, self.time, self.tick, agent_id, detail)  # type: ignore[arg-type]
        data = m.encode(ev)
        w = self.config.name
        self.transport.publish(keys.events_key(w), data)
        if agent_id and kind != "schedule":
            self.transport.publish(keys.agent_events_key(w, agent_id), data)
        elif kind in ("started", "ended"):
            self.transport.publish(keys.run_events_key(w), data)
        if self.stream is not None:
            self.stream.event(ev)

    def _end(self, reason: str, announce: bool = True) -> None:
        if self.finished:
            return
        for a in self._running():  # still driving when the run ended, for whatever reason
            a.status = "no_path" if a.waiting else "timeout"
            a.reason = reason
            a.end_time = self.time
        for _req, q in self._pending:
            q.reply(m.encode(m.SpawnReply(_req.id, False, "the run has ended")))
        self._pending = []
        self.finished = True
        self.end_reason = reason
        self._ended_wall = time.monotonic()
        done = sum(a.status == "arrived" for a in self.agents.values())
        log.info(f"run ended at t = {self.time:.2f} s ({reason}): {done} of {len(self.agents)} "
                 "agents arrived")  # fmt: skip
        for _ in range(3 if announce else 0):  # agents tell a run that is over by this event
            self._event("ended", "", reason)

    def stop(self, reason: str = "stopped") -> None:
        """Stop this world process now (SIGINT, SIGTERM): the record is complete up to here,
        but the run is not declared over. Its agents see a world gone (its token vanishes)
        and wait for a world of the same name to come back, as after a crash: stopping and
        starting the world (``docker compose restart world``, a supervisor) is a restart."""
        self._end(reason, announce=False)

    # ------------------------------------------------------------------ results
    def record(self) -> RunRecord:
        """The :class:`~swarm.results.record.RunRecord` of the run so far."""
        rec = build_record(self)
        rec.extra.update(self.timeliness.extra())
        return rec

    def close(self) -> None:
        """Withdraw the world's token and close the transport."""
        try:
            self._token.undeclare()
        finally:
            self.transport.close()
