"""world.physics.World: actuation, contacts, spawning, parking, gaps and determinism, on the real
pymunk space."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import pytest
from numpy.typing import NDArray
from test_obstacles import rasterise as rasterise_cells

from swarm.core.grid import OccupancyGrid
from swarm.core.maps import load_map
from swarm.core.obstacles import rectangles
from world.gaps import min_surface_gap
from world.physics import World

BENCH = Path(__file__).resolve().parents[1] / "maps" / "benchmarks" / "anyangle" / "anya-benchmark"


def open_grid(width: int = 40, height: int = 20, resolution: float = 0.5) -> OccupancyGrid:
    """An empty map of ``width * resolution`` x ``height * resolution`` metres."""
    return OccupancyGrid(np.zeros((height, width), dtype=bool), resolution=resolution)


def walled_grid() -> OccupancyGrid:
    """20 m x 10 m, a wall of blocked cells at x in [15, 15.5] m over the full height."""
    occ = np.zeros((20, 40), dtype=bool)
    occ[:, 30] = True
    return OccupancyGrid(occ, resolution=0.5)


LAZY_SMALL = {"lazy_obstacles": True, "tile_cells": 4}
"""World options that make a small map's obstacles lazy, in tiles of 4 cells (many tile seams)."""
KINDS = ["eager", "lazy-small", "lazy-big"]


def make_world(grid: OccupancyGrid, kind: str) -> tuple[World, NDArray[np.float64]]:
    """A world for the test map ``grid`` and the shift [m] to add to its coordinates.

    ``eager``: ``grid`` itself, all obstacles static (the default on a small map);
    ``lazy-small``: ``grid`` with lazy obstacle tiles of 4 cells; ``lazy-big``: ``grid`` pasted
    into a 400 x 400 cell map strewn with 15 % single blocked cells (thousands of boxes, so the
    world is lazy by default), at cell offset (150, 150).
    """
    if kind == "eager":
        world = World(grid)
        assert not world.lazy_obstacles
        return world, np.zeros(2)
    if kind == "lazy-small":
        return World(grid, **LAZY_SMALL), np.zeros(2)  # type: ignore[arg-type]
    rng = np.random.default_rng(11)
    big = rng.random((400, 400)) < 0.15
    h, w = grid.occupied.shape
    big[150 : 150 + h, 150 : 150 + w] = grid.occupied
    world = World(OccupancyGrid(big, resolution=grid.resolution))
    assert world.lazy_obstacles and world.obstacle_count > 10_000
    return world, np.full(2, 150 * grid.resolution)


def speed(world: World, agent: str) -> float:
    s = world.state()
    return float(np.hypot(*s.velocities[s.ids.index(agent)]))


def position(world: World, agent: str) -> NDArray[np.float64]:
    s = world.state()
    return np.asarray(s.positions[s.ids.index(agent)], dtype=np.float64)


# ---------------------------------------------------------------- actuation
def test_velocity_ramps_with_bounded_acceleration() -> None:
    world = World(open_grid(), dt=0.01, max_accel=3.0)
    world.add_agent("a", (2.0, 5.0), 0.3, max_speed=1.0)
    world.set_command("a", (1.0, 0.0))
    for k in range(1, 50):
        world.step()
        expected = min(k * 0.01 * 3.0, 1.0)
        assert speed(world, "a") == pytest.approx(expected, abs=1e-9)
    assert world.steps == 49
    assert world.time == pytest.approx(0.49)
    np.testing.assert_allclose(world.state().velocities[0], [1.0, 0.0], atol=1e-12)


def test_command_clipped_to_max_speed_keeping_direction() -> None:
    world = World(open_grid(), max_accel=100.0)
    world.add_agent("a", (5.0, 5.0), 0.3, max_speed=0.5)
    world.set_command("a", (3.0, 4.0))
    world.step(10)
    np.testing.assert_allclose(world.state().velocities[0], [0.3, 0.4], atol=1e-12)


def test_bad_commands_are_rejected() -> None:
    world = World(open_grid())
    world.add_agent("a", (5.0, 5.0), 0.3, 1.0)
    world.add_agent("b", (8.0, 5.0), 0.3, 1.0)
    world.set_command("a", (0.5, 0.0))
    for bad in [(np.nan, 0.0), (0.0, np.inf), (1.0, 2.0, 3.0)]:
        with pytest.raises(ValueError, match="'a'"):
            world.set_command("a", bad)
    with pytest.raises(ValueError, match="'b'"):
        world.set_commands(["a", "b"], [[0.2, 0.0], [np.nan, 0.0]])
    with pytest.raises(KeyError):
        world.set_command("nobody", (0.0, 0.0))
    world.step(100)  # the last good target survived the rejected ones, no change for b
    np.testing.assert_allclose(world.state().velocities, [[0.5, 0.0], [0.0, 0.0]], atol=1e-12)
    world.set_commands(["b", "a"], [[0.0, 1.0], [0.0, 0.0]])
    world.step(100)
    np.testing.assert_allclose(world.state().velocities, [[0.0, 0.0], [0.0, 1.0]], atol=1e-12)


# ---------------------------------------------------------------- contacts
def test_head_on_contact_is_one_episode_then_two() -> None:
    world = World(open_grid())
    world.add_agent("a", (4.0, 5.0), 0.3, 1.0)
    world.add_agent("b", (8.0, 5.0), 0.3, 1.0)
    world.set_commands(["a", "b"], [[1.0, 0.0], [-1.0, 0.0]])
    world.step(300)  # they meet after about 1.9 s and keep pushing for about 1 s
    assert world.collisions == {"agent_agent": 1, "agent_obstacle": 0, "agent_mover": 0}
    assert world.agent_collisions("a") == 1 and world.agent_collisions("b") == 1
    assert world.min_separation <= 1e-3
    assert world.min_separation > -0.02  # at most about v * dt of overlap
    gap = float(np.diff(world.state().positions[:, 0])[0]) - 0.6
    assert abs(gap) < 5e-3  # pressed together, not passed through each other

    world.set_commands(["a", "b"], [[-1.0, 0.0], [1.0, 0.0]])
    world.step(150)
    assert float(np.diff(world.state().positions[:, 0])[0]) > 1.0
    assert world.collisions["agent_agent"] == 1
    world.set_commands(["a", "b"], [[1.0, 0.0], [-1.0, 0.0]])
    world.step(200)
    assert world.collisions == {"agent_agent": 2, "agent_obstacle": 0, "agent_mover": 0}
    assert world.agent_collisions("a") == 2


@pytest.mark.parametrize("kind", KINDS)
def test_wall_contact_counts_once_and_holds(kind: str) -> None:
    world, shift = make_world(walled_grid(), kind)
    world.add_agent("a", shift + np.array([13.0, 5.0]), 0.3, 1.0)
    world.set_command("a", (1.0, 0.2))  # into the wall at x = 15 and sliding up along it
    max_x = 0.0
    for _ in range(600):
        world.step()
        max_x = max(max_x, float(position(world, "a")[0] - shift[0]))
    assert world.collisions == {"agent_agent": 0, "agent_obstacle": 1, "agent_mover": 0}
    assert world.agent_collisions("a") == 1
    assert max_x <= 15.0 - 0.3 + 0.01  # the disc never sinks more than 1 cm into the wall
    assert position(world, "a")[1] - shift[1] > 6.0  # friction 0: it slid along (lazy-small:
    assert -0.01 < world.min_obstacle_gap <= 1e-3  # across the tile seam at y = 6 m)
    assert world.late_activations == 0


@pytest.mark.parametrize("kind", KINDS)
def test_sliding_along_a_wall_split_into_boxes_is_one_episode(kind: str) -> None:
    occ = np.zeros((20, 40), dtype=bool)
    occ[:, 30] = True  # wall face at x = 15 m
    occ[10:, 31] = True  # thicker in its upper half, so the face is split at y = 5 m
    grid = OccupancyGrid(occ, resolution=0.5)
    faces = rectangles(grid)
    assert np.count_nonzero(faces[:, 0] == 15.0) == 2
    world, shift = make_world(grid, kind)
    world.add_agent("a", shift + np.array([14.7, 1.0]), 0.3, 1.0)
    world.set_command("a", (0.3, 1.0))
    world.step(800)
    assert position(world, "a")[1] - shift[1] > 8.0  # lazy: across tile seams every 2 m
    assert world.collisions["agent_obstacle"] == 1
    assert world.late_activations == 0


@pytest.mark.parametrize("options", [{}, LAZY_SMALL])
def test_map_border_holds(options: dict[str, object]) -> None:
    world = World(open_grid(width=10, height=10, resolution=1.0), **options)  # type: ignore[arg-type]
    world.add_agent("a", (5.0, 5.0), 0.4, 2.0)
    world.set_command("a", (-2.0, -2.0))
    world.step(500)
    x, y = position(world, "a")
    assert 0.39 < x < 0.41 and 0.39 < y < 0.41  # in the corner, touching both border walls
    assert world.collisions["agent_obstacle"] == 1


# ---------------------------------------------------------------- spawning
def test_check_spawn_reasons() -> None:
    occ = np.zeros((10, 10), dtype=bool)
    occ[4:6, 4:6] = True  # blocked square [4, 6] x [4, 6] m
    world = World(OccupancyGrid(occ, resolution=1.0), max_agents=2)
    assert world.check_spawn("a", (2.0, 2.0), 0.3) is None
    world.add_agent("a", (2.0, 2.0), 0.3, 1.0)

    def reason(*args: object) -> str:
        why = world.check_spawn(*args)  # type: ignore[arg-type]
        assert why is not None
        return why

    assert "already in the world" in reason("a", (8.0, 8.0), 0.3)
    assert "outside the map" in reason("b", (-1.0, 5.0), 0.3)
    assert "outside the map" in reason("b", (5.0, 10.5), 0.3)
    assert "obstacle" in reason("b", (5.0, 5.0), 0.3)  # centre in a blocked cell
    assert "obstacle" in reason("b", (3.8, 5.0), 0.3)  # centre free, disc reaches the cell
    assert "obstacle" in reason("b", (6.2, 6.2), 0.3)  # diagonal: corner inside the disc
    assert "map border" in reason("b", (0.2, 8.0), 0.3)
    assert "overlaps agent 'a'" in reason("b", (2.5, 2.0), 0.3)
    assert "radius" in reason("b", (8.0, 8.0), -1.0)
    assert "radius" in reason("b", (8.0, 8.0), float("nan"))
    assert "max_speed" in reason("b", (8.0, 8.0), 0.3, -1.0)
    assert "position" in reason("b", (np.nan, 8.0), 0.3)
    # exact, not the conservative inflated grid: clearance 0.3 from the corner is enough
    c = 6.0 + 0.3 / 2**0.5  # 0.3 m from the obstacle's corner (6, 6)
    assert not world.grid.inflate(0.29).is_free((c, c))
    assert world.check_spawn("b", (c, c), 0.29) is None
    assert world.check_spawn("b", (3.7, 5.0), 0.3) is None  # touching the obstacle is allowed
    assert world.check_spawn("b", (2.6, 2.0), 0.3) is None  # touching agent a is allowed
    with pytest.raises(ValueError, match="overlaps an obstacle"):
        world.add_agent("b", (5.0, 5.0), 0.3, 1.0)
    assert len(world) == 1
    world.add_agent("b", (8.0, 8.0), 0.3, 1.0)
    assert "full" in reason("c", (8.0, 2.0), 0.3)
    world.remove_agent("b")
    assert world.check_spawn("c", (8.0, 2.0), 0.3) is None


def test_remove_agent_frees_the_place() -> None:
    world = World(open_grid())
    world.add_agent("a", (5.0, 5.0), 0.3, 1.0)
    world.add_agent("b", (6.0, 5.0), 0.3, 1.0)
    world.add_agent("c", (7.0, 5.0), 0.3, 1.0)
    world.set_commands(["a", "b"], [[1.0, 0.0], [-1.0, 0.0]])
    world.step(60)  # a and b touch
    assert world.collisions["agent_agent"] == 1
    world.remove_agent("b")
    assert world.ids == ("a", "c")
    assert world.agent_collisions("b") == 1  # still readable
    s = world.state()
    assert s.positions.shape == (2, 2) and s.radii.tolist() == [0.3, 0.3]
    np.testing.assert_allclose(s.positions[1], [7.0, 5.0])
    assert world.check_spawn("b", (6.3, 5.0), 0.2) is None
    world.step(10)
    assert world.collisions["agent_agent"] == 1


# ---------------------------------------------------------------- parking
def test_parked_body_stops_and_is_not_pushed() -> None:
    world = World(open_grid())
    world.add_agent("p", (10.0, 5.0), 0.3, 1.0)
    world.add_agent("q", (6.0, 5.0), 0.3, 1.0)
    world.set_command("p", (1.0, 0.0))
    world.step(100)
    world.park("p")
    # brakes with max_accel: about 1/3 s and 1/6 m, then it is frozen
    world.step(40)
    assert world.is_parked("p") and world.is_frozen("p")
    stop = position(world, "p").copy()
    assert 10.8 < stop[0] < 11.05
    world.set_command("p", (1.0, 0.0))  # ignored: parked for good
    world.set_command("q", (1.0, 0.0))
    world.step(600)  # q runs into p and keeps pushing for seconds
    assert world.collisions["agent_agent"] == 1
    np.testing.assert_array_equal(position(world, "p"), stop)
    assert speed(world, "p") == 0.0
    q = position(world, "q")
    assert stop[0] - q[0] == pytest.approx(0.6, abs=5e-3)  # q rests against p


def test_freeze_is_immediate() -> None:
    world = World(open_grid())
    world.add_agent("a", (5.0, 5.0), 0.3, 1.0)
    world.set_command("a", (1.0, 0.0))
    world.step(50)
    here = position(world, "a").copy()
    world.freeze("a")
    world.step(50)
    np.testing.assert_array_equal(position(world, "a"), here)


# ---------------------------------------------------------------- gaps
def test_min_surface_gap_all_pairs_and_kdtree_agree() -> None:
    rng = np.random.default_rng(7)
    for n in (2, 5, 128, 129, 400):
        p = rng.uniform(0.0, 30.0, size=(n, 2))
        r = rng.uniform(0.1, 0.5, size=n)
        d = np.hypot(*(p[:, None, :] - p[None, :, :]).transpose(2, 0, 1))
        gaps = d - r[:, None] - r[None, :]
        gaps[np.diag_indices(n)] = np.inf
        assert min_surface_gap(p, r) == pytest.approx(float(gaps.min()), abs=1e-12)
    assert min_surface_gap(np.zeros((1, 2)), np.ones(1)) == np.inf


@pytest.mark.parametrize("options", [{}, LAZY_SMALL])
def test_min_separation_tracks_the_closest_pass(options: dict[str, object]) -> None:
    world = World(open_grid(), **options)  # type: ignore[arg-type]
    world.add_agent("a", (4.0, 5.0), 0.3, 1.0)
    world.add_agent("b", (12.0, 5.8), 0.3, 1.0)  # passing lanes 0.8 m apart: gap 0.2 m
    world.set_commands(["a", "b"], [[1.0, 0.0], [-1.0, 0.0]])
    world.step(600)
    assert world.collisions["agent_agent"] == 0
    assert world.min_separation == pytest.approx(0.2, abs=1e-3)
    assert world.min_obstacle_gap == pytest.approx(3.7003, abs=1e-9)  # a after step 1 to x = 0


# ---------------------------------------------------------------- determinism
def run_scripted(seed: int, kind: str = "eager") -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    world, shift = make_world(walled_grid(), kind)
    ids = [f"a{i}" for i in range(12)]
    for i, agent in enumerate(ids):
        world.add_agent(
            agent, shift + np.array([1.0 + 1.1 * (i % 6), 2.0 + 3.0 * (i // 6)]), 0.3, 1.5
        )
    out = []
    for t in range(300):
        if t % 10 == 0:
            world.set_commands(ids, rng.uniform(-1.5, 1.5, size=(len(ids), 2)))
        if t == 150:
            world.park("a3")
        world.step()
        s = world.state()
        out.append(np.concatenate([s.positions, s.velocities], axis=1))
    return out


@pytest.mark.parametrize("kind", KINDS)
def test_determinism_bit_for_bit(kind: str) -> None:
    first, second = run_scripted(3, kind), run_scripted(3, kind)
    for a, b in zip(first, second, strict=True):
        np.testing.assert_array_equal(a, b)
    assert not np.array_equal(first[-1], run_scripted(4, kind)[-1])


# ---------------------------------------------------------------- big maps


@pytest.mark.parametrize("name", ["random512-20-0", "maze512-2-5"])
def test_512_map_world_constructs_and_steps(name: str) -> None:
    path = BENCH / f"{name}.map"
    grid = load_map(path)
    t0 = time.perf_counter()
    world = World(grid)
    built = time.perf_counter() - t0
    free = np.argwhere(~grid.occupied)[::997][:20]  # a free cell's centre has clearance 0.5 m
    for k, (iy, ix) in enumerate(free):
        world.add_agent(f"a{k}", (ix + 0.5, iy + 0.5), 0.3, 1.0)
    assert len(world) == 20
    rng = np.random.default_rng(0)
    world.set_commands(list(world.ids), rng.uniform(-1.0, 1.0, size=(len(world), 2)))
    t0 = time.perf_counter()
    world.step(200)
    stepped = time.perf_counter() - t0
    print(
        f"{name}: {world.obstacle_count} boxes, built in {built:.2f} s, "
        f"200 steps with {len(world)} agents in {stepped:.3f} s, {world.collisions}"
    )
    s = world.state()
    assert np.all(grid.is_free(s.positions))
    assert world.min_obstacle_gap > -0.02


# ---------------------------------------------------------------- lazy obstacle tiles
def far_wall_grid() -> OccupancyGrid:
    """400 x 400 m, 15 % scattered blocked cells, a clear lane y in [185, 215] m and a wall
    x in [300, 301] m across it (y in [150, 250] m)."""
    occ = np.random.default_rng(2).random((400, 400)) < 0.15
    occ[185:215, :] = False
    occ[150:250, 300] = True
    return OccupancyGrid(occ, resolution=1.0)


def rasterise(boxes: NDArray[np.float64], shape: tuple[int, int]) -> NDArray[np.int64]:
    """How many of ``boxes`` [m, cells of 1 m from the origin] cover each cell."""
    return rasterise_cells(np.round(boxes).astype(np.int64), shape)


def assert_active_shapes_exact(world: World) -> None:
    """The obstacle shapes in the space are exactly the blocked cells of the active tiles (and
    the four border walls), without overlaps."""
    grid = world.grid
    boxes = world.active_obstacle_boxes()
    xmin, xmax, ymin, ymax = grid.extent
    inner = (boxes[:, 0] >= xmin) & (boxes[:, 2] <= xmax) & (boxes[:, 1] >= ymin)
    inner &= boxes[:, 3] <= ymax
    assert np.count_nonzero(~inner) == 4  # the border walls
    assert len(boxes) == world.static_shape_count
    cover = rasterise(boxes[inner], grid.occupied.shape)
    assert cover.max(initial=0) <= 1
    in_tiles = rasterise(world.active_tile_bounds(), grid.occupied.shape) > 0
    np.testing.assert_array_equal(cover == 1, grid.occupied & in_tiles)


@pytest.mark.parametrize("max_speed", [1.0, 4.0])
def test_far_wall_at_max_speed_is_hit_once_and_holds(max_speed: float) -> None:
    world = World(far_wall_grid(), max_accel=10.0)
    assert world.lazy_obstacles
    world.add_agent("a", (262.0, 200.5), 0.3, max_speed)
    wall = world.active_obstacle_boxes()[:, 0] == 300.0
    assert not wall.any()  # 38 m away: the wall's tiles are not in the space yet
    world.set_command("a", (max_speed, 0.0))
    max_x, max_shapes = 0.0, 0
    for _ in range(round(45.0 / max_speed / world.dt)):
        world.step()
        max_x = max(max_x, float(position(world, "a")[0]))
        max_shapes = max(max_shapes, world.static_shape_count)
    assert world.collisions == {"agent_agent": 0, "agent_obstacle": 1, "agent_mover": 0}
    assert max_x <= 300.0 - 0.3 + max_speed * world.dt  # sinks at most one step's travel
    assert position(world, "a")[0] == pytest.approx(299.7, abs=5e-3)  # pressed on the wall
    assert (world.active_obstacle_boxes()[:, 0] == 300.0).any()
    assert world.late_activations == 0
    assert max_shapes < 200 < world.obstacle_count
    assert_active_shapes_exact(world)


def test_activation_margin_follows_speed_and_tiles_follow_agents() -> None:
    grid = far_wall_grid()
    world = World(grid)
    assert world.static_shape_count == 4  # no agent: only the border walls
    iy, ix = np.argwhere(~grid.occupied[100:, 50:])[0] + (100, 50)  # among scattered cells
    home = (ix + 0.5, iy + 0.5)
    world.add_agent("a", home, 0.3, 1.0)
    assert world.activation_margin == pytest.approx(0.3 + 2 * 1.0 * 10 * 0.01 + 0.1)
    assert_active_shapes_exact(world)  # the newcomer's tiles are there before any step
    near = world.static_shape_count
    assert near > 4
    jy, jx = np.argwhere(~grid.occupied[100:, 350:])[0] + (100, 350)
    world.add_agent("b", (jx + 0.5, jy + 0.5), 0.25, 5.0)
    assert world.activation_margin == pytest.approx(0.3 + 2 * 5.0 * 10 * 0.01 + 0.1)
    assert world.static_shape_count > near
    world.remove_agent("a")
    world.remove_agent("b")
    world.step(11)  # the next update is due 10 steps after the last one (at b's spawn)
    assert world.static_shape_count == 4
    wide = World(grid, activation_margin=5.0)
    wide.add_agent("a", home, 0.3, 1.0)
    assert wide.activation_margin == 5.0 and wide.static_shape_count > near
    assert_active_shapes_exact(wide)
    eager = World(grid, lazy_obstacles=False)
    assert not eager.lazy_obstacles and eager.activation_margin == np.inf
    assert eager.static_shape_count == eager.obstacle_count > 10_000


def test_lazy_options_are_checked() -> None:
    for bad in (
        {"tile_cells": 0},
        {"tile_cells": 2.5},
        {"activation_period": 0},
        {"activation_margin": -1.0},
        {"activation_margin": float("nan")},
    ):
        with pytest.raises(ValueError, match=next(iter(bad))):
            World(open_grid(), **bad)


def test_lazy_and_eager_worlds_agree() -> None:
    """The same motion, contacts and gaps whether or not the obstacles are lazy."""
    grid = far_wall_grid()
    worlds = [World(grid, lazy_obstacles=lazy) for lazy in (True, False)]
    rng = np.random.default_rng(8)
    starts = np.argwhere(~grid.inflate(0.3).occupied[180:220, 200:320])[::37][:12]
    for world in worlds:
        for k, (iy, ix) in enumerate(starts):
            world.add_agent(f"a{k}", (200.5 + ix, 180.5 + iy), 0.3, 1.5)
    for t in range(400):
        if t % 40 == 0:
            v = rng.uniform(-1.5, 1.5, size=(len(starts), 2))
            for world in worlds:
                world.set_commands(list(world.ids), v)
        for world in worlds:
            world.step()
    lazy, eager = worlds
    assert lazy.collisions == eager.collisions and lazy.collisions["agent_obstacle"] > 0
    np.testing.assert_allclose(lazy.state().positions, eager.state().positions, atol=1e-9)
    assert lazy.min_obstacle_gap == pytest.approx(eager.min_obstacle_gap, abs=1e-12)
    assert lazy.late_activations == 0


@pytest.mark.parametrize("name", ["random512-20-0", "maze512-2-5"])
def test_512_map_lazy_tiles_stay_few(name: str) -> None:
    path = BENCH / f"{name}.map"
    grid = load_map(path)
    world = World(grid)
    assert world.lazy_obstacles and world.obstacle_count > 20_000
    free = np.argwhere(~grid.occupied)[::997][:20]  # spread over the whole map
    for k, (iy, ix) in enumerate(free):
        world.add_agent(f"a{k}", (ix + 0.5, iy + 0.5), 0.3, 1.0)
    rng = np.random.default_rng(0)
    most = 0
    for t in range(200):
        if t % 50 == 0:
            world.set_commands(list(world.ids), rng.uniform(-1.0, 1.0, size=(len(world), 2)))
        world.step()
        most = max(most, world.static_shape_count)
    print(
        f"{name}: {world.obstacle_count} boxes, at most {most} in the space with "
        f"{len(world)} agents, {world.static_shape_count} now, {world.collisions}"
    )
    assert most < 5_000
    assert world.late_activations == 0
    assert np.all(grid.is_free(world.state().positions))
    assert_active_shapes_exact(world)


def test_contact_points_mark_where_episodes_began() -> None:
    world = World(open_grid(), dt=0.01)
    world.add_agent("a", (5.0, 5.0), 0.3, 1.0)
    world.add_agent("b", (7.0, 5.0), 0.3, 1.0)
    for _ in range(300):
        world.set_commands(["a", "b"], np.array([[1.0, 0.0], [-1.0, 0.0]]))
        world.step()
    points = world.contact_points
    assert [p[0] for p in points] == ["agent_agent"]
    _, t, x, y = points[0]
    assert 0.0 < t < 3.0
    assert abs(x - 6.0) < 0.05 and abs(y - 5.0) < 0.05
