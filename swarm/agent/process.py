"""One agent: asks the world for a body, plans with Theta*, then drives with its controller.

:class:`AgentProcess` is a non-blocking state machine; :meth:`AgentProcess.poll` returns
``None`` while the agent runs and its exit status once it is done (``EXIT_OK`` arrived,
``EXIT_NOT_ARRIVED`` otherwise, with :attr:`AgentProcess.reason`). :func:`run_agent` is the
driver of a real process; :mod:`swarm.runtime.inproc` drives many of them in one process.

Life of an agent:

1. spawn query ``swarm/<w>/spawn`` (retried until ``connect_timeout`` when nobody answers;
   refused -> exit 3 with the reason),
2. liveliness token ``@swarm/<w>/alive/<id>``, map query ``swarm/<w>/map``,
3. Theta* on the map inflated by its radius (no path -> tells the world, exit 3), publishes its
   :class:`~swarm.wire.messages.Plan`,
4. on every new :class:`~swarm.wire.messages.State` tick: own state + every fresh peer ->
   controller (which selects its neighbours) -> :class:`~swarm.wire.messages.Command`,
5. arrival (the controller's test) -> ``arrived`` command; exits 0 once the world confirmed it.

Faults (``docs/runtime.md``): in realtime the agent knows each state's age from its wall stamp,
measured against the world's clock (:class:`~swarm.agent.clock.ClockOffset`: the hosts' clocks
need not agree), and predicts itself (from the commands it sent) and its peers (by their
velocities) to "now", growing the peers' radii with the age. It exits 3 "declared lost" when
the world says so (a frozen process that resumed too late). The world is gone when its
liveliness token disappears (at once: zenoh keeps the token alive from its own threads, so a
world stalled by a loaded CPU keeps it; a killed world's goes in milliseconds, a frozen or
cut-off one's after the 2 s lease)
or, as a fallback, when no state came for ``world_timeout`` [s, wall] (10 s: a world under load
or holding its lockstep clock can be silent for seconds). The agent then stops, waits with a
bounded back-off for a world of the same name, re-spawns at its last known position and goes
on; exit 3 "world gone" after ``world_gone_timeout``; an ``ended`` event (the run is over) makes
it exit 3 at once.

The agent imports only what it drives with (zenoh, numpy, the numba planner and controllers):
not the world package (pymunk), the map readers (PIL) or any plotting or table library.
"""

from __future__ import annotations

import logging
import math
import socket
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.agent.clock import ClockOffset, Pinger
from swarm.agent.config import AgentConfig
from swarm.agent.near import NearView
from swarm.agent.predict import peer_state, predict_own
from swarm.agent.report import TickCpu, report_exit
from swarm.agent.tiles import TileView
from swarm.control.state import AgentState, Neighbours
from swarm.core.errors import EXIT_BAD_INPUT, EXIT_NOT_ARRIVED, EXIT_OK
from swarm.transport.base import PendingQuery, Transport
from swarm.wire import keys
from swarm.wire import messages as m

__all__ = ["AgentConfig", "AgentProcess", "predict_own", "report_exit", "run_agent"]

_HOST = socket.gethostname()  # sent with the spawn request: report.json records it
log = logging.getLogger(__name__)


class AgentProcess:
    """The agent's side of the runtime (see the module docstring)."""

    def __init__(
        self,
        config: AgentConfig,
        transport: Transport,
        *,
        clock: Callable[[], float] = time.monotonic,
        wall: Callable[[], float] = time.time,
    ) -> None:
        self.config = config
        self.transport = transport
        self.clock = clock
        self.wall = wall
        w = config.world
        self.reason = ""
        self.exit_code: int | None = None
        self.drops = m.DropCounter(f"agent {config.id}")
        self.ticks_answered = 0
        self.respawns = 0
        self.ages: list[float] = []  # [s] age of the state each command was computed from
        self.cpu = TickCpu()  # its thread's CPU per part of a tick (the stats line)
        self.coverage_short = 0  # ticks whose data was older than the tiles' margin covers
        self._view: TileView | NearView | None = None  # the state, once the world told how
        self._geometry: tuple[float, tuple[float, float], float] | None = None
        self._events = (  # its own events and the run's, not every agent's
            transport.subscribe(keys.agent_events_key(w, config.id), capacity=256),
            transport.subscribe(keys.run_events_key(w), capacity=16),
        )
        self._changes = transport.subscribe(keys.map_changes_key(w), capacity=64)
        self._keeper: Any = None  # swarm.agent.replan.PathKeeper, once planned
        self._world_alive = transport.subscribe_liveliness(keys.world_alive_key(w), history=True)
        self._phase = "spawn"
        self._started = clock()
        self._start = config.start
        self._goal = np.array(config.goal, dtype=np.float64)  # what AgentState takes, once
        self._query: PendingQuery | None = None
        self._reply: m.SpawnReply | None = None
        self._token: Any = None
        self._controller: Any = None
        self._last_tick = -1
        self._traffic0: tuple[int, int] | None = None  # what came before the clock started
        self._last_state_wall = self._last_poll = clock()
        self._ack_since = 0.0
        self._acked = False
        self._final_code = EXIT_OK
        self._retry_at = -math.inf
        self._retry_delay = 0.2
        self._world_up = False
        self._orphan_since = 0.0
        self._backoff = 0.2
        self._last_position: tuple[float, float] | None = None
        self._sent: list[tuple[float, NDArray[np.float64]]] = []
        self._world_clock = ClockOffset()  # our wall clock minus the world's
        self._map_sent = 0.0
        self._pinger = Pinger(transport, keys.stats_key(w))

    # ------------------------------------------------------------------ main step
    def poll(self) -> int | None:
        """Advance as far as possible without blocking; the exit status once done."""
        if self.exit_code is not None:
            return self.exit_code
        now = self.clock()
        if now - self._last_poll > 1.0:  # we did not listen (planning, a freeze): not the world's
            self._last_state_wall += now - self._last_poll  # silence, which only counts listening
        self._last_poll = now
        self._read_events()
        if self.exit_code is not None:
            return self.exit_code
        for change in self._world_alive.drain():
            self._world_up = change.alive
            if not change.alive and self._phase in ("map", "run"):
                self._orphan(now, "its liveliness token vanished")
            elif not change.alive and self._phase == "ack":
                return self._exit(self._final_code, self.reason)
        phase = self._phase
        if phase == "spawn":
            self._poll_spawn(now)
        elif phase == "map":
            self._poll_map(now)
        elif phase == "run":
            self._poll_run(now)
        elif phase == "ack":
            self._poll_ack(now)
        elif phase == "orphan":
            self._poll_orphan(now)
        return self.exit_code

    def next_wakeup(self) -> float:
        """Wall seconds the driver may sleep (it also wakes when something arrives)."""
        phase = self._phase
        if phase == "spawn":
            if self._query is not None:
                return 0.05  # a reply does not ring the doorbell: look again soon
            return max(0.0, min(2.0, self._retry_at - self.clock()))
        if phase in ("map", "ack"):
            return 0.02
        if phase == "orphan":
            return self._backoff
        if self._view is not None and self._reply is not None:
            due = self._view.next_deadline(self._reply.mode == "lockstep") - self.clock()
            return max(0.0, min(0.5, due))
        return 0.5

    def _exit(self, code: int, reason: str = "") -> int:
        self.exit_code = code
        self.reason = reason
        return code

    def _read_events(self) -> None:
        c = self.config
        for item in [x for sub in self._events for x in sub.drain()]:
            try:
                ev = m.decode(item.payload)
            except m.MessageError as exc:
                self.drops.drop(exc, item.key)
                continue
            if not isinstance(ev, m.Event) or self._phase == "spawn":
                continue
            if ev.kind == "ended":
                if self._phase == "ack":
                    self._exit(self._final_code, self.reason)
                else:
                    self._exit(EXIT_NOT_ARRIVED, f"the run ended ({ev.detail}) before arrival")
                return
            if ev.agent != c.id:
                continue
            want = "arrived" if self._final_code == EXIT_OK else "no_path"
            if self._phase == "ack" and ev.kind == want:
                self._acked = True
            elif ev.kind in ("lost", "failed") and self._phase in ("map", "run"):
                self._exit(EXIT_NOT_ARRIVED, f"declared lost by the world: {ev.detail}")
                return

    def _request(self) -> m.SpawnRequest:
        c = self.config
        return m.SpawnRequest(c.id, self._start, c.goal, c.radius, c.max_speed, c.controller,
                              c.pid, _HOST)  # fmt: skip

    def _poll_spawn(self, now: float) -> None:
        c = self.config
        if self._query is None:
            if now < self._retry_at:
                return
            self._query = self.transport.query(
                keys.spawn_key(c.world), m.encode(self._request()), c.spawn_timeout
            )
            return
        replies = self._query.poll()
        if replies is None:
            return
        self._query = None
        for raw in replies:
            try:
                msg = m.decode(raw)
            except m.MessageError as exc:
                self.drops.drop(exc, keys.spawn_key(c.world))
                continue
            if isinstance(msg, m.SpawnReply) and msg.id == c.id:
                if not msg.accepted:
                    if self.respawns and self._controller is not None and "already" in msg.reason:
                        self._resume(now)  # the world never went away: it still has our body
                        return
                    bad = msg.bad_input and not self.respawns  # start or goal wrong: exit 2
                    self._exit(
                        EXIT_BAD_INPUT if bad else EXIT_NOT_ARRIVED, f"spawn refused: {msg.reason}"
                    )
                    return
                self._reply = msg
                self._watch_tiles(msg)
                log.info(f"agent {c.id}: spawned at {self._start} in world {c.world!r} (t = "
                         f"{msg.time:.2f} s, {msg.mode} clock)")  # fmt: skip
                if self._token is None:
                    self._token = self.transport.declare_token(keys.alive_key(c.world, c.id))
                self._query = self.transport.query(keys.map_key(c.world), b"", c.spawn_timeout)
                self._map_sent = now
                self._phase = "map"
                return
        if self.respawns and now - self._orphan_since > c.world_gone_timeout:
            self._exit(EXIT_NOT_ARRIVED, f"world gone: no world {c.world!r} came back in "
                       f"{c.world_gone_timeout:g} s")  # fmt: skip
            return
        if not self.respawns and now - self._started > c.connect_timeout:
            self._exit(
                EXIT_NOT_ARRIVED, f"world {c.world!r} not found (no answer to the spawn request)"
            )
            return
        # Nobody answered yet (world not up): ask again after a bounded back-off.
        self._retry_at = now + self._retry_delay
        self._retry_delay = min(2.0, self._retry_delay * 1.5)

    def _poll_map(self, now: float) -> None:
        c = self.config
        assert self._query is not None and self._reply is not None
        replies = self._query.poll()
        if replies is None:
            return
        self._query = None
        if replies:
            self._world_clock.observe_round_trip(now - self._map_sent, now)
        grid_msg = None
        for raw in replies:
            try:
                msg = m.decode(raw)
            except m.MessageError as exc:
                self.drops.drop(exc, keys.map_key(c.world))
                continue
            if isinstance(msg, m.MapData):
                grid_msg = msg
        if grid_msg is None:
            self._orphan(now, "no map")
            return
        from swarm.agent.replan import MapFollower, PathKeeper
        from swarm.control.registry import DEFAULT_CONTROLLER, make_controller

        name = c.controller or self._reply.controller or DEFAULT_CONTROLLER
        params = (
            dict(self._reply.params)
            if not c.controller or c.controller == self._reply.controller
            else {}
        )
        params.update(c.params)

        def publish(path: Any, seconds: float, replan: bool) -> None:
            plan = m.Plan(c.id, path.waypoints, path.length, keeper.follower.version, seconds,
                          replan)  # fmt: skip
            self.transport.publish(keys.plan_key(c.world, c.id), m.encode(plan))

        keeper = PathKeeper(
            MapFollower(grid_msg.to_grid(), grid_msg.version, c.radius),
            lambda path, grid: make_controller(name, path=path, grid=grid, params=params),
            publish,
            lambda: self.transport.query(keys.map_key(c.world), b"", c.spawn_timeout),
            c.goal,
            name=c.id,
        )
        t0 = time.perf_counter()
        error = keeper.first(self._start)
        if error:
            self._send(self._last_tick, (0.0, 0.0), "no_path", f"no path: {error}")
            self._final(EXIT_NOT_ARRIVED, error, now)
            return
        path = keeper.path
        log.info(f"agent {c.id}: planned {path.length:.2f} m ({len(path.waypoints)} waypoints) "
                 f"to {c.goal} in {(time.perf_counter() - t0) * 1e3:.0f} ms (with the map's "
                 "inflation and loading the compiled planner)")  # fmt: skip
        self._keeper = keeper
        self._controller = keeper.controller
        if self._view is not None and self._reply is not None:
            reach = self._reach(float(self._controller.neighbour_radius))
            if isinstance(self._view, NearView) and not self._view.reaches(reach):
                self._view.close()  # a neighbourhood is too small for this controller
                self._view = self._new_view(self._reply, reach)
                self._view.follow(self._start[0], self._start[1], -2)
            self._view.set_reach(reach)
        self._phase = "run"
        self._last_state_wall = now
        self._poll_run(now)

    # ------------------------------------------------------------------ world gone
    def _orphan(self, now: float, why: str) -> None:
        """The world is gone: stop, and wait (bounded back-off) for it to come back."""
        c = self.config
        log.warning(f"agent {c.id}: world gone ({why}); waiting up to {c.world_gone_timeout:g} "
                    f"s for a world {c.world!r} to come back")  # fmt: skip
        self._phase = "orphan"
        self._orphan_since = now
        self._backoff = 0.2
        self._query = None
        if self._view is not None:
            self._view.discard()  # states sent before it went do not say it is back

    def _resume(self, now: float) -> None:
        log.info("agent %s: the world still has our body; going on", self.config.id)
        self._phase = "run"
        self._last_state_wall = now

    def _poll_orphan(self, now: float) -> None:
        c = self.config
        back = self._world_up
        view = self._view
        if view is not None and view.receive(self.drops, now):
            own = view.ready(now, lockstep=False)
            if own is not None and self._controller is not None and own.tick >= self._last_tick:
                self._resume(now)  # states again, with our body: only a hiccup
                return
            back = True
        if back:
            # A restarted world has no bodies: ask again where we last were.
            if self._last_position is not None:
                self._start = self._last_position
            self.respawns += 1
            self._phase = "spawn"
            self._retry_at = now
            self._retry_delay = 0.2
            self._last_tick = -1
            if view is not None:
                view.forget()
            self._sent.clear()
            self._world_clock.reset()  # a new world, perhaps on another host
            log.info("agent %s: world back; re-spawning at %s", c.id, self._start)
            return
        if now - self._orphan_since > c.world_gone_timeout:
            self._exit(EXIT_NOT_ARRIVED, f"world gone: no world {c.world!r} for "
                       f"{c.world_gone_timeout:g} s")  # fmt: skip
            return
        self._backoff = min(2.0, self._backoff * 2.0)

    # ------------------------------------------------------------------ driving
    def _poll_run(self, now: float) -> None:
        c = self.config
        view = self._view
        assert view is not None and self._reply is not None
        clock, wall = self._world_clock, self.wall()
        mine = view.mine
        cpu0 = time.thread_time()
        view.receive(self.drops, now, lambda stamp: clock.observe(stamp, wall, now))
        self.cpu.add("receive", time.thread_time() - cpu0)
        if view.mine > mine:  # states with our body: the world (ours) is there
            self._last_state_wall = now
        elif (isinstance(view, NearView) and not view.heard and self._world_up
              and now - self._last_state_wall > 2.0):  # fmt: skip
            # Nothing on the neighbourhood key (a router whose access control predates them?)
            # while the world is there: follow the tiles instead.
            log.warning("agent %s: no neighbourhood message in 2 s; following the tiles (does "
                        "the router allow swarm/*/near/*/*?)", c.id)  # fmt: skip
            view.close()
            self._view = view = self._new_view(self._reply, view.reach, near=False)
            x, y = self._last_position if self._last_position is not None else self._start
            view.follow(x, y, -2)
            self._last_state_wall = now
        elif self._last_tick >= 0 and now - self._last_state_wall > c.world_timeout:
            # The token is the world's presence (its DELETE arrives at once); silence alone is
            # only a fallback, with a long timeout: a world on a loaded machine, or holding its
            # lockstep clock, can stall for seconds. Before the first state only the token tells.
            self._orphan(now, f"no state for {c.world_timeout:g} s")
            return
        self._poll_ping(now)
        if self._last_tick >= 0 and view.foreign:  # bodies are never removed: another world
            self._orphan(now, "a world without our body took its place")
            return
        latest = view.ready(now, lockstep=self._reply.mode == "lockstep")
        if latest is None or latest.tick <= self._last_tick:
            return
        k = latest.ids.index(c.id)
        if self._traffic0 is None and latest.tick > 0:
            self._traffic0 = view.traffic()
        self._last_tick = latest.tick
        flags = int(latest.flags[k])
        if flags & m.FLAG_PARKED and not flags & m.FLAG_ACTIVE:
            self._exit(EXIT_NOT_ARRIVED, "declared lost by the world (its body is parked)")
            return
        if self._keeper is not None:
            self._follow_map((float(latest.positions[k, 0]), float(latest.positions[k, 1])))
            if self._keeper.waiting:
                self._send(latest.tick, (0.0, 0.0), "running", self._keeper.waiting)
                return
        cpu0 = time.thread_time()
        self._drive(latest, k, now)
        view.follow(float(latest.positions[k, 0]), float(latest.positions[k, 1]), latest.tick)
        self.cpu.add("other", time.thread_time() - cpu0)  # control and send taken out below

    def _reach(self, neighbour_radius: float) -> float:
        """How far around itself [m] the agent must receive its peers."""
        return max(neighbour_radius, 0.0) + self.config.tile_margin

    def _watch_tiles(self, reply: m.SpawnReply) -> None:
        """Follow the state tiles the world's ``reply`` describes, around the start."""
        geometry = (reply.tile_size, reply.tile_origin, reply.near_size)
        if self._view is not None and self._geometry != geometry:
            self._view.close()  # a restarted world with other tiles
            self._view = None
        if self._view is None:
            radius = reply.neighbour_radius
            if self._controller is not None:
                radius = float(self._controller.neighbour_radius)
            self._view = self._new_view(reply, self._reach(radius))
            self._geometry = geometry
        self._view.follow(self._start[0], self._start[1], -2)

    def _new_view(
        self, reply: m.SpawnReply, reach: float, near: bool = True
    ) -> TileView | NearView:
        """The world's neighbourhood key when it sends them, they reach far enough and
        ``near``  (:mod:`swarm.agent.near`), the tiles otherwise (:mod:`swarm.agent.tiles`)."""
        c = self.config
        if near and reply.tile_size > 0 and reply.near_size > 0:
            view = NearView(self.transport, c.world, c.id, size=reply.near_size,
                            origin=reply.tile_origin, reach=reach,
                            hysteresis=c.tile_hysteresis)  # fmt: skip
            if view.reaches(reach):
                return view
        return TileView(self.transport, c.world, c.id, size=reply.tile_size,
                        origin=reply.tile_origin, reach=reach, hysteresis=c.tile_hysteresis,
                        wait=c.tile_wait)  # fmt: skip

    def _follow_map(self, position: tuple[float, float]) -> None:
        """Take the world's map changes; replan when one cuts the path (swarm.agent.replan)."""
        changes = []
        for item in self._changes.drain():
            try:
                msg = m.decode(item.payload)
            except m.MessageError as exc:
                self.drops.drop(exc, item.key)
                continue
            if isinstance(msg, m.MapChange):
                changes.append(msg)
        self._keeper.follow(sorted(changes, key=lambda ch: ch.version), position)
        self._controller = self._keeper.controller

    def _age(self, st: m.State) -> float:
        """How old ``st`` is now [s, simulated]: the world's wall stamp against our wall clock
        corrected by the estimated offset between the two (:mod:`swarm.agent.clock`); 0 in
        lockstep, where the world waits for us, or without a stamp."""
        assert self._reply is not None
        if self._reply.mode != "realtime" or st.stamp <= 0:
            return 0.0
        return self._world_clock.age(st.stamp, self.wall()) * self._reply.realtime_factor

    def _poll_ping(self, now: float) -> None:
        """Realtime: a round trip to the world now and then bounds the one-way delay."""
        assert self._reply is not None
        if self._reply.mode == "realtime":
            rtt = self._pinger.poll(now)
            if rtt is not None:
                self._world_clock.observe_round_trip(rtt, now)

    def _drive(self, latest: m.State, k: int, now: float) -> None:
        c = self.config
        assert self._reply is not None
        pos = latest.positions
        goal = self._goal
        self._last_position = (float(pos[k, 0]), float(pos[k, 1]))
        measured = AgentState(c.id, pos[k], latest.velocities[k], float(latest.radii[k]),
                              c.max_speed, goal)  # fmt: skip
        if self._controller.arrived(measured):
            log.info("agent %s: arrived in %.1f s", c.id, latest.time - self._reply.time)
            self._send(latest.tick, (0.0, 0.0), "arrived")
            self._final(EXIT_OK, "arrived", now)
            return
        age = self._age(latest)
        t_now = latest.time + age  # the agent's estimate of the world's time now
        self.ages.append(age)
        assert self._view is not None
        held = self._view.peers(t_now, c.peer_timeout, float(pos[k, 0]), float(pos[k, 1]))
        ids, pvel = held.ids, held.velocities
        if self._keeper is not None and self._keeper.watch(t_now, self._last_position, held):
            self._controller = self._keeper.controller  # around robots parked in the way
        me = measured
        compensate = c.compensation and age > 0
        if compensate:
            p_me, v_me = predict_own(pos[k], latest.velocities[k], latest.time, t_now, self._sent,
                                     c.max_accel)  # fmt: skip
            me = AgentState(c.id, p_me, v_me, measured.radius, c.max_speed, goal, age)
        # The peers' ages and, when compensating, where they can be now (one compiled call:
        # swarm.agent.peers_numba.peer_state, twin of swarm.agent.predict.compensate_peers).
        itself = getattr(getattr(self._controller, "params", None), "extrapolate_peers", 0)
        ppos, prad, pages, n_movers = peer_state(
            held.positions, pvel, held.radii, held.times, t_now, held.flags, c.max_accel,
            c.uncertainty_cap, not itself, compensate, m.FLAG_PARKED, m.FLAG_MOVER,
        )  # fmt: skip
        if 0 < age <= c.stop_age:  # did the tiles cover every peer that can now be near?
            shift = math.hypot(float(me.position[0] - pos[k, 0]), float(me.position[1] - pos[k, 1]))
            need = float(self._controller.neighbour_radius) + latest.vmax * age + shift
            if not self._view.covers(float(pos[k, 0]), float(pos[k, 1]), need):
                self.coverage_short += 1
        # Every fresh peer goes to the controller, which selects its neighbours itself
        # (swarm.control.neighbours). Without compensation the agent is blind to the age of its
        # data (ages 0), so a controller that extrapolates by age does not compensate either.
        shown_ages = pages if c.compensation else np.zeros(len(ids))
        if n_movers:  # people yield to no one (swarm.control.movers)
            from swarm.control.movers import as_seen_by

            movers = ((held.flags & m.FLAG_MOVER) != 0).tolist()
            prad = as_seen_by(self._controller, me, ppos, pvel, prad, movers,
                              1.0 / self._reply.rate + pages)  # fmt: skip
        peers = Neighbours(tuple(ids), ppos, pvel, prad, shown_ages)
        if age > c.stop_age:
            v = np.zeros(2)  # too old to act on: stop and wait for fresh data
        else:
            cpu0 = time.thread_time()
            v = np.asarray(self._controller.command(me, peers, t_now), dtype=np.float64)
            self._spent("control", time.thread_time() - cpu0)
            if v.shape != (2,) or not (math.isfinite(v[0]) and math.isfinite(v[1])):
                v = np.zeros(2)
        # The world may hold this command for the period the safety filter assumed (the control
        # period, or the last interval between two commands when longer, as the filter's own
        # period), then brakes until a newer one comes (swarm.wire.messages.Command.hold).
        params = getattr(self._controller, "params", None)
        hold = max(1.0 / self._reply.rate, float(getattr(params, "control_period", 0.0)))
        if self._sent and 0.0 < t_now - self._sent[-1][0] < 1.0:
            hold = max(hold, t_now - self._sent[-1][0])
        self._sent.append((t_now, v))
        horizon = latest.time - 2.0
        while len(self._sent) > 1 and self._sent[1][0] < horizon:
            self._sent.pop(0)
        cpu0 = time.thread_time()
        self._send(latest.tick, (float(v[0]), float(v[1])), "running", hold=hold)
        self._spent("send", time.thread_time() - cpu0)
        self.ticks_answered += 1
        self.cpu.ticks += 1

    def _spent(self, part: str, seconds: float) -> None:
        """``seconds`` of a tick's CPU on ``part``, taken out of the tick's ``other``."""
        self.cpu.add(part, seconds)
        self.cpu.add("other", -seconds)

    def _send(
        self, tick: int, v: tuple[float, float], status: str, reason: str = "", hold: float = 0.0
    ) -> None:
        c = self.config
        cmd = m.Command(c.id, max(tick, 0), v, status, reason, hold)  # type: ignore[arg-type]
        self.transport.publish(keys.cmd_key(c.world, c.id), m.encode(cmd))

    def _final(self, code: int, reason: str, now: float) -> None:
        """Wait for the world to confirm our final status before exiting."""
        self._final_code = code
        self.reason = reason
        self._phase = "ack"
        self._ack_since = now

    def _poll_ack(self, now: float) -> None:
        if self._acked or now - self._ack_since > self.config.ack_timeout:
            self._exit(self._final_code, self.reason)

    def traffic(self) -> tuple[int, int]:
        """``(messages, bytes)`` of state the agent received since the clock started (the
        start-up's repeated tick 0 is not what a tick costs)."""
        n, b = self._view.traffic() if self._view is not None else (0, 0)
        n0, b0 = self._traffic0 or (0, 0)
        return (n - n0, b - b0)

    def close(self) -> None:
        """Withdraw the token and close the transport."""
        try:
            if self._token is not None:
                self._token.undeclare()
        finally:
            self.transport.close()


def run_agent(agent: AgentProcess, should_stop: Callable[[], bool] = lambda: False) -> int:
    """Drive ``agent`` until it is done; returns its exit status (reason on stderr when not
    arrived). Sleeps in ``transport.wait`` between polls."""
    try:
        while True:
            code = agent.poll()
            if code is not None:
                break
            if should_stop():
                code = agent._exit(EXIT_NOT_ARRIVED, "stopped by a signal")
                break
            agent.transport.wait(agent.next_wakeup())
    finally:
        agent.close()
    return report_exit(agent, code)
