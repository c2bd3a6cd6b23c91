"""ORCA ideal: RVO2 in its own simulator, velocities reached at once (``"orca-ideal"``).

The reference point for every "faster than ORCA" claim: ORCA where its assumptions hold. One
RVO2 simulator (``pyrvo``) holds every agent of a scenario and the map's obstacles (the same
counter-clockwise boxes as the ``orca`` controller, :func:`~swarm.control.controllers.orca.
obstacle_polygons`); each step of ``time_step`` (0.05 s, the project's control period) every
agent's preferred velocity is set exactly as the ``orca`` controller sets it (toward the carrot
on its own Theta* path, the same goal braking and seeded nudge:
:class:`~swarm.control.controllers.orca.PathCarrot`,
:func:`~swarm.control.controllers.orca.preferred_velocity`), then one ``doStep`` moves every
agent with its new velocity *at once*: no acceleration bound, no lag, no physics, no network.
Agents spawn at their ``spawn_at``; an agent stops for good at its ``fail_at``; an arrived agent
keeps a zero preferred velocity and stays in the simulator (RVO2's examples do the same).

Metrics (as ``swarm bench scenarios``'s, from the positions every step): arrivals (within
``goal_tolerance``, first time), makespan (the last arrival), mean time to goal, driven /
planned path length, the smallest surface gap between agents, and contact episodes: a pair of
agents (or an agent and the obstacles) overlapping by more than :data:`CONTACT_TOLERANCE`
(RVO2 computes in float32 and grazes at a gap of ~0), counted once per touching interval.
"""

from __future__ import annotations

import math
import time
import zlib
from collections.abc import Mapping
from dataclasses import replace
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.control.params import OrcaParams
from swarm.scenario.spec import Scenario

__all__ = ["CONTACT_TOLERANCE", "IDEAL", "ideal_params", "run_ideal"]

IDEAL = "orca-ideal"
"""The name ORCA ideal goes by in tables and JSON."""
CONTACT_TOLERANCE = 1e-4
"""[m] an overlap deeper than this is a contact (RVO2's float32 arithmetic grazes at ~0)."""
FloatArray = NDArray[np.float64]


def ideal_params(mapping: Mapping[str, Any] | None = None) -> OrcaParams:
    """ORCA ideal's parameters: the ``orca`` controller's (:class:`OrcaParams`), keys of
    ``mapping`` overriding them (validated as the ``[controller]`` table of ``orca``);
    ``radius_margin`` defaults to 0 here (nothing to cover: the ideal model is RVO2's own)."""
    from swarm.control.registry import params_from_mapping

    base = {"radius_margin": 0.0}
    base.update(dict(mapping or {}))
    p = params_from_mapping("orca", base)
    assert isinstance(p, OrcaParams)
    return p


def _gaps(pos: FloatArray, radii: FloatArray) -> FloatArray:
    """Surface gaps (N, N) [m] between every pair (inf on the diagonal)."""
    d = np.hypot(pos[:, None, 0] - pos[None, :, 0], pos[:, None, 1] - pos[None, :, 1])
    g = d - radii[:, None] - radii[None, :]
    np.fill_diagonal(g, np.inf)
    return g


def run_ideal(
    scenario: Scenario,
    params: OrcaParams | None = None,
    *,
    seed: int = 0,
    trajectories: list[FloatArray] | None = None,
) -> dict[str, Any]:
    """Run ``scenario`` with ORCA in RVO2's own simulator; the metrics of
    :func:`swarm.bench.metrics.run_metrics` (same keys; ``controller`` is ``"orca-ideal"``).

    ``params.seed`` is replaced by ``seed`` (the nudge). ``trajectories``, when given, receives
    one ``(N, 2)`` array of positions [m] per step (NaN before an agent's spawn). An agent
    without a path (the agent process would report ``no_path``) is counted as not arrived.
    """
    from swarm.control.controllers.orca import PathCarrot, preferred_velocity, rvo_simulator
    from swarm.control.safety_numba import obstacle_constraints_kernel
    from swarm.planning.thetastar import NoPathError, ThetaStar

    t0 = time.perf_counter()
    p = replace(params if params is not None else ideal_params(), seed=float(seed))
    grid = scenario.load_grid()
    occupied = np.ascontiguousarray(grid.occupied, dtype=np.bool_)
    ox, oy = grid.origin
    res = grid.resolution
    specs = list(scenario.agents)
    n = len(specs)
    planners: dict[float, ThetaStar] = {}
    carrots: list[PathCarrot | None] = []
    planned: list[float | None] = []
    for a in specs:
        planner = planners.setdefault(a.radius, ThetaStar(grid, a.radius))
        try:
            path = planner.plan(a.start, a.goal)
        except (NoPathError, ValueError):
            carrots.append(None)
            planned.append(None)
            continue
        carrots.append(PathCarrot(path.waypoints, p.lookahead, p.slow_radius, p.shortcut))
        planned.append(float(path.length))
    sim = rvo_simulator(grid, p.time_step)
    dt = float(p.time_step)
    radii = np.array([a.radius for a in specs], dtype=np.float64)
    goals = np.array([a.goal for a in specs], dtype=np.float64)
    pos = np.array([a.start for a in specs], dtype=np.float64)
    row = [-1] * n  # the agent's index in the simulator, once spawned
    rngs = [np.random.default_rng([int(seed), zlib.crc32(a.id.encode())]) for a in specs]
    arrival: list[float | None] = [None] * n
    driven = np.zeros(n)
    min_gap = math.inf
    touching = np.zeros((n, n), dtype=bool)
    on_wall = np.zeros(n, dtype=bool)
    aa = ao = 0
    limit = float(scenario.world.time_limit)
    t = 0.0
    steps = 0

    def visible(a: tuple[float, float], b: tuple[float, float], r: float) -> bool:
        return bool(sim.query_visibility(a, b, r))

    while t < limit - 1e-9:
        for i, a in enumerate(specs):
            if row[i] < 0 and carrots[i] is not None and a.spawn_at <= t + 1e-9:
                row[i] = sim.add_agent(
                    (float(a.start[0]), float(a.start[1])), p.neighbor_dist,
                    int(p.max_neighbors), p.time_horizon, p.time_horizon_obst,
                    a.radius + p.radius_margin, a.max_speed, (0.0, 0.0),
                )  # fmt: skip
        live = [i for i in range(n) if row[i] >= 0]
        if all(arrival[i] is not None for i in range(n) if carrots[i] is not None) and all(
            a.spawn_at <= t + 1e-9 for a, c in zip(specs, carrots, strict=True) if c is not None
        ):
            break
        for i in live:
            a = specs[i]
            c = carrots[i]
            assert c is not None
            failed = a.fail_at is not None and t >= a.fail_at - 1e-9
            if failed:
                sim.set_agent_max_speed(row[i], 0.0)
            if arrival[i] is not None or failed:
                sim.set_agent_pref_velocity(row[i], (0.0, 0.0))
                continue
            d_goal = float(np.hypot(*(goals[i] - pos[i])))
            carrot = c.point(pos[i], goals[i], a.radius, visible)
            pv = preferred_velocity(pos[i], carrot, d_goal, a.max_speed, p, rngs[i])
            sim.set_agent_pref_velocity(row[i], (float(pv[0]), float(pv[1])))
        sim.do_step()
        steps += 1
        t = steps * dt
        for i in live:
            q = sim.get_agent_position(row[i])
            new = np.array([q.x, q.y], dtype=np.float64)
            driven[i] += float(np.hypot(*(new - pos[i])))
            pos[i] = new
            if arrival[i] is None and float(np.hypot(*(goals[i] - new))) <= p.goal_tolerance:
                arrival[i] = t
        if trajectories is not None:
            snap = np.full((n, 2), np.nan)
            snap[live] = pos[live]
            trajectories.append(snap)
        idx = np.array(live, dtype=np.int64)
        if len(idx) > 1:
            g = _gaps(pos[idx], radii[idx])
            min_gap = min(min_gap, float(g.min()))
            now = np.zeros((n, n), dtype=bool)
            now[np.ix_(idx, idx)] = g < -CONTACT_TOLERANCE
            aa += int(np.sum(np.triu(now & ~touching, 1)))
            touching = now
        for i in live:
            dist, _ = obstacle_constraints_kernel(
                occupied, ox, oy, res, pos[i, 0], pos[i, 1], radii[i] + 0.5, 8
            )
            wall = len(dist) > 0 and float(dist.min()) - radii[i] < -CONTACT_TOLERANCE
            ao += int(wall and not on_wall[i])
            on_wall[i] = wall
    expected = [i for i, a in enumerate(specs) if a.fail_at is None]
    done = [i for i in expected if arrival[i] is not None]
    at = {i: float(v) for i, v in enumerate(arrival) if v is not None}
    finishes = [at[i] for i in done]
    ttg = [at[i] - specs[i].spawn_at for i in done]
    ratios = [float(driven[i]) / length for i in done if (length := planned[i])]
    return {
        "scenario": scenario.name,
        "controller": IDEAL,
        "transport": "rvo2",
        "seed": int(seed),
        "arrived": len(done),
        "total": len(expected),
        "agent_agent": aa,
        "agent_obstacle": ao,
        "min_separation": None if math.isinf(min_gap) else min_gap,
        "makespan": max(finishes) if finishes else None,
        "mean_time_to_goal": float(np.mean(ttg)) if ttg else None,
        "path_ratio": float(np.mean(ratios)) if ratios else None,
        "deadlocks": 0,
        "deadlocked": [],
        "sim_time": t,
        "wall_time": time.perf_counter() - t0,
        "statuses": {"arrived": len(done), "timeout": len(expected) - len(done)},
        "success": bool(len(done) == len(expected) and aa == 0 and ao == 0),
        "arrival_times": {specs[i].id: arrival[i] for i in range(n)},
        "path_lengths": {specs[i].id: float(driven[i]) for i in range(n)},
        "params": {"time_horizon": p.time_horizon, "nudge": p.nudge},
    }
