"""Seeded random start/goal sets, in an open field and a cluttered one (``swarm bench random``).

As the test suites of gym-collision-avoidance (``get_testcase_random``: random starts and goals
in a square whose side grows with the number of agents) and CrowdNav (``square_crossing``:
random positions, goals across the square) do: ``n`` discs of radius 0.3 m at 1 m/s in a square
arena of side ``L = max(8, sqrt(8 n))`` m (8 m^2 per agent: 8, 8, 11.3, 16 m for 4, 8, 16, 32
agents) with a 2 m free border; starts and goals at least ``4 r + 0.3`` = 1.5 m apart (so that
a robot fits between any two robots parked on their goals: a goal is never walled in), and every
goal at least ``L / 2`` from its start (every case is a crossing, not a shuffle in place).

* ``open``: nothing else in the arena.
* ``cluttered``: axis-aligned boxes (sides 0.4-1.2 m) covering about 10 % of the square, at
  least :data:`BOX_GAP` (1.4 m) apart, so that two robots can pass each other between any two
  boxes (a passage one robot wide is a different problem: who backs out); starts and goals keep
  ``r + 0.2`` m from them, and every agent has a Theta* path (else its goal is drawn again).

Everything is drawn from ``numpy.random.default_rng([field, n, case])``: case ``k`` of ``n``
agents is the same on every machine and for every controller. The map is 0.1 m per cell.
"""

from __future__ import annotations

import math

import numpy as np

from swarm.core.grid import OccupancyGrid
from swarm.scenario.spec import AgentSpec, ControllerSpec, Scenario, WorldSpec, make_scenario

__all__ = ["FIELDS", "RADIUS", "SPEED", "arena_side", "random_case", "straight_times"]

FIELDS = ("open", "cluttered")
RADIUS = 0.3
"""[m] every agent's radius."""
SPEED = 1.0
"""[m/s] every agent's speed limit."""
RESOLUTION = 0.1
"""[m/cell] of the generated maps."""
BORDER = 2.0
"""[m] free space around the arena."""
CLUTTER = 0.10
"""Share of the arena the boxes of ``cluttered`` cover (about)."""
BOX_GAP = 1.4
"""[m] smallest distance between two boxes: two robots (0.6 m wide each) and 0.2 m."""


def arena_side(n: int) -> float:
    """Side ``L`` [m] of the square the starts and goals are drawn in."""
    return max(8.0, math.sqrt(8.0 * n))


def _boxes(rng: np.random.Generator, occ: np.ndarray, lo: int, hi: int) -> None:
    """Draw boxes into ``occ`` (cells ``[lo, hi)`` on both axes), each at least
    :data:`BOX_GAP` from the others, until :data:`CLUTTER` of the arena is covered."""
    area = (hi - lo) ** 2
    boxes: list[tuple[int, int, int, int]] = []
    gap = BOX_GAP / RESOLUTION
    for _ in range(10_000):
        if occ[lo:hi, lo:hi].sum() >= CLUTTER * area:
            return
        w, h = (rng.uniform(0.4, 1.2, 2) / RESOLUTION).astype(int)
        x = int(rng.integers(lo, hi - w))
        y = int(rng.integers(lo, hi - h))
        if all(
            math.hypot(max(bx - (x + w), x - (bx + bw), 0), max(by - (y + h), y - (by + bh), 0))
            >= gap
            for bx, by, bw, bh in boxes
        ):
            boxes.append((x, y, w, h))
            occ[y : y + h, x : x + w] = True


def random_case(field: str, n: int, case: int, *, time_limit: float | None = None) -> Scenario:
    """Case ``case`` of ``n`` agents in ``field`` (``"open"`` or ``"cluttered"``), as a scenario
    for the in-process runner (``dipole-flow`` by default; callers set the controller).

    Raises ``ValueError`` for an unknown field or ``n < 1``."""
    if field not in FIELDS:
        raise ValueError(f"unknown field {field!r}: use one of {', '.join(FIELDS)}")
    if n < 1:
        raise ValueError(f"need at least one agent, got {n}")
    from swarm.planning.thetastar import NoPathError, ThetaStar

    rng = np.random.default_rng([FIELDS.index(field), n, case])
    side = arena_side(n)
    cells = round((side + 2 * BORDER) / RESOLUTION)
    occ = np.zeros((cells, cells), dtype=bool)
    lo = round(BORDER / RESOLUTION)
    hi = cells - lo
    if field == "cluttered":
        _boxes(rng, occ, lo, hi)
    grid = OccupancyGrid(occ, RESOLUTION, (0.0, 0.0), f"<random {field} {n} #{case}>")
    keep_clear = grid.inflate(RADIUS + 0.2)
    planner = ThetaStar(grid, RADIUS) if field == "cluttered" else None
    gap = 4 * RADIUS + 0.3

    def draw(taken: list[np.ndarray]) -> np.ndarray:
        for _ in range(10_000):
            p = rng.uniform(BORDER, BORDER + side, 2)
            if bool(keep_clear.is_free(p)) and all(np.hypot(*(p - q)) >= gap for q in taken):
                return p
        raise RuntimeError(f"no room for {n} agents in a {side:g} m arena")

    starts: list[np.ndarray] = []
    goals: list[np.ndarray] = []
    for _ in range(n):
        starts.append(draw(starts))
    for s in starts:
        for _ in range(1000):
            g = draw(goals)
            if np.hypot(*(g - s)) < side / 2:
                continue
            if planner is not None:
                try:
                    planner.plan(s, g)
                except (NoPathError, ValueError):
                    continue
            break
        else:
            raise RuntimeError(f"no goal for an agent at {s} in case {case}")
        goals.append(g)
    agents = [
        AgentSpec(f"a{k + 1}", (float(s[0]), float(s[1])), (float(g[0]), float(g[1])),
                  RADIUS, SPEED)
        for k, (s, g) in enumerate(zip(starts, goals, strict=True))
    ]  # fmt: skip
    longest = max(float(np.hypot(*(g - s))) for s, g in zip(starts, goals, strict=True))
    limit = time_limit if time_limit is not None else 3.0 * longest / SPEED + 30.0
    return make_scenario(
        f"random-{field}-{n}-{case}",
        grid,
        agents,
        world=WorldSpec(time_limit=limit),
        controller=ControllerSpec(),
    )


def straight_times(scenario: Scenario) -> dict[str, float]:
    """Each agent's straight-line ideal [s]: ``|goal - start| / max_speed``."""
    return {
        a.id: math.hypot(a.goal[0] - a.start[0], a.goal[1] - a.start[1]) / a.max_speed
        for a in scenario.agents
    }
