"""No ghost bodies: start and goal are checked before the world makes a body, and an agent that
ends without moving leaves none behind. The real world and agent code over the in-memory bus,
stepped by hand; the world's reachability check against the planner itself."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.agent.process import AgentConfig, AgentProcess
from swarm.core.errors import EXIT_BAD_INPUT, EXIT_NOT_ARRIVED
from swarm.core.grid import OccupancyGrid
from swarm.planning.reach import Reachability
from swarm.planning.thetastar import NoPathError, ThetaStar
from swarm.transport.inproc import InProcBus
from swarm.wire import keys
from swarm.wire import messages as m
from world.process import WorldConfig, WorldProcess

# 10 x 6 m, 0.5 m cells: a closed room (x in [7, 9], y in [1, 3]) walled off by a ring of cells.
_OCC = np.zeros((12, 20), dtype=bool)
_OCC[1:8, 13] = _OCC[1:8, 19] = True  # its left and right walls (x 6.5-7, 9.5-10)
_OCC[1, 13:20] = _OCC[7, 13:20] = True  # floor and ceiling (y 0.5-1, 3.5-4)
_OCC[9:11, 3:6] = True  # a wall block at x 1.5-3, y 4.5-5.5
ROOMS = OccupancyGrid(_OCC, resolution=0.5, source="rooms")


def _world(name: str) -> tuple[InProcBus, WorldProcess, list[float]]:
    t = [0.0]
    bus = InProcBus()
    cfg = WorldConfig(ROOMS, name=name, mode="realtime", time_limit=None, end_when_done=False)
    return bus, WorldProcess(cfg, bus.endpoint(), clock=lambda: t[0]), t


def _run_until_done(world: WorldProcess, agent: AgentProcess, t: list[float]) -> int:
    for _ in range(3000):
        world.poll()
        code = agent.poll()
        if code is not None:
            return code
        t[0] += 0.01
    pytest.fail(f"agent {agent.config.id} did not finish: {agent._phase}")


@pytest.mark.parametrize(
    ("goal", "code", "words"),
    [
        ((30.0, 2.0), EXIT_BAD_INPUT, "outside the map"),  # off the map
        ((2.2, 5.0), EXIT_BAD_INPUT, "inside an obstacle"),  # inside the wall block
        ((2.2, 4.3), EXIT_BAD_INPUT, "closer than the radius"),  # free, but not for r = 0.3
        ((8.0, 2.0), EXIT_NOT_ARRIVED, "no path"),  # free, inside the closed room
    ],
)
def test_a_bad_goal_is_refused_before_any_body_is_made(
    goal: tuple[float, float], code: int, words: str
) -> None:
    bus, world, t = _world("gate")
    bad = AgentProcess(AgentConfig("bad", (1.0, 1.0), goal, world="gate"), bus.endpoint(),
                       clock=lambda: t[0])  # fmt: skip
    try:
        assert _run_until_done(world, bad, t) == code
        assert "spawn refused" in bad.reason and words in bad.reason, bad.reason
        assert "bad" not in world.world  # no body was ever made
        # ... so the next agent can start at the very same place
        cfg = AgentConfig("next", (1.0, 1.0), (4.0, 1.0), controller="flow", world="gate")
        nxt = AgentProcess(cfg, bus.endpoint(), clock=lambda: t[0])
        for _ in range(300):
            world.poll()
            assert nxt.poll() is None, nxt.reason
            t[0] += 0.01
            if "next" in world.world:
                break
        assert "next" in world.world
        nxt.close()
    finally:
        bad.close()
        world.close()


def test_a_body_whose_agent_finds_no_path_after_its_spawn_is_removed() -> None:
    """The planner may still disagree with the world's check (or a future agent plan on a map
    the world changed): an agent that reports ``no_path`` never moved, so its body goes."""
    bus, world, t = _world("np")
    me = bus.endpoint()
    try:
        req = m.SpawnRequest("np1", (1.0, 1.0), (4.0, 1.0), 0.3, 1.0, "", None)
        pending = me.query(keys.spawn_key("np"), m.encode(req), 5.0)
        replies = None
        for _ in range(100):
            world.poll()
            replies = pending.poll()
            if replies is not None:
                break
            t[0] += 0.01
        assert replies and m.decode(replies[0]).accepted  # type: ignore[union-attr]
        assert "np1" in world.world
        cmd = m.Command("np1", world.tick, (0.0, 0.0), "no_path", "no path: test")
        me.publish(keys.cmd_key("np", "np1"), m.encode(cmd))
        world.poll()
        assert world.agents["np1"].status == "no_path"
        assert "np1" not in world.world  # not left parked at its start for the life of the world
        assert world.world.check_spawn("np2", (1.0, 1.0), 0.3) is None
    finally:
        me.close()
        world.close()


def test_the_world_reachability_check_answers_as_the_planner() -> None:
    """The oracle is Theta* itself: on random maps and random points, the world refuses exactly
    what the planner refuses (ValueError -> bad input, NoPathError -> no path)."""
    rng = np.random.default_rng(7)
    seen = {"ok": 0, "bad": 0, "no path": 0}

    def point(free: np.ndarray) -> np.ndarray:
        if rng.random() < 0.15 or not len(free):  # anywhere, also off the map
            return rng.uniform([-0.5, -0.5], [9.5, 7.5])
        iy, ix = free[rng.integers(len(free))]
        off = rng.uniform(0, 1, 2) if rng.random() < 0.6 else rng.integers(0, 2, 2) * 1.0
        if rng.random() < 0.2:  # on an edge of the cell, where ties live
            off[rng.integers(2)] = rng.integers(0, 2)
        return (np.array([ix, iy]) + off) * 0.5

    for _ in range(40):
        occ = rng.random((14, 18)) < rng.uniform(0.1, 0.35)
        grid = OccupancyGrid(occ, resolution=0.5)
        reach = Reachability(grid)
        for radius in (0.1, 0.3):
            planner = ThetaStar(grid, radius)
            free = np.argwhere(~grid.inflate(radius).occupied)
            for _ in range(15):
                s, g = point(free), point(free)
                got = reach.refusal(s, g, radius)
                try:
                    planner.plan(s, g)
                    want = "ok"
                except ValueError:
                    want = "bad"
                except NoPathError:
                    want = "no path"
                have = "ok" if got is None else ("bad" if got.bad_input else "no path")
                assert have == want, (grid.occupied.astype(int), s, g, radius, got)
                seen[want] += 1
    assert min(seen.values()) >= 20, seen  # every answer was exercised
