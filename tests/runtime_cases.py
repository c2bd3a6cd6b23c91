"""A test helper: run a small case through the real runtime (the world and agent code over the
in-process bus, :func:`swarm.runtime.run.run_scenario`) and read its outcome."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

from swarm.core.grid import OccupancyGrid
from swarm.runtime.run import run_scenario
from swarm.scenario.spec import AgentSpec, ControllerSpec, Scenario, WorldSpec, make_scenario


@dataclass(frozen=True)
class Outcome:
    """The report's figures a test looks at (agents made to fail are not counted)."""

    arrived: int
    total: int
    agent_agent: int
    agent_obstacle: int
    min_separation: float | None
    makespan: float | None
    arrival_times: dict[str, float]


def case(
    grid: OccupancyGrid,
    agents: Sequence[AgentSpec],
    *,
    limit: float = 40.0,
    controller: str = "dipole-flow",
    params: dict[str, Any] | None = None,
) -> Scenario:
    """A scenario of ``agents`` on ``grid`` (dt 0.01 s, 20 Hz, ``limit`` [s])."""
    return make_scenario(
        "test",
        grid,
        agents,
        world=WorldSpec(time_limit=limit),
        controller=ControllerSpec(controller, dict(params or {})),
    )


def outcome(scenario: Scenario, seed: int = 0) -> Outcome:
    """Run ``scenario`` in this process (lockstep) and summarise its report."""
    rep = run_scenario(scenario, seed=seed, transport="inproc", write=False).report
    expected = [a for a in rep["agents"] if a["status"] != "failed"]
    return Outcome(
        arrived=sum(1 for a in expected if a["arrived"]),
        total=len(expected),
        agent_agent=rep["collisions"]["agent_agent"],
        agent_obstacle=rep["collisions"]["agent_obstacle"],
        min_separation=rep["min_separation"],
        makespan=rep["makespan"],
        arrival_times={a["id"]: a["time_to_goal"] for a in expected if a["arrived"]},
    )
