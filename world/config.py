"""The world process's configuration: :class:`WorldConfig`, what ``swarm world`` and the
in-process runner build from a scenario."""

from __future__ import annotations

from dataclasses import dataclass, field

from swarm.core.grid import OccupancyGrid
from swarm.scenario.spec import AgentSpec, MapChangeSpec, MoverSpec, Scenario
from swarm.wire import keys

__all__ = ["WorldConfig"]


@dataclass(frozen=True)
class WorldConfig:
    """Everything the world process needs. Times [s]: ``dt``, ``time_limit`` simulated (``None``
    = serve until stopped); the ``*_timeout`` ones are wall-clock bounds."""

    grid: OccupancyGrid
    name: str = keys.DEFAULT_WORLD
    scenario: str = "world"
    dt: float = 0.01
    rate: float = 20.0
    time_limit: float | None = 120.0
    mode: str = "lockstep"
    realtime_factor: float = 1.0
    schedule: tuple[AgentSpec, ...] = ()
    map_changes: tuple[MapChangeSpec, ...] = ()
    movers: tuple[MoverSpec, ...] = ()
    controller: str = ""
    params: dict[str, float] = field(default_factory=dict)
    seed: int = 0
    transport: str = "zenoh"
    max_agents: int | None = 1000
    end_when_done: bool = True
    lockstep_timeout: float = 2.0
    first_command_timeout: float = 60.0
    spawn_timeout: float = 60.0
    fail_timeout: float = 10.0
    stale_after: float = 0.5
    silence_timeout: float = 5.0
    heartbeat: float = 0.25

    @classmethod
    def from_scenario(
        cls, scenario: Scenario, *, seed: int, transport: str, name: str
    ) -> WorldConfig:
        """The world of ``scenario`` (command-line overrides already applied)."""
        w = scenario.world
        return cls(
            grid=scenario.load_grid(),
            name=name,
            scenario=scenario.name,
            dt=w.dt,
            rate=w.rate,
            time_limit=w.time_limit,
            mode=w.mode,
            realtime_factor=w.realtime_factor,
            schedule=tuple(scenario.agents),
            map_changes=tuple(scenario.map_changes),
            movers=tuple(scenario.movers),
            controller=scenario.controller.name,
            params=dict(scenario.controller.params),
            seed=seed,
            transport=transport,
        )

    @property
    def steps_per_tick(self) -> int:
        """Physics steps per broadcast, at least 1."""
        return max(1, round(1.0 / (self.rate * self.dt)))
