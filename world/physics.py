"""The physical world: disc robots in a pymunk space among the static obstacles of a map.

No I/O and no transport: :class:`World` is stepped by its owner (the world process, a test,
a benchmark) and answers in numpy arrays.

Model (all SI: metres, seconds, kilograms; world frame x right, y up):

* Obstacles are static boxes: the merged rectangles of the blocked cells
  (:func:`swarm.core.obstacles.rectangles`) plus four walls just outside the map
  (:func:`swarm.core.obstacles.border`). Collision type :data:`OBSTACLE`.
* Lazy obstacles (big maps): from :data:`LAZY_OBSTACLE_THRESHOLD` rectangles on (or with
  ``lazy_obstacles=True``) only the obstacle tiles near agents are shapes in the space
  (:class:`world.tiles.LazyObstacles`; the four border walls always are), with an activation
  margin that no disc can outrun between two updates: contacts, their episode counts and the
  motion are what the full set of boxes gives. :attr:`World.late_activations` counts boxes that
  were materialised while a disc already reached them (0 unless that bound was broken). In lazy
  mode :attr:`World.min_obstacle_gap` is measured on the grid's cells, not on the shapes.
* Every agent is a dynamic disc body of mass ``agent_mass`` with infinite moment of inertia
  (it never spins). Collision type :data:`AGENT`. Friction 0 and elasticity 0 everywhere:
  a robot pressed against a wall or another robot slides along it instead of sticking, and
  contacts do not bounce.
* Actuation: a command is a target velocity [m/s], clipped to the agent's ``max_speed``.
  Before every physics step the body's velocity moves toward its target by at most
  ``max_accel * dt`` (as a vector norm): ``v += clip(v_target - v, max_accel * dt)``. The
  world reads every velocity in one batch call, computes all new velocities with numpy and
  writes them back in one batch call (no per-body Python callback), then calls
  ``space.step(dt)``, so contacts can change the velocity within the step and the next step
  starts from what the contact solver left.
* Parking: :meth:`World.park` sets the target to 0 for good. The robot brakes with
  ``max_accel``; on the step its velocity reaches 0 it is frozen (made a kinematic body with
  zero velocity), which is how a robot with its brakes on behaves: it stays where it stopped,
  others collide with it (contacts still count as agent-agent) and cannot push it.
  :meth:`World.freeze` does the same at once, without braking.
* Contacts are counted as episodes with pymunk collision callbacks (``begin``/``separate``,
  :class:`world.contacts.ContactLog`): an agent-agent episode is one touching interval of one
  pair of agents; an agent-obstacle episode is one interval in which an agent touches any
  obstacle shape.
* There is no continuous collision detection: a body moving at speed ``v`` can sink up to
  ``v * dt`` into what it hits within the step of impact (about 5-8 mm at 1 m/s and
  ``dt = 0.01``) before the solver pushes it out; a body pressed on by its actuator rests
  about 1.5 mm deep (:data:`COLLISION_SLOP`, :data:`OVERLAP_KEPT_PER_STEP`). Such overlaps
  show up as a slightly negative :attr:`World.min_separation` / :attr:`World.min_obstacle_gap`.

Deterministic: the same sequence of calls gives bit-for-bit the same states.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pymunk
import pymunk.batch
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import OccupancyGrid
from swarm.core.obstacles import border, rectangles
from world.batch import read_bodies, write_velocities
from world.contacts import ContactLog
from world.gaps import min_surface_gap, spawn_refusal, update_obstacle_gap
from world.tiles import LazyObstacles

__all__ = ["AGENT", "LAZY_OBSTACLE_THRESHOLD", "OBSTACLE", "World", "WorldState"]

AGENT = 1
"""Collision type of agent discs."""
OBSTACLE = 2
"""Collision type of static obstacle boxes (blocked cells and the map border)."""

COLLISION_SLOP = 1e-3
"""Overlap [m] the contact solver tolerates between touching shapes."""
OVERLAP_KEPT_PER_STEP = 0.5
"""Share of an overlap beyond the slop left after one step: pymunk's ``collision_bias`` is
``OVERLAP_KEPT_PER_STEP ** (1 / dt)``. Pymunk's default (0.9 per 1/60 s) lets a robot pressed
into a wall by its actuator sink about 6 mm into it; at 0.5 per step it stays below 2 mm."""

LAZY_OBSTACLE_THRESHOLD = 2000
"""From this many merged obstacle rectangles on (the border walls not counted), a world made with
``lazy_obstacles=None`` keeps only the obstacle tiles near its agents in the space."""

_AGENT_CATEGORY = 0b01
_OBSTACLE_CATEGORY = 0b10
_OBSTACLE_QUERY = pymunk.ShapeFilter(
    categories=pymunk.ShapeFilter.ALL_CATEGORIES(), mask=_OBSTACLE_CATEGORY
)


@dataclass(frozen=True, eq=False)
class WorldState:
    """A snapshot of every agent body, rows in the order of ``ids`` (the order of spawning).

    Attributes:
        ids: agent ids.
        positions: ``(N, 2)`` body centres [m, world frame].
        velocities: ``(N, 2)`` body velocities [m/s, world frame].
        radii: ``(N,)`` disc radii [m].
        time: simulated time [s] (``steps * dt``).
        steps: physics steps taken so far.
    """

    ids: tuple[str, ...]
    positions: NDArray[np.float64]
    velocities: NDArray[np.float64]
    radii: NDArray[np.float64]
    time: float
    steps: int


class World:
    """Disc robots in a pymunk space among the static obstacles of ``grid``.

    Args:
        grid: the map; its blocked cells and its outside are obstacles.
        dt: physics step [s], > 0.
        max_accel: bound on the change of a body's velocity by its actuator [m/s^2], > 0.
        agent_mass: mass of every agent body [kg], > 0.
        max_agents: refuse spawns beyond this many agents in the world (``None``: no limit).
        lazy_obstacles: keep only the obstacle tiles near agents in the space (``True``), all
            obstacles (``False``), or decide by size (``None``: lazy from
            :data:`LAZY_OBSTACLE_THRESHOLD` merged rectangles on).
        activation_margin: lazy mode: distance [m] from an agent's centre within which tiles are
            active; ``None`` (default) or any smaller value than the safe bound is raised to
            ``max radius + 2 * v * activation_period * dt +`` :data:`ACTIVATION_SAFETY` (``v``:
            the largest ``max_speed`` or current speed), recomputed at every update.
        tile_cells: lazy mode: tile edge [cells], >= 1.
        activation_period: lazy mode: physics steps between two tile updates, >= 1.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        dt: float = 0.01,
        max_accel: float = 3.0,
        agent_mass: float = 10.0,
        max_agents: int | None = None,
        *,
        lazy_obstacles: bool | None = None,
        activation_margin: float | None = None,
        tile_cells: int = 8,
        activation_period: int = 10,
    ) -> None:
        for name, value in (("dt", dt), ("max_accel", max_accel), ("agent_mass", agent_mass)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"World {name} must be a positive finite number, got {value!r}")
        if max_agents is not None and max_agents < 0:
            raise ValueError(f"World max_agents must be >= 0 or None, got {max_agents!r}")
        for name, count in (("tile_cells", tile_cells), ("activation_period", activation_period)):
            if not (isinstance(count, int) and count >= 1):
                raise ValueError(f"World {name} must be an integer >= 1, got {count!r}")
        if activation_margin is not None and not (
            math.isfinite(activation_margin) and activation_margin > 0
        ):
            raise ValueError(
                f"World activation_margin must be a positive number of metres or None, "
                f"got {activation_margin!r}"
            )
        self._grid = grid
        self._dt = float(dt)
        self._max_accel = float(max_accel)
        self._agent_mass = float(agent_mass)
        self._max_agents = max_agents

        space = pymunk.Space()
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        space.collision_slop = COLLISION_SLOP
        space.collision_bias = OVERLAP_KEPT_PER_STEP ** (1.0 / self._dt)
        self._space = space
        merged = rectangles(grid)
        lazy = len(merged) >= LAZY_OBSTACLE_THRESHOLD if lazy_obstacles is None else lazy_obstacles
        self._lazy_args = (tile_cells, activation_period, activation_margin)
        # Lazy obstacle tiles (None: every box is a shape for good).
        self._lazy: LazyObstacles | None = None
        self._map_shapes: list[pymunk.Shape] = []  # eager mode: the boxes of the blocked cells
        self._set_obstacles(grid, merged, lazy)
        walls = border(grid)
        space.add(*self._make_boxes(walls))
        self._border_count = len(walls)
        space.on_collision(AGENT, AGENT, begin=self._begin_agent_agent)
        space.on_collision(
            AGENT,
            OBSTACLE,
            begin=self._begin_agent_obstacle,
            separate=self._separate_agent_obstacle,
        )

        # Agent table, rows in spawn order.
        self._ids: list[str] = []
        self._row: dict[str, int] = {}
        self._bodies: list[pymunk.Body] = []
        self._shape_id: dict[pymunk.Shape, str] = {}
        self._radii = np.zeros(0)
        self._max_speed = np.zeros(0)
        self._target = np.zeros((0, 2))
        self._parked = np.zeros(0, dtype=bool)
        self._frozen = np.zeros(0, dtype=bool)
        self._body_ids = np.zeros(0, dtype=np.uintp)
        self._positions = np.zeros((0, 2))
        self._velocities = np.zeros((0, 2))
        self._native = np.zeros(0, dtype=np.int64)  # table row of each body in pymunk's order
        self._buffer = pymunk.batch.Buffer()

        self._steps = 0
        self._contacts = ContactLog()
        self._min_separation = math.inf
        self._min_obstacle_gap = math.inf

    # ------------------------------------------------------------------ properties
    @property
    def grid(self) -> OccupancyGrid:
        """The map the world was built from."""
        return self._grid

    @property
    def dt(self) -> float:
        """Physics step [s]."""
        return self._dt

    @property
    def max_accel(self) -> float:
        """Actuator acceleration bound [m/s^2]."""
        return self._max_accel

    @property
    def max_agents(self) -> int | None:
        """Spawn limit (``None``: none)."""
        return self._max_agents

    @property
    def obstacle_count(self) -> int:
        """Number of static obstacle boxes, the four border walls included (all of them, in
        the space or not: see :attr:`static_shape_count`)."""
        return self._border_count + (
            len(self._lazy.tiles.boxes) if self._lazy is not None else len(self._map_shapes)
        )

    @property
    def static_shape_count(self) -> int:
        """Number of obstacle boxes that are shapes in the physics space now (the four border
        walls included); :attr:`obstacle_count` unless obstacles are lazy."""
        live = self._lazy.shape_count if self._lazy is not None else len(self._map_shapes)
        return self._border_count + live

    @property
    def lazy_obstacles(self) -> bool:
        """Whether only the obstacle tiles near agents are in the space."""
        return self._lazy is not None

    @property
    def activation_margin(self) -> float:
        """Distance [m] from an agent's centre (max-norm) within which obstacle tiles are made
        active now: the given margin raised to the safe bound for the agents in the world (see
        the module docstring); ``inf`` when obstacles are not lazy."""
        if self._lazy is None:
            return math.inf
        required = self._lazy.required_margin(
            self._radii, self._max_speed, self._velocities, self._dt
        )
        return max(self._lazy.given_margin or 0.0, required)

    @property
    def late_activations(self) -> int:
        """Obstacle boxes that were put into the space while an agent's disc already reached
        them: 0 unless some body outran :attr:`activation_margin` (then a contact may have been
        missed or counted late)."""
        return self._lazy.late_activations if self._lazy is not None else 0

    def active_obstacle_boxes(self) -> NDArray[np.float64]:
        """``(K, 4)`` rows ``(x0, y0, x1, y1)`` [m, world frame]: the bounding boxes of the
        obstacle shapes in the physics space now (the border walls included)."""
        rows = [
            (bb.left, bb.bottom, bb.right, bb.top)
            for bb in (s.bb for s in self._space.shapes if s.collision_type == OBSTACLE)
        ]
        return np.array(rows, dtype=np.float64).reshape(-1, 4)

    def active_tile_bounds(self) -> NDArray[np.float64]:
        """``(K, 4)`` rows ``(x0, y0, x1, y1)`` [m, world frame]: the squares of the active
        obstacle tiles (cut at the map extent); the map extent as one row when obstacles are
        not lazy."""
        if self._lazy is None:
            xmin, xmax, ymin, ymax = self._grid.extent
            return np.array([[xmin, ymin, xmax, ymax]], dtype=np.float64)
        return self._lazy.tiles.bounds[self._lazy.active].copy()

    @property
    def steps(self) -> int:
        """Physics steps taken so far."""
        return self._steps

    @property
    def time(self) -> float:
        """Simulated time [s], ``steps * dt``."""
        return self._steps * self._dt

    @property
    def ids(self) -> tuple[str, ...]:
        """Ids of the agents in the world, in spawn order."""
        return tuple(self._ids)

    def __len__(self) -> int:
        return len(self._ids)

    def __contains__(self, agent_id: object) -> bool:
        return agent_id in self._row

    @property
    def collisions(self) -> dict[str, int]:
        """Contact episodes so far: ``{"agent_agent", "agent_obstacle", "agent_mover"}``."""
        c = self._contacts
        return {"agent_agent": c.agent_agent, "agent_obstacle": c.agent_obstacle,
                "agent_mover": c.agent_mover}  # fmt: skip

    def mark_mover(self, body_id: str) -> None:
        """Body ``body_id`` is a non-cooperative mover: its contacts with agents count as
        ``agent_mover``, its wall contacts not at all (:mod:`world.movers`)."""
        self._contacts.movers.add(body_id)

    @property
    def contact_points(self) -> list[tuple[str, float, float, float]]:
        """Where each counted contact episode began: ``(kind, time [s], x, y)`` rows (kind
        ``"agent_agent"``, ``"agent_obstacle"`` or ``"agent_mover"``; [m, world frame])."""
        return list(self._contacts.points)

    def agent_collisions(self, agent_id: str) -> int:
        """Contact episodes (with agents and obstacles) agent ``agent_id`` took part in. Also
        answers for removed agents. Raises ``KeyError`` for an id never spawned."""
        return self._contacts.per_agent[agent_id]

    @property
    def min_separation(self) -> float:
        """Smallest surface-to-surface gap [m] between two agents after any step so far
        (negative = overlap); ``inf`` until two agents shared a step."""
        return self._min_separation

    @property
    def min_obstacle_gap(self) -> float:
        """Smallest gap [m] between an agent's disc and an obstacle box (or the map border)
        after any step so far, exact (a pymunk nearest-point query; with lazy obstacles the
        distance to the nearest blocked cell square of the grid, the same geometry); ``inf``
        before any agent stepped. Negative = overlap."""
        return self._min_obstacle_gap

    def is_parked(self, agent_id: str) -> bool:
        """Whether :meth:`park` or :meth:`freeze` was called for ``agent_id``."""
        return bool(self._parked[self._row[agent_id]])

    def is_frozen(self, agent_id: str) -> bool:
        """Whether ``agent_id`` is frozen (a kinematic body at rest that nothing can push)."""
        return bool(self._frozen[self._row[agent_id]])

    # ------------------------------------------------------------------ spawning
    def check_spawn(
        self, agent_id: str, position: ArrayLike, radius: float, max_speed: float = 1.0
    ) -> str | None:
        """Why an agent could not be spawned here, or ``None`` when it can.

        Args:
            agent_id: the new agent's id.
            position: disc centre [m, world frame], ``(2,)``.
            radius: disc radius [m], > 0.
            max_speed: speed limit [m/s], >= 0.

        Returns:
            ``None``, or one line naming the problem: a duplicate id, a full world, bad
            numbers, a centre outside the map, a disc overlapping a blocked cell or the map
            border (exact: the distance from the centre to the nearest blocked cell square is
            below ``radius``; touching is allowed), or a disc overlapping another agent's
            (surface gap < 0).
        """
        if agent_id in self._row:
            return f"agent id {agent_id!r} is already in the world"
        if self._max_agents is not None and len(self._ids) >= self._max_agents:
            return f"the world is full: it holds max_agents = {self._max_agents} agents"
        return spawn_refusal(
            self._grid, self._ids, self._positions, self._radii, position, radius, max_speed
        )

    def add_agent(
        self, agent_id: str, position: ArrayLike, radius: float, max_speed: float
    ) -> None:
        """Spawn agent ``agent_id``: a disc of ``radius`` [m] at rest at ``position``
        [m, world frame], speed limit ``max_speed`` [m/s]. Raises ``ValueError`` with the
        reason of :meth:`check_spawn` when it refuses."""
        reason = self.check_spawn(agent_id, position, radius, max_speed)
        if reason is not None:
            raise ValueError(reason)
        p = np.asarray(position, dtype=np.float64)
        body = pymunk.Body(self._agent_mass, math.inf)
        body.position = (float(p[0]), float(p[1]))
        shape = pymunk.Circle(body, float(radius))
        shape.collision_type = AGENT
        shape.friction = 0.0
        shape.elasticity = 0.0
        shape.filter = pymunk.ShapeFilter(categories=_AGENT_CATEGORY)
        self._space.add(body, shape)

        self._row[agent_id] = len(self._ids)
        self._ids.append(agent_id)
        self._bodies.append(body)
        self._shape_id[shape] = agent_id
        self._radii = np.append(self._radii, float(radius))
        self._max_speed = np.append(self._max_speed, float(max_speed))
        self._target = np.vstack([self._target, np.zeros((1, 2))])
        self._parked = np.append(self._parked, False)
        self._frozen = np.append(self._frozen, False)
        self._body_ids = np.append(self._body_ids, np.uintp(body.id))
        self._contacts.add_agent(agent_id)
        self._read()
        if self._lazy is not None:
            self._update_tiles(spawned=self._row[agent_id])  # the tiles around the newcomer

    def remove_agent(self, agent_id: str) -> None:
        """Take agent ``agent_id``'s body out of the world (its contact count stays
        readable). Raises ``KeyError`` for an unknown id."""
        k = self._row[agent_id]
        body = self._bodies[k]
        self._space.remove(body, *body.shapes)  # runs `separate` while the tables still know it
        for shape in body.shapes:
            self._shape_id.pop(shape, None)
        del self._ids[k], self._bodies[k]
        self._row = {a: i for i, a in enumerate(self._ids)}
        self._radii = np.delete(self._radii, k)
        self._max_speed = np.delete(self._max_speed, k)
        self._target = np.delete(self._target, k, axis=0)
        self._parked = np.delete(self._parked, k)
        self._frozen = np.delete(self._frozen, k)
        self._body_ids = np.delete(self._body_ids, k)
        self._contacts.remove_agent(agent_id)
        self._read()

    def park(self, agent_id: str) -> None:
        """Brake agent ``agent_id`` to a stop for good (a parked or dead robot). It decelerates
        with ``max_accel``, is frozen once at rest and stays in the world as an obstacle;
        later commands for it are ignored. Raises ``KeyError`` for an unknown id."""
        k = self._row[agent_id]
        self._parked[k] = True
        self._target[k] = 0.0

    def freeze(self, agent_id: str) -> None:
        """Stop agent ``agent_id`` at once and for good: a kinematic body at rest that others
        collide with but cannot push. Implies :meth:`park`."""
        k = self._row[agent_id]
        self.park(agent_id)
        self._freeze_rows(np.array([k]))

    # ------------------------------------------------------------------ commands
    def set_command(self, agent_id: str, velocity: ArrayLike) -> None:
        """Set agent ``agent_id``'s target velocity [m/s, world frame], ``(2,)``, clipped to
        its ``max_speed`` (the direction kept). Ignored for a parked agent. Raises
        ``ValueError`` for a non-finite or misshapen velocity (the target stays as it was)
        and ``KeyError`` for an unknown id."""
        k = self._row[agent_id]
        v = np.asarray(velocity, dtype=np.float64)
        if v.shape != (2,) or not np.all(np.isfinite(v)):
            raise ValueError(
                f"command for agent {agent_id!r} must be two finite numbers [m/s], got {velocity!r}"
            )
        if not self._parked[k]:
            self._target[k] = _clip_norm(v[None, :], self._max_speed[k : k + 1])[0]

    def set_commands(self, agent_ids: Sequence[str], velocities: ArrayLike) -> None:
        """Set the target velocities [m/s, world frame] of several agents at once:
        ``velocities`` ``(N, 2)`` row ``i`` for ``agent_ids[i]``. All or nothing: a
        non-finite row raises ``ValueError`` naming its agents and changes no target; an unknown
        id raises ``KeyError``. Parked agents are skipped."""
        v = np.asarray(velocities, dtype=np.float64)
        if v.shape != (len(agent_ids), 2):
            raise ValueError(f"velocities must have shape ({len(agent_ids)}, 2), got {v.shape}")
        rows = np.array([self._row[a] for a in agent_ids], dtype=np.int64)
        bad = ~np.all(np.isfinite(v), axis=1)
        if bad.any():
            names = [agent_ids[i] for i in np.flatnonzero(bad).tolist()]
            raise ValueError(f"non-finite commands for agents {names!r}")
        keep = ~self._parked[rows]
        rows, v = rows[keep], v[keep]
        self._target[rows] = _clip_norm(v, self._max_speed[rows])

    # ------------------------------------------------------------------ stepping
    def step(self, n: int = 1) -> None:
        """Advance ``n`` fixed steps of ``dt`` [s]: actuate every body toward its target, let
        pymunk move and collide them, update the contact counts and the minimum gaps."""
        if n < 0:
            raise ValueError(f"step count must be >= 0, got {n!r}")
        for _ in range(n):
            self._step_once()

    def state(self) -> WorldState:
        """Positions, velocities and radii of every agent now (copies), in spawn order."""
        return WorldState(
            ids=tuple(self._ids),
            positions=self._positions.copy(),
            velocities=self._velocities.copy(),
            radii=self._radii.copy(),
            time=self.time,
            steps=self._steps,
        )

    def _step_once(self) -> None:
        if self._lazy is not None and self._steps >= self._lazy.next_update:
            self._update_tiles()
        if self._ids:
            v = self._velocities
            dv = self._target - v
            limit = self._max_accel * self._dt
            v_new = v + _clip_norm(dv, np.full(len(v), limit))
            reached = np.hypot(dv[:, 0], dv[:, 1]) <= limit
            v_new[reached] = self._target[reached]  # exactly on target, no rounding residue
            stopped = self._parked & ~self._frozen & (np.hypot(v_new[:, 0], v_new[:, 1]) == 0.0)
            if stopped.any():
                self._freeze_rows(np.flatnonzero(stopped))
            v_new[self._frozen] = 0.0
            self._write_velocities(v_new)
        self._space.step(self._dt)
        self._steps += 1
        if self._ids:
            self._read()
            self._min_separation = min(
                self._min_separation, min_surface_gap(self._positions, self._radii)
            )
            self._update_obstacle_gap()

    def _freeze_rows(self, rows: NDArray[np.int64]) -> None:
        for k in rows.tolist():
            body = self._bodies[k]
            body.body_type = pymunk.Body.KINEMATIC
            body.velocity = (0.0, 0.0)
            self._frozen[k] = True
        self._read()  # a type change may reorder pymunk's body list

    def _read(self) -> None:
        """Refresh the cached positions and velocities (table order) in one batch call."""
        self._native, self._positions, self._velocities = read_bodies(
            self._space, self._buffer, self._body_ids, len(self._ids)
        )

    def _write_velocities(self, v: NDArray[np.float64]) -> None:
        """Set every agent body's velocity (table order) in one batch call (other bodies: 0)."""
        write_velocities(self._space, self._native, v)

    def _update_obstacle_gap(self) -> None:
        """Lower ``min_obstacle_gap`` (:func:`world.gaps.update_obstacle_gap`)."""
        self._min_obstacle_gap = update_obstacle_gap(
            self._grid, self._positions, self._radii, self._min_obstacle_gap,
            None if self._lazy is not None else self._space, _OBSTACLE_QUERY,
        )  # fmt: skip

    # ------------------------------------------------------------------ obstacles
    def replace_grid(self, grid: OccupancyGrid) -> None:
        """Make the static obstacles those of ``grid`` (a map edit: same size, resolution and
        origin, else ``ValueError``). The caller keeps new walls off the bodies
        (:func:`world.gaps.spawn_refusal` tells a disc that overlaps a blocked cell)."""
        old = self._grid
        if (grid.width, grid.height, grid.resolution, grid.origin) != (
            old.width, old.height, old.resolution, old.origin,
        ):  # fmt: skip
            raise ValueError(f"a map edit keeps the map's geometry: {grid!r} is not {old!r}")
        self._set_obstacles(grid, rectangles(grid), self._lazy is not None)
        self._grid = grid
        if self._lazy is not None:
            self._update_tiles()

    def _set_obstacles(self, grid: OccupancyGrid, merged: NDArray[np.float64], lazy: bool) -> None:
        if self._lazy is not None:
            self._lazy.clear()
        if self._map_shapes:
            self._space.remove(*self._map_shapes)
            self._map_shapes = []
        if lazy:
            tile_cells, period, margin = self._lazy_args
            self._lazy = LazyObstacles(
                grid, self._space, self._make_boxes, tile_cells=tile_cells, period=period,
                margin=margin, slop=COLLISION_SLOP,
            )  # fmt: skip
        else:
            self._map_shapes = self._make_boxes(merged)
            if self._map_shapes:
                self._space.add(*self._map_shapes)

    # ------------------------------------------------------------------ lazy obstacles
    def _make_boxes(self, boxes: NDArray[np.float64]) -> list[pymunk.Shape]:
        """Static obstacle shapes for rows ``(x0, y0, x1, y1)`` [m, world frame]."""
        static = self._space.static_body
        shapes: list[pymunk.Shape] = []
        obstacle_filter = pymunk.ShapeFilter(categories=_OBSTACLE_CATEGORY)
        for row in boxes.tolist():
            shape = pymunk.Poly.create_box_bb(static, pymunk.BB(*row))
            shape.collision_type = OBSTACLE
            shape.friction = 0.0
            shape.elasticity = 0.0
            shape.filter = obstacle_filter
            shapes.append(shape)
        return shapes

    def _update_tiles(self, spawned: int | None = None) -> None:
        """Bring the lazy obstacle tiles up to date with the agents (``spawned``: the row of an
        agent just added, see :meth:`world.tiles.LazyObstacles.update`)."""
        assert self._lazy is not None
        self._lazy.update(
            self._positions, self._radii, self.activation_margin, self._steps, spawned
        )

    # ------------------------------------------------------------------ contacts
    def _begin_agent_agent(
        self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object
    ) -> None:
        a, b = arbiter.shapes
        ida, idb = self._shape_id.get(a), self._shape_id.get(b)
        if ida is None or idb is None:
            return
        self._contacts.agents_touched(ida, idb, arbiter, self.time)

    def _agent_and_obstacle(self, arbiter: pymunk.Arbiter) -> tuple[str | None, pymunk.Shape]:
        a, b = arbiter.shapes
        if a.collision_type == AGENT:
            return self._shape_id.get(a), b
        return self._shape_id.get(b), a

    def _begin_agent_obstacle(
        self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object
    ) -> None:
        agent, obstacle = self._agent_and_obstacle(arbiter)
        if agent is None:
            return
        self._contacts.wall_touched(agent, arbiter, self.time)
        if self._lazy is not None:
            self._lazy.touch(obstacle, +1)

    def _separate_agent_obstacle(
        self, arbiter: pymunk.Arbiter, space: pymunk.Space, data: object
    ) -> None:
        agent, obstacle = self._agent_and_obstacle(arbiter)
        if agent is not None:
            self._contacts.wall_left(agent)
            if self._lazy is not None:
                self._lazy.touch(obstacle, -1)


def _clip_norm(v: NDArray[np.float64], limit: NDArray[np.float64]) -> NDArray[np.float64]:
    """Rows of ``v`` ``(N, 2)`` scaled down to norm at most ``limit`` ``(N,)``, direction kept."""
    norm = np.hypot(v[:, 0], v[:, 1])
    scale = np.ones_like(norm)
    over = norm > limit
    scale[over] = limit[over] / norm[over]
    return v * scale[:, None]
