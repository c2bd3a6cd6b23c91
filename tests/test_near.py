"""Neighbourhood messages: one message per agent and tick holding everything around it.

The guarantees under test: the world's neighbourhood message of tile T holds exactly the bodies
of the 5 x 5 tiles around T and goes out for exactly the tiles next to an agent's that someone
subscribes to;
an agent following its key (:class:`swarm.agent.near.NearView`) is ready every tick from one
message, hands over to the next tile without missing a tick, does not churn on a border, and is
given every peer within its reach; the world sends a tile's own message only to someone who
subscribes to it.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from swarm.agent.near import NearView
from swarm.transport.inproc import InProcBus
from swarm.wire import keys
from swarm.wire import messages as m
from swarm.wire import near as nr
from swarm.wire import tiles as t
from world.broadcast import StateBroadcast

ORIGIN = (0.0, 0.0)


def _state(n: int, span: float, seed: int, tick: int = 7) -> m.State:
    rng = np.random.default_rng(seed)
    flags = np.full(n, m.FLAG_ACTIVE, dtype=np.uint8)
    flags[rng.random(n) < 0.2] |= m.FLAG_MOVER  # a few people
    return m.State(tick, tick * 0.05, tuple(f"b{i}" for i in range(n)),
                   rng.uniform(-span, span, (n, 2)), rng.normal(size=(n, 2)),
                   rng.uniform(0.2, 0.4, n), flags, stamp=3.0, vmax=1.5)  # fmt: skip


def _outside(x: float, y: float, tile: tuple[int, int], size: float) -> float:
    x0, y0 = tile[0] * size, tile[1] * size
    return max(x0 - x, x - (x0 + size), y0 - y, y - (y0 + size), 0.0)


@pytest.mark.parametrize("seed", range(6))
def test_each_message_holds_the_5x5_tiles_and_goes_out_where_wanted(seed: int) -> None:
    size = 4.0
    full = _state(120, 30.0, seed)
    rng = np.random.default_rng(seed + 100)
    agents = [i for i in range(120) if not full.flags[i] & m.FLAG_MOVER]
    tiles_of = t.tiles_of(full.positions, ORIGIN, size)
    # the candidates: the tiles next to an agent's (people need no neighbourhood), by brute force
    near = {(int(tiles_of[i, 0]) + dx, int(tiles_of[i, 1]) + dy)
            for i in agents for dx in (-1, 0, 1) for dy in (-1, 0, 1)}  # fmt: skip
    assert {tuple(x) for x in nr.near_tiles(full.positions[agents], ORIGIN, size).tolist()} == near
    wanted = {x for x in near if rng.random() < 0.5} | {(99, 99)}  # (99, 99): no agent near
    sent = nr.encode_near(full, ORIGIN, size, lambda x: x in wanted)
    parts = {tile: m.decode(data) for tile, data in sent}
    assert set(parts) == wanted - {(99, 99)}
    for tile, msg in parts.items():
        assert isinstance(msg, m.State)
        assert nr.parse_near(msg.tile) == tile and msg.tiles == len(parts)
        assert (msg.tick, msg.time, msg.stamp, msg.vmax) == (7, full.time, 3.0, 1.5)
        dx, dy = np.abs(tiles_of[:, 0] - tile[0]), np.abs(tiles_of[:, 1] - tile[1])
        block = np.flatnonzero((dx <= nr.NEAR_SPAN) & (dy <= nr.NEAR_SPAN)).tolist()
        assert sorted(msg.order.tolist()) == block  # every body of the block, once
        for j, i in enumerate(msg.order.tolist()):  # each with its own data
            assert msg.ids[j] == full.ids[i]
            assert np.array_equal(msg.positions[j], full.positions[i])
            assert np.array_equal(msg.velocities[j], full.velocities[i])
            assert msg.radii[j] == full.radii[i] and msg.flags[j] == full.flags[i]
    every = {tile for tile, _ in nr.encode_near(full, ORIGIN, size)}  # without a filter
    assert every == near


def test_near_keys_and_names() -> None:
    from swarm.transport.base import key_matches

    assert keys.near_key("w", -2, 5) == "swarm/w/near/-2/5"
    assert key_matches(keys.near_wildcard("w"), keys.near_key("w", 3, 4))
    assert not key_matches(keys.state_wildcard("w"), keys.near_key("w", 3, 4))
    assert nr.parse_near(nr.near_name((3, -4))) == (3, -4)
    assert nr.parse_near("3/4") is None and nr.parse_near("near/a/b") is None


def _world(bus: InProcBus) -> StateBroadcast:
    return StateBroadcast(bus.endpoint(), "w", ORIGIN, 8.0, 4.0)


def _tick(k: int, me: tuple[float, float], others: np.ndarray) -> m.State:
    pos = np.vstack([me, others])
    n = len(pos)
    return m.State(k, k * 0.05, ("me", *[f"p{i}" for i in range(n - 1)]), pos,
                   np.zeros((n, 2)), np.full(n, 0.3),
                   np.full(n, m.FLAG_ACTIVE, dtype=np.uint8))  # fmt: skip


def test_an_agent_crossing_tiles_is_ready_every_tick_and_sees_every_peer_in_reach() -> None:
    """An agent drives across four tiles (through a corner, then back along a border) among
    a crowd: every tick is ready from the messages of that tick, every body within the reach
    is among its peers, and it holds at most two subscriptions (one during a hand-over)."""
    bus = InProcBus()
    world = _world(bus)
    view = NearView(bus.endpoint(), "w", "me", size=4.0, origin=ORIGIN, reach=6.0)
    drops = m.DropCounter("t")
    rng = np.random.default_rng(3)
    crowd = rng.uniform(-4.0, 28.0, (150, 2))
    path = [(2.0 + 0.06 * k, 2.0 + 0.06 * k) for k in range(300)]  # through (8, 8), (16, 16)
    path += [(20.0 - 0.05 * k, 16.0 + 0.3 * math.sin(0.2 * k)) for k in range(300)]
    view.follow(*path[0], -2)
    most = 0
    for k, me in enumerate(path, start=1):
        st = _tick(k, me, crowd)
        world.publish(st)
        view.receive(drops, 0.0)
        own = view.ready(0.0, lockstep=False)
        assert own is not None and own.tick == k, k
        peers = view.peers(st.time, 1.0, *me)
        near = {f"p{i}" for i, p in enumerate(crowd) if math.dist(p, me) <= 6.0}
        assert near == set(peers.ids), (k, near ^ set(peers.ids))
        assert list(peers.ids) == sorted(peers.ids, key=lambda s: int(s[1:]))  # body order
        assert view.covers(*me, 6.0)
        view.follow(*me, k)
        most = max(most, len(view.subs))
    assert most == 2
    assert drops.total == 0


def test_a_border_agent_does_not_churn() -> None:
    bus = InProcBus()
    world = _world(bus)
    view = NearView(bus.endpoint(), "w", "me", size=4.0, origin=ORIGIN, reach=6.0,
                    hysteresis=1.0)  # fmt: skip
    drops = m.DropCounter("t")
    view.follow(16.0, 16.0, -2)
    for k in range(1, 400):  # wobbling 0.8 m around a tile corner
        me = (16.0 + 0.8 * math.sin(0.3 * k), 16.0 + 0.8 * math.cos(0.3 * k))
        world.publish(_tick(k, me, np.zeros((0, 2))))
        view.receive(drops, 0.0)
        assert view.ready(0.0, lockstep=False) is not None
        view.follow(*me, k)
    assert view.changes == 1 and len(view.subs) == 1
    x0, y0 = me
    for k in range(400, 440):  # a real move (to 16.2, 12.5) does hand over
        f = (k - 399) / 40
        me = (x0 + (16.2 - x0) * f, y0 + (12.5 - y0) * f)
        world.publish(_tick(k, me, np.zeros((0, 2))))
        view.receive(drops, 0.0)
        assert view.ready(0.0, lockstep=False) is not None
        view.follow(*me, k)
    assert view.current == (4, 3) and len(view.subs) == 1 and view.changes == 3


def test_an_agent_that_lost_its_tile_looks_everywhere_and_finds_itself() -> None:
    """A starved agent that moved far beyond the tiles next to its own gets no message with
    its body; after LOST_TICKS ticks it takes every neighbourhood, finds itself, and follows its
    new tile."""
    from swarm.agent.tiles import LOST_TICKS

    bus = InProcBus()
    world = _world(bus)
    view = NearView(bus.endpoint(), "w", "me", size=4.0, origin=ORIGIN, reach=6.0)
    drops = m.DropCounter("t")
    others = np.array([[3.0, 3.0]])
    view.follow(2.0, 2.0, -2)
    world.publish(_tick(1, (2.0, 2.0), others))
    view.receive(drops, 0.0)
    assert view.ready(0.0, lockstep=False) is not None
    k = 2
    while view.ready(0.0, lockstep=False) is None:  # it is at (40, 40) now
        world.publish(_tick(k, (40.0, 40.0), others))
        view.receive(drops, 0.0)
        k += 1
        assert k < LOST_TICKS + 5
    view.follow(40.0, 40.0, k)
    world.publish(_tick(k, (40.0, 40.0), others))
    view.receive(drops, 0.0)
    own = view.ready(0.0, lockstep=False)
    assert own is not None and own.tick == k and nr.parse_near(own.tile) == (10, 10)
    assert set(view.subs) == {(10, 10)}


def test_the_world_sends_a_tile_only_to_whoever_subscribes_to_it() -> None:
    bus = InProcBus()
    world = _world(bus)
    listener = bus.endpoint()
    st = _state(40, 20.0, 1)
    nonempty = {tuple(x) for x in t.tiles_of(st.positions, ORIGIN, 8.0).tolist()}
    every = listener.subscribe(keys.state_tiles_wildcard("w"), capacity=256)
    world.publish(st)
    assert len(every.drain()) == len(nonempty) == world.tiles  # an observer has every tile
    every.close()
    one = sorted(nonempty)[0]
    only = listener.subscribe(keys.state_tile_key("w", *one), capacity=16)
    world.publish(st)
    got = [m.decode(x.payload) for x in only.drain()]
    assert [g.tile for g in got if isinstance(g, m.State)] == [t.tile_name(one)]
    assert isinstance(got[0], m.State) and got[0].tiles == len(nonempty)  # still the count
    # the tiles and neighbourhoods nobody subscribes to are not sent: only this one
    assert world.sent == 1
    agent_at = st.positions[int(np.flatnonzero((st.flags & m.FLAG_MOVER) == 0)[0])]
    mine = t.tile_of(float(agent_at[0]), float(agent_at[1]), ORIGIN, 4.0)
    hood = listener.subscribe(keys.near_key("w", *mine), capacity=16)
    world.publish(st)
    assert world.sent == 2 and [m.decode(x.payload).tile for x in hood.drain()] == [  # type: ignore[union-attr]
        nr.near_name(mine)
    ]


def test_an_agent_that_hears_no_neighbourhood_follows_the_tiles() -> None:
    """A world that says it sends neighbourhoods, but none arrive (a router whose access
    control predates them): after 2 s with the world there, the agent follows the tiles and
    drives."""
    from swarm.agent.process import AgentConfig, AgentProcess
    from swarm.agent.tiles import TileView
    from swarm.core.grid import OccupancyGrid

    bus = InProcBus()
    world = bus.endpoint()
    spawn = world.serve(keys.spawn_key("w"))
    maps = world.serve(keys.map_key("w"))
    cmds = world.subscribe(keys.cmd_wildcard("w"), capacity=64)
    token = world.declare_token(keys.world_alive_key("w"))
    grid = OccupancyGrid(np.zeros((200, 200), dtype=bool), resolution=0.1, source="open 20 m")
    now = [0.0]
    agent = AgentProcess(AgentConfig("me", (4.0, 4.0), (12.0, 4.0), world="w"), bus.endpoint(),
                         clock=lambda: now[0])  # fmt: skip
    reply = m.SpawnReply("me", True, mode="lockstep", tile_size=8.0, near_size=4.0)
    tiles_only = StateBroadcast(world, "w", ORIGIN, 8.0, 0.0)
    answered: list[int] = []
    for k in range(200):
        now[0] = 0.05 * k
        for q in spawn.drain():
            q.reply(m.encode(reply))
        for q in maps.drain():
            q.reply(m.encode(m.MapData.from_grid(grid)))
        tiles_only.publish(_tick(k, (4.0, 4.0), np.array([[6.0, 4.0]])))
        agent.poll()
        answered += [c.tick for c in map(m.decode, (x.payload for x in cmds.drain()))
                     if isinstance(c, m.Command)]  # fmt: skip
    assert isinstance(agent._view, TileView)
    assert answered and max(answered) > 150  # it drives from the tiles
    agent.close()
    token.undeclare()


def test_the_heartbeat_reaches_an_agent_that_subscribed_after_the_tick() -> None:
    """The world repeats its last tick while it waits (start-up, lockstep): built anew for who
    listens now, so an agent that subscribed to its neighbourhood after the tick was sent gets
    it (before, the repeat resent the bytes of the tick, which had no message for that tile)."""
    bus = InProcBus()
    world = _world(bus)
    st = _tick(0, (5.0, 5.0), np.array([[6.0, 5.0]]))
    world.publish(st)  # nobody listens yet
    view = NearView(bus.endpoint(), "w", "me", size=4.0, origin=ORIGIN, reach=6.0)
    view.follow(5.0, 5.0, -2)
    world.repeat()
    view.receive(m.DropCounter("t"), 0.0)
    own = view.ready(0.0, lockstep=True)
    assert own is not None and own.tick == 0 and view.peers(0.0, 1.0, 5.0, 5.0).ids == ["p0"]


def test_a_starved_world_is_slow_not_a_silence() -> None:
    """A world starved of CPU ticks seconds apart: its silence is not the agent's being lost.
    The first stall looks like one (the full state is taken, and let go with the next tick);
    from then on the silence is measured in the world's own intervals, so the agent keeps its
    neighbourhood (among 1000 agents on two cores every slow tick made agents take the full
    state, which the world then had to build and send: 3.0 x the bytes per agent tick of 100
    agents). It drives every tick that comes."""
    from swarm.agent.near import LOST_SILENCE

    bus = InProcBus()
    world = _world(bus)
    view = NearView(bus.endpoint(), "w", "me", size=4.0, origin=ORIGIN, reach=6.0)
    drops = m.DropCounter("t")
    crowd = np.random.default_rng(5).uniform(20.0, 100.0, (400, 2))
    view.follow(2.0, 2.0, -2)
    now, driven = 0.0, []
    for k in range(1, 30):
        period = 0.05 if k < 5 else 0.8  # then the world falls behind: 0.8 s between ticks
        world.publish(_tick(k, (2.0, 2.0), crowd))
        view.receive(drops, now)
        own = view.ready(now, lockstep=False)
        assert own is not None and own.tick == k
        driven.append(own.tick)
        assert view._all is None  # let go with the tick (or never taken)
        for dt in np.arange(0.05, period + 1e-9, 0.05):  # the agent polls in between
            assert view.ready(now + dt, lockstep=False) is None
            if k > 5:  # after the first stall
                assert view._all is None, f"took the full state {dt:.2f} s after tick {k}"
        now += period
    assert period > LOST_SILENCE
    assert driven and driven[-1] == 29


def test_losses_one_after_another_are_each_noticed_in_the_silence() -> None:
    """A loss skips ticks: it is not an interval of the world's pace, so the next loss is
    noticed as fast as the first (an interval measured from the agent's last sighting grew by
    each loss: 0.5, 1.5, 3.9 s). After a stall of the world the pace comes back with its ticks:
    3 s of healthy ticks later, three losses 3 ticks apart are each noticed within
    LOST_SILENCE."""
    from swarm.agent.near import LOST_SILENCE

    bus = InProcBus()
    world = _world(bus)
    view = NearView(bus.endpoint(), "w", "me", size=4.0, origin=ORIGIN, reach=6.0)
    drops = m.DropCounter("t")
    crowd = np.random.default_rng(5).uniform(20.0, 100.0, (400, 2))
    at, now, k = (2.0, 2.0), 0.0, 0
    view.follow(*at, -2)

    def tick(period: float) -> m.State | None:
        nonlocal now, k
        k += 1
        world.publish(_tick(k, at, crowd))
        view.receive(drops, now)
        own = view.ready(now, lockstep=False)
        now += period
        return own

    for _ in range(3):
        assert tick(0.05) is not None
    assert tick(2.0) is not None  # the world stalls for 2 s once
    for _ in range(60):  # 3 s of healthy ticks
        assert tick(0.05) is not None
    for lost_at in ((110.5, 2.0), (2.0, 110.5), (110.5, 110.5)):  # far from the crowd
        for _ in range(3):  # 3 ticks on the tile it follows now
            assert tick(0.05) is not None
        at, since = lost_at, now  # it is far away now: nothing comes on its tiles
        while (own := tick(0.05)) is None:
            assert now - since < LOST_SILENCE + 0.2, f"not found {now - since:.2f} s after"
        assert own.tile == ""  # found in the full state
        view.follow(*at, k)
        assert tick(0.05) is not None and view._all is None  # its new tile took over


def test_an_agent_nothing_is_sent_to_finds_itself_by_the_silence() -> None:
    """A starved agent that moved far away among a crowd, with nobody else near its old tile:
    the world sends nothing it follows, so no tick tells it that it is lost; after
    LOST_SILENCE without its body it takes the full state (one message, however many bodies),
    finds itself, follows its new tile and lets the full state go once that tile has it."""
    from swarm.agent.near import LOST_SILENCE

    bus = InProcBus()
    world = _world(bus)
    view = NearView(bus.endpoint(), "w", "me", size=4.0, origin=ORIGIN, reach=6.0)
    drops = m.DropCounter("t")
    crowd = np.random.default_rng(5).uniform(20.0, 100.0, (400, 2))
    view.follow(2.0, 2.0, -2)
    world.publish(_tick(1, (2.0, 2.0), crowd))
    view.receive(drops, 0.0)
    assert view.ready(0.0, lockstep=False) is not None
    now, k = 0.0, 2
    while True:  # it is at (60.5, 60.5) now, inside the crowd
        world.publish(_tick(k, (60.5, 60.5), crowd))
        view.receive(drops, now)
        own = view.ready(now, lockstep=False)
        if own is not None:
            break
        now += 0.05
        k += 1
        assert now < LOST_SILENCE + 0.5
    assert own.tile == "" and now > LOST_SILENCE  # the full state
    assert view.covers(60.5, 60.5, 6.0)
    assert set(view.peers(own.time, 1.0, 60.5, 60.5).ids) == {
        f"p{i}" for i, p in enumerate(crowd) if math.dist(p, (60.5, 60.5)) <= 6.0
    }
    view.follow(60.5, 60.5, k)
    for j in (1, 2):
        world.publish(_tick(k + j, (60.5, 60.5), crowd))
        view.receive(drops, now)
        own = view.ready(now, lockstep=False)
        assert own is not None and own.tick == k + j
    assert nr.parse_near(own.tile) == (15, 15) and set(view.subs) == {(15, 15)}
    assert view._all is None  # the full state let go


def test_a_hand_over_given_up_drops_its_tile() -> None:
    """An agent that went beyond the hysteresis and came back before the new tile brought
    anything keeps its tile and lets the new one go (it would cover less from there)."""
    bus = InProcBus()
    view = NearView(bus.endpoint(), "w", "me", size=4.0, origin=ORIGIN, reach=6.0,
                    hysteresis=1.0)  # fmt: skip
    view.follow(6.0, 6.0, -2)  # tile (1, 1)
    view.follow(9.2, 6.0, 1)  # 1.2 m beyond it: (2, 1) subscribed
    assert set(view.subs) == {(1, 1), (2, 1)} and view.pending == (2, 1)
    view.follow(8.5, 6.0, 2)  # back within 1 m of (1, 1)
    assert set(view.subs) == {(1, 1)} and view.pending is None and view.current == (1, 1)


@pytest.mark.parametrize("kind", ["near", "tiles"])
def test_what_came_before_the_world_went_does_not_pass_for_its_return(kind: str) -> None:
    """A tick received but not driven when the world's token went (its last broadcast, still
    in flight) is dropped with the rest: it once made an agent "resume" a world that was gone,
    then wait forever on a new world's states without its body. Only states with the agent's
    body count as the world being there (``mine``)."""
    from swarm.agent.tiles import TileView

    bus = InProcBus()
    world = _world(bus)
    me = bus.endpoint()
    view: NearView | TileView
    if kind == "near":
        view = NearView(me, "w", "me", size=4.0, origin=ORIGIN, reach=6.0)
    else:
        view = TileView(me, "w", "me", size=8.0, origin=ORIGIN, reach=6.0)
        world.tile_size, world.near_size = 8.0, 0.0
    drops = m.DropCounter("t")
    view.follow(5.0, 5.0, -2)
    world.publish(_tick(7, (5.0, 5.0), np.array([[6.0, 5.0]])))
    view.receive(drops, 0.0)
    assert view.mine == 1
    view.discard()  # the world's token went
    assert view.ready(0.0, lockstep=False) is None
    other = m.State(0, 0.0, ("p0",), [[6.0, 5.0]], [[0.0, 0.0]], [0.3],
                    np.full(1, m.FLAG_ACTIVE, dtype=np.uint8))  # fmt: skip
    world.publish(other)  # a new world, without our body (not spawned there yet)
    view.receive(drops, 0.1)
    assert view.mine == 1 and view.ready(0.1, lockstep=False) is None
