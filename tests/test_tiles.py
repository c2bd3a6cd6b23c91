"""The spatial key space: tile geometry, the per-tile messages, and what an agent receives.

The guarantee under test: an agent's controller is given every peer within its neighbour
radius, whatever the tiles -- agents standing exactly on tile borders and corners, one crossing
a corner diagonally, tiles smaller than the radius -- while it receives only the tiles around
it, not the whole swarm.
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np
import pytest

from swarm.agent.tiles import TileView
from swarm.control.controllers.dipole_flow import DipoleFlowController
from swarm.control.state import AgentState, FloatArray, Neighbours
from swarm.core.grid import OccupancyGrid
from swarm.runtime.inproc import run_inproc
from swarm.scenario.spec import AgentSpec, ControllerSpec, WorldSpec, make_scenario
from swarm.transport.inproc import InProcBus
from swarm.wire import keys
from swarm.wire import messages as m
from swarm.wire import tiles as t

# ------------------------------------------------------------------------------- geometry


def test_a_point_on_a_border_belongs_to_the_tile_above_and_right() -> None:
    assert t.tile_of(8.0, 8.0, (0.0, 0.0), 8.0) == (1, 1)
    assert t.tile_of(7.999, 8.0, (0.0, 0.0), 8.0) == (0, 1)
    assert t.tile_of(-0.5, 3.0, (0.0, 0.0), 8.0) == (-1, 0)
    assert t.tile_of(1.0, 1.0, (-2.0, 0.5), 2.0) == (1, 0)
    pts = np.array([[8.0, 8.0], [7.999, 8.0], [-0.5, 3.0]])
    assert t.tiles_of(pts, (0.0, 0.0), 8.0).tolist() == [[1, 1], [0, 1], [-1, 0]]


def test_tiles_within_is_closed_and_complete() -> None:
    rng = np.random.default_rng(0)
    for _ in range(200):
        x, y = rng.uniform(-20, 20, 2)
        r = float(rng.uniform(0, 9))
        size = float(rng.uniform(0.5, 6))
        got = t.tiles_within(x, y, r, (0.0, 0.0), size)
        lo, hi = math.floor((min(x, y) - r) / size) - 2, math.ceil((max(x, y) + r) / size) + 2
        brute = {(i, j) for i in range(lo, hi) for j in range(lo, hi)
                 if t.rect_distance(x, y, (i, j), (0.0, 0.0), size) <= r}  # fmt: skip
        assert got == brute
    # a tile exactly at the radius is in
    assert (1, 0) in t.tiles_within(6.0, 1.0, 2.0, (0.0, 0.0), 8.0)


def test_near_masks_match_a_brute_force() -> None:
    rng = np.random.default_rng(1)
    tiles = np.unique(rng.integers(-6, 6, (40, 2)), axis=0)
    occupied = {(int(a), int(b)) for a, b in tiles}
    for (tx, ty), mask in zip(tiles.tolist(), t.near_masks(tiles), strict=True):
        for dy in range(-t.NEAR_REACH, t.NEAR_REACH + 1):
            for dx in range(-t.NEAR_REACH, t.NEAR_REACH + 1):
                bit = int(mask) >> t.near_bit(dx, dy) & 1
                assert bit == ((tx + dx, ty + dy) in occupied)
    with pytest.raises(ValueError):
        t.near_bit(t.NEAR_REACH + 1, 0)


def _full(n: int, span: float, seed: int = 2) -> m.State:
    rng = np.random.default_rng(seed)
    return m.State(9, 0.45, tuple(f"b{i}" for i in range(n)), rng.uniform(0, span, (n, 2)),
                   rng.normal(size=(n, 2)), rng.uniform(0.2, 0.4, n),
                   rng.integers(0, 4, n).astype(np.uint8), stamp=5.0, vmax=2.5)  # fmt: skip


def test_the_tiles_of_a_tick_merge_into_the_full_state() -> None:
    """What an observer on ``state/*/*`` does: collect ``tiles`` distinct tiles of one tick,
    merge by ``order``."""
    full = _full(60, 40.0)
    parts = [m.decode(b) for _tile, b in t.encode_tiles(full, (0.0, 0.0), 8.0)]
    assert all(isinstance(p, m.State) for p in parts)
    states = [p for p in parts if isinstance(p, m.State)]
    assert {p.tiles for p in states} == {len(states)}
    assert len({p.tile for p in states}) == len(states)
    for p in states:  # each body is in its own tile, every tile is non-empty
        tile = t.parse_tile(p.tile)
        assert tile is not None and len(p.ids)
        assert all(t.tile_of(x, y, (0.0, 0.0), 8.0) == tile for x, y in p.positions)
        assert (p.tick, p.time, p.stamp, p.vmax) == (9, 0.45, 5.0, 2.5)
    order = np.concatenate([p.order for p in states])
    rows = np.argsort(order)
    assert np.array_equal(order[rows], np.arange(60))
    ids = [i for p in states for i in p.ids]
    assert [ids[r] for r in rows] == list(full.ids)
    for name in ("positions", "velocities", "radii", "flags"):
        merged = np.concatenate([getattr(p, name) for p in states])[rows]
        assert np.array_equal(merged, getattr(full, name))


def test_keys_of_the_spatial_key_space() -> None:
    from swarm.transport.base import key_matches

    assert keys.state_tile_key("w", 3, -1) == "swarm/w/state/3/-1"
    assert key_matches(keys.state_wildcard("w"), keys.state_tile_key("w", 3, -1))
    assert key_matches(keys.state_wildcard("w"), keys.state_key("w"))
    assert key_matches(keys.state_tiles_wildcard("w"), keys.state_tile_key("w", 0, 0))
    assert not key_matches(keys.state_tiles_wildcard("w"), keys.state_key("w"))


# ------------------------------------------------------------------------------- assembly


def _tile_msg(full: m.State, tile: str, tick: int, size: float = 8.0) -> bytes:
    for (tx, ty), data in t.encode_tiles(
        m.State(
            tick, tick * 0.05, full.ids, full.positions, full.velocities, full.radii, full.flags
        ),
        (0.0, 0.0),
        size,
    ):
        if t.tile_name((tx, ty)) == tile:
            return data
    raise AssertionError(f"no tile {tile}")


def _two_tile_world() -> m.State:
    """b0 (the agent) in tile 0/0 near its border, b1 in tile 1/0, nothing else near."""
    return m.State(0, 0.0, ("b0", "b1"), [[7.5, 4.0], [8.5, 4.0]], [[0, 0], [0, 0]],
                   [0.3, 0.3], [1, 1])  # fmt: skip


def test_assembly_waits_for_the_tiles_the_mask_announces_and_no_others() -> None:
    bus = InProcBus()
    world, me = bus.endpoint(), bus.endpoint()
    drops = m.DropCounter("t")
    view = TileView(me, "w", "b0", size=8.0, origin=(0.0, 0.0), reach=6.0)
    view.follow(7.5, 4.0, -2)
    assert {(0, 0), (1, 0)} <= view.subs.keys()
    full = _two_tile_world()
    world.publish(keys.state_tile_key("w", 0, 0), _tile_msg(full, "0/0", 1))
    view.receive(drops, 0.0)
    assert view.ready(0.0, lockstep=True) is None  # 1/0 is announced: wait for it
    world.publish(keys.state_tile_key("w", 1, 0), _tile_msg(full, "1/0", 1))
    view.receive(drops, 0.0)
    own = view.ready(0.0, lockstep=True)
    assert own is not None and own.tick == 1
    assert view.peers(0.05, 3.0, 7.5, 4.0).ids == ["b1"]
    # Tick 2: b1 gone far away; the mask says 1/0 is empty now: no wait, and b1 is dropped.
    alone = m.State(0, 0.0, ("b0", "b1"), [[7.5, 4.0], [60.5, 4.0]], [[0, 0], [0, 0]],
                    [0.3, 0.3], [1, 1])  # fmt: skip
    world.publish(keys.state_tile_key("w", 0, 0), _tile_msg(alone, "0/0", 2))
    view.receive(drops, 0.1)
    own = view.ready(0.1, lockstep=True)
    assert own is not None and own.tick == 2
    assert view.peers(0.1, 3.0, 7.5, 4.0).ids == []


def test_peers_are_those_within_reach_of_the_agent_each_once_in_body_order() -> None:
    bus = InProcBus()
    world, me = bus.endpoint(), bus.endpoint()
    drops = m.DropCounter("t")
    view = TileView(me, "w", "b1", size=8.0, origin=(0.0, 0.0), reach=6.0)
    view.follow(4.0, 4.0, -2)
    # b0 5.9 m away (in), b2 6.1 m away in the same subscribed tile (out), b3 on the border.
    st = m.State(0, 0.0, ("b0", "b1", "b2", "b3"),
                 [[4.0, 9.9], [4.0, 4.0], [10.1, 4.0], [8.0, 4.0]],
                 [[0, 0]] * 4, [0.3] * 4, [1] * 4)  # fmt: skip
    for (tx, ty), data in t.encode_tiles(st, (0.0, 0.0), 8.0):
        world.publish(keys.state_tile_key("w", tx, ty), data)
    view.receive(drops, 0.0)
    assert view.ready(0.0, lockstep=True) is not None
    assert view.peers(0.0, 3.0, 4.0, 4.0).ids == ["b0", "b3"]


def test_realtime_assembly_stops_waiting_for_a_lost_tile_and_keeps_its_peers_aged() -> None:
    bus = InProcBus()
    world, me = bus.endpoint(), bus.endpoint()
    drops = m.DropCounter("t")
    view = TileView(me, "w", "b0", size=8.0, origin=(0.0, 0.0), reach=6.0, wait=0.01)
    view.follow(7.5, 4.0, -2)
    full = _two_tile_world()
    for name in ("0/0", "1/0"):
        world.publish(
            keys.state_tile_key("w", *map(int, name.split("/"))), _tile_msg(full, name, 1)
        )
    view.receive(drops, 0.0)
    assert view.ready(0.0, lockstep=False) is not None
    world.publish(keys.state_tile_key("w", 0, 0), _tile_msg(full, "0/0", 2))  # 1/0 lost
    view.receive(drops, 1.0)
    assert view.ready(1.0, lockstep=False) is None
    assert view.next_deadline(lockstep=False) == pytest.approx(1.01)
    own = view.ready(1.02, lockstep=False)
    assert own is not None and own.tick == 2
    held = view.peers(0.1, 3.0, 7.5, 4.0)
    assert held.ids == ["b1"] and held.times.tolist() == [0.05]  # tick 1's data, older


def test_hysteresis_keeps_a_border_agent_from_churning() -> None:
    bus = InProcBus()
    view = TileView(bus.endpoint(), "w", "b0", size=8.0, origin=(0.0, 0.0), reach=6.0,
                    hysteresis=1.0)  # fmt: skip
    view.follow(16.0, 16.0, 0)
    first = set(view.subs)
    for k in range(200):  # wobbling around a tile corner
        view.follow(16.0 + 0.4 * math.sin(k), 16.0 + 0.4 * math.cos(k), k)
    assert view.changes == len(first)
    assert set(view.subs) == first
    view.follow(30.0, 16.0, 300)  # a real move does change them
    assert view.changes > len(first)
    assert all(t.rect_distance(30.0, 16.0, tile, (0.0, 0.0), 8.0) <= 6.0 + 0.25 + 1.0
               for tile in view.subs)  # fmt: skip


# ------------------------------------------------------------------------------- end to end


class _Spy(DipoleFlowController):
    """dipole-flow, noting what it was given at each command."""

    seen: ClassVar[list[tuple[float, str, FloatArray, tuple[str, ...]]]] = []

    def command(self, me: AgentState, peers: Neighbours, t_: float) -> FloatArray:
        self.seen.append((t_, me.id, np.array(me.position), peers.ids))
        return super().command(me, peers, t_)


def _border_agents() -> list[AgentSpec]:
    """Agents exactly on the borders and corners of 4 m tiles, and one crossing the corner
    (12, 12) diagonally, on the open 24 m map."""
    out = [
        AgentSpec("corner", (12.0, 12.0), (12.0, 21.0)),
        AgentSpec("diag", (8.0, 8.0), (16.5, 16.5)),  # through (12, 12) and (16, 16)
        AgentSpec("edge-x", (12.0, 9.5), (12.0, 2.0)),
        AgentSpec("edge-y", (9.5, 12.0), (2.0, 12.0)),
        AgentSpec("east", (14.5, 12.0), (22.0, 12.0)),
        AgentSpec("north", (12.0, 15.5), (3.0, 21.0)),
        AgentSpec("sw", (10.0, 10.0), (3.0, 3.0)),
        AgentSpec("ne", (13.8, 13.8), (21.0, 21.0)),
        AgentSpec("far", (2.0, 22.0), (2.0, 16.0)),
    ]
    return out


@pytest.mark.parametrize("tile_size", [8.0, 4.0, 1.5])
def test_every_peer_within_the_radius_reaches_the_controller(
    tile_size: float, monkeypatch: pytest.MonkeyPatch
) -> None:
    """On 8 m tiles (twice the radius, the default: the agents follow the world's
    neighbourhood messages, swarm.agent.near), 4 m tiles (the radius: a neighbourhood is too
    small, the agents follow the tiles) and 1.5 m tiles (a neighbourhood of many tiles): at
    every command, every other body within the neighbour radius of the agent is among its
    peers, in the world's body order; and it is not the whole swarm."""
    from swarm.control import registry

    # registered for this test only (the CLI help lists every registered controller)
    monkeypatch.setitem(registry._LOADED, "tile-spy", _Spy)
    monkeypatch.setitem(registry._PARAMS, "tile-spy", _Spy.params_type)
    grid = OccupancyGrid(np.zeros((240, 240), dtype=bool), resolution=0.1, source="open24")
    agents = _border_agents()
    sc = make_scenario(
        "borders", grid, agents,
        world=WorldSpec(time_limit=12.0, tile_size=tile_size),
        controller=ControllerSpec("tile-spy"),
    )  # fmt: skip
    _Spy.seen.clear()
    from swarm.agent.near import NearView

    used: list[int] = []
    ready = NearView.ready

    def counted(self: NearView, now: float, lockstep: bool) -> m.State | None:
        used.append(1)
        return ready(self, now, lockstep)

    monkeypatch.setattr(NearView, "ready", counted)
    rec = run_inproc(sc)
    assert bool(used) == (tile_size == 8.0)  # neighbourhoods where they reach far enough
    radius = DipoleFlowController.params_type().neighbour_radius  # type: ignore[attr-defined]
    traj = rec.trajectories
    ids = rec.agent_ids
    order = {a.id: k for k, a in enumerate(agents)}
    checked = 0
    smaller = 0
    for t_, me, pos, peers in _Spy.seen:
        rows = traj[np.isclose(traj[:, 0], t_)]
        assert len(rows), t_
        near = {
            ids[int(r[1])]
            for r in rows
            if ids[int(r[1])] != me and math.hypot(r[2] - pos[0], r[3] - pos[1]) <= radius
        }
        assert near <= set(peers), (t_, me, near - set(peers))
        assert list(peers) == sorted(peers, key=order.__getitem__)
        checked += len(near)
        smaller += len(peers) < len(agents) - 1
    assert checked > 100  # the agents did meet
    assert smaller > 0  # ... and nobody was sent the whole swarm all the time
