"""The world process's configuration: :class:`WorldConfig` (what ``swarm world`` and the
in-process runner build from a scenario) and :func:`controller_radius` (the neighbour radius a
controller uses, from which the state tiles are sized)."""

from __future__ import annotations

from dataclasses import dataclass, field

from swarm.control.params import DEFAULT_NEIGHBOUR_RADIUS
from swarm.core.grid import OccupancyGrid
from swarm.scenario.spec import AgentSpec, MapChangeSpec, MoverSpec, Scenario
from swarm.wire import keys

__all__ = ["WorldConfig", "controller_radius"]


@dataclass(frozen=True)
class WorldConfig:
    """Everything the world process needs. Times [s]: ``dt``, ``time_limit`` simulated (``None``
    = serve until stopped); the ``*_timeout`` ones are wall-clock bounds. ``tile_size`` [m] of
    the state tiles (:mod:`world.broadcast`): ``None`` = :meth:`tile_edge`'s default from the
    neighbour radius, 0 = no tiles (the full state to everyone); ``near_size`` [m] of the
    neighbourhood tiles (:meth:`near_edge`)."""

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
    overload_grace: float = 10.0  # a token gone while the world is starved: wait this long
    heartbeat: float = 0.25
    tile_size: float | None = None
    near_size: float | None = None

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
            tile_size=w.tile_size,
            near_size=w.near_size,
            overload_grace=w.overload_grace,
        )

    def tile_edge(self) -> float:
        """The tile size [m] in force: ``tile_size``, or twice the neighbour radius of the
        scenario's controller (its ``neighbour_radius`` / ORCA's ``neighbor_dist``; the default
        radius for a controller that ignores its peers), so that an agent's neighbourhood spans
        two to three tiles each way."""
        if self.tile_size is not None:
            return max(0.0, self.tile_size)
        return 2.0 * controller_radius(self.controller, self.params)

    def near_edge(self) -> float:
        """The neighbourhood tile size [m] in force (:mod:`swarm.wire.near`): ``near_size``, or
        half the tile size; 0 without tiles."""
        tile = self.tile_edge()
        if tile <= 0:
            return 0.0
        return max(0.0, 0.5 * tile if self.near_size is None else self.near_size)

    @property
    def steps_per_tick(self) -> int:
        """Physics steps per broadcast, at least 1."""
        return max(1, round(1.0 / (self.rate * self.dt)))


def controller_radius(controller: str, params: dict[str, float]) -> float:
    """The neighbour radius [m] of ``controller`` with ``params`` (the default radius when it has
    none, ignores its peers, or the parameters do not make sense: the agent will say why)."""
    from swarm.control.registry import DEFAULT_CONTROLLER, params_from_mapping

    try:
        p = params_from_mapping(controller or DEFAULT_CONTROLLER, params)
    except Exception:
        return DEFAULT_NEIGHBOUR_RADIUS
    r = float(getattr(p, "neighbour_radius", getattr(p, "neighbor_dist", 0.0)) or 0.0)
    return r if r > 0 else DEFAULT_NEIGHBOUR_RADIUS
