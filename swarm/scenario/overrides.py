"""Changes to a loaded scenario: command-line overrides and the benchmarks' seeded starts."""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from swarm.core.errors import InputError
from swarm.scenario.spec import CLOCK_MODES, ControllerSpec, Scenario

__all__ = ["START_JITTER", "apply_overrides", "perturb_starts", "scenario_with"]

START_JITTER = 0.03
"""Largest seeded start perturbation [m] of :func:`perturb_starts`."""


def scenario_with(scenario: Scenario, **changes: Any) -> Scenario:
    """A copy of ``scenario`` with fields replaced (``dataclasses.replace``); the grid cache is
    kept when the map stays the same."""
    new = replace(scenario, **changes)

    def key(s: Scenario) -> tuple[Any, ...]:  # the automatic subdivision follows the agents
        if s.subdivide is not None:
            return (s.map_file, s.resolution, s.subdivide)
        radius = min((a.radius for a in s.agents), default=0.0)
        points = tuple((a.start, a.goal) for a in s.agents)  # swarm.core.grid.subdivision_matters
        return (s.map_file, s.resolution, None, radius, points)

    same_map = key(new) == key(scenario)
    if same_map:
        new._grid_cache.update(scenario._grid_cache)
    return new


def apply_overrides(
    scenario: Scenario,
    *,
    controller: str | None = None,
    mode: str | None = None,
    delay_ms: float | None = None,
    jitter_ms: float | None = None,
    loss: float | None = None,
) -> Scenario:
    """Apply command-line overrides (``--controller``, ``--mode``, ``--net-delay``,
    ``--net-jitter``, ``--net-loss``); ``None`` keeps the scenario's value.

    Raises :class:`InputError` naming the option for a bad value. Changing the controller drops
    the scenario's controller parameters only when the name differs (they belong to the other
    controller).
    """
    ctrl = scenario.controller
    if controller is not None and controller != ctrl.name:
        if not controller.strip():
            raise InputError("must not be empty", field="--controller", fix="name a controller")
        ctrl = ControllerSpec(name=controller, params={})
        from swarm.scenario.loader import check_controller

        try:
            check_controller(ctrl)
        except InputError as exc:
            raise InputError(exc.message, field="--controller", fix=exc.fix) from None
    world = scenario.world
    if mode is not None:
        if mode not in CLOCK_MODES:
            raise InputError(
                f"unknown mode {mode!r}", field="--mode", fix=f"use one of {', '.join(CLOCK_MODES)}"
            )
        world = replace(world, mode=mode)
    net = scenario.network
    if delay_ms is not None:
        _check_opt(delay_ms, "--net-delay", "a delay >= 0 in milliseconds", lo=0.0)
        net = replace(net, delay_ms=float(delay_ms))
    if jitter_ms is not None:
        _check_opt(jitter_ms, "--net-jitter", "a jitter >= 0 in milliseconds", lo=0.0)
        net = replace(net, jitter_ms=float(jitter_ms))
    if loss is not None:
        _check_opt(loss, "--net-loss", "a probability in [0, 1]", lo=0.0, hi=1.0)
        net = replace(net, loss=float(loss))
    return scenario_with(scenario, controller=ctrl, world=world, network=net)


def _check_opt(value: float, option: str, what: str, *, lo: float, hi: float | None = None) -> None:
    x = float(value)
    if not math.isfinite(x) or x < lo or (hi is not None and x > hi):
        raise InputError(f"must be {what}, got {value!r}", field=option, fix=f"pass {what}")


def perturb_starts(scenario: Scenario, seed: int, jitter: float = START_JITTER) -> Scenario:
    """``scenario`` with every start moved by a seeded uniform offset in a disc of radius
    ``jitter`` [m] (the benchmarks' seeds: the runtime is deterministic, so a seed varies the
    scenario).

    Offsets are drawn from ``numpy.random.default_rng(seed)`` agent by agent in scenario order
    (angle, then radius); an agent keeps its exact start when the moved disc would touch an
    obstacle (the map inflated by its radius) or the start disc of another agent spawning at the
    same time. Seed 0 is perturbed too.
    """
    grid = scenario.load_grid()
    rng = np.random.default_rng(seed)
    inflated: dict[float, Any] = {}
    moved: list[Any] = []
    for a in scenario.agents:
        ang = rng.uniform(0.0, 2.0 * math.pi)
        rad = jitter * math.sqrt(rng.uniform())
        x = a.start[0] + rad * math.cos(ang)
        y = a.start[1] + rad * math.sin(ang)
        free = inflated.setdefault(a.radius, grid.inflate(a.radius)).is_free((x, y))
        clear = all(
            math.hypot(x - b.start[0], y - b.start[1]) > a.radius + b.radius
            for b in [*moved, *scenario.agents[len(moved) + 1 :]]
            if b.spawn_at == a.spawn_at
        )
        moved.append(replace(a, start=(x, y)) if free and clear else a)
    return scenario_with(scenario, agents=tuple(moved))
