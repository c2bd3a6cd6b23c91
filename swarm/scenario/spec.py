"""The scenario's types: what the launcher, the world and the agents agree on.

:func:`swarm.scenario.loader.load_scenario` fills them from a TOML file (``docs/contract.md``);
:func:`make_scenario` builds one in Python around a grid that is already in memory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

from swarm.core.edits import MapEdit
from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid, auto_subdivision, subdivision_matters

__all__ = [
    "CLOCK_MODES",
    "DEFAULT_AGENT_RADIUS",
    "DEFAULT_MAX_SPEED",
    "AgentSpec",
    "ControllerSpec",
    "MapChangeSpec",
    "MoverSpec",
    "NetworkSpec",
    "Scenario",
    "WorldSpec",
    "make_scenario",
    "read_scenario_map",
]

DEFAULT_AGENT_RADIUS = 0.3
"""[m] radius of an agent that does not give one."""
DEFAULT_MAX_SPEED = 1.0
"""[m/s] speed limit of an agent that does not give one."""
CLOCK_MODES = ("lockstep", "realtime")
"""``[world] mode``: the world waits for every agent each tick, or keeps the wall clock."""


@dataclass(frozen=True)
class AgentSpec:
    """One agent. Positions [m, world frame], radius [m], speed [m/s], times [s, simulated]."""

    id: str
    start: tuple[float, float]
    goal: tuple[float, float]
    radius: float = DEFAULT_AGENT_RADIUS
    max_speed: float = DEFAULT_MAX_SPEED
    spawn_at: float = 0.0
    fail_at: float | None = None


@dataclass(frozen=True)
class MapChangeSpec:
    """``[[map_changes]]``: ``edit`` applied at simulated time ``at`` [s]; ``origin`` names the
    table ("map_changes[0]") for messages."""

    at: float
    edit: MapEdit
    origin: str = ""


@dataclass(frozen=True)
class MoverSpec:
    """``[[movers]]``: a non-cooperative body (a person) that follows ``path`` (points [m]) at
    ``speed`` [m/s] from ``spawn_at`` [s, simulated], back and forth when ``loop``, else it stops
    at the end; ``origin`` names the table."""

    id: str
    path: tuple[tuple[float, float], ...]
    radius: float = 0.3
    speed: float = 1.0
    loop: bool = False
    spawn_at: float = 0.0
    origin: str = ""


@dataclass(frozen=True)
class WorldSpec:
    """The world's clock. ``dt`` physics step [s]; ``rate`` state broadcasts [Hz];
    ``time_limit`` [s, simulated]; ``mode`` "lockstep" or "realtime"; ``tile_size`` [m] of the
    state tiles (``None``: from the neighbour radius; 0: no tiles, the full state to all);
    ``near_size`` [m]: edge of the tiles of the neighbourhood messages (``None``: half the tile
    size; 0: none, agents follow the tiles; :mod:`swarm.wire.near`); ``overload_grace`` [s,
    wall]: in realtime, how long a token that goes while the world is itself starved for CPU
    may take to come back before its agent is declared lost (:mod:`world.timeliness`)."""

    dt: float = 0.01
    rate: float = 20.0
    time_limit: float = 120.0
    mode: str = "lockstep"
    realtime_factor: float = 1.0
    tile_size: float | None = None
    near_size: float | None = None
    overload_grace: float = 10.0


@dataclass(frozen=True)
class NetworkSpec:
    """Injected receive-side impairment of every message an agent receives."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0


@dataclass(frozen=True)
class ControllerSpec:
    """``[controller]``: the controller's ``name`` and its parameters by key (validated by the
    agent that makes the controller, :func:`swarm.control.registry.params_from_mapping`)."""

    name: str = "dipole-flow"
    params: dict[str, float] = field(default_factory=dict)


@dataclass(frozen=True)
class Scenario:
    """A loaded, validated scenario. ``map_file`` is absolute; ``source`` is the TOML path."""

    name: str
    source: Path
    map_file: Path
    resolution: float | None
    world: WorldSpec
    controller: ControllerSpec
    agents: tuple[AgentSpec, ...]
    network: NetworkSpec = NetworkSpec()
    origins: tuple[str, ...] = ()
    """Per agent, where it was defined ("agents[3]" or "groups[1]"), for error messages."""
    map_changes: tuple[MapChangeSpec, ...] = ()
    """``[[map_changes]]``, sorted by time (:mod:`swarm.scenario.changes`)."""
    movers: tuple[MoverSpec, ...] = ()
    """``[[movers]]``: people and other non-cooperative bodies (:mod:`swarm.scenario.movers`)."""
    subdivide: int | None = None
    """``[map] subdivide = k`` (extension): every map cell is split into ``k x k`` cells of
    ``resolution / k`` [m] before use; the map's extent in metres is unchanged. ``None`` (the
    key absent): chosen for the smallest agent radius by
    :func:`~swarm.core.grid.auto_subdivision` (1 unless the cells are coarse for it)."""
    _grid_cache: dict[str, OccupancyGrid] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def load_grid(self) -> OccupancyGrid:
        """The scenario's map as an :class:`~swarm.core.grid.OccupancyGrid` (loaded once,
        cached; ``subdivide`` applied, or the automatic factor).

        Raises :class:`~swarm.core.errors.InputError` naming ``map.file`` when the map cannot be
        read.
        """
        cached = self._grid_cache.get("grid")
        if cached is not None:
            return cached
        grid = read_scenario_map(self.map_file, self.resolution, self.source)
        k = self.subdivide
        if k is None:
            radius = min((a.radius for a in self.agents), default=0.0)
            k = auto_subdivision(grid.resolution, grid.width * grid.height, radius)
            points = [p for a in self.agents for p in (a.start, a.goal)]
            if not subdivision_matters(grid, k, radius, points):
                k = 1
        if k > 1:
            grid = grid.subdivide(k)
        self._grid_cache["grid"] = grid
        return grid

    def agent(self, agent_id: str) -> AgentSpec:
        """The agent with ``agent_id``; ``KeyError`` if there is none."""
        for spec in self.agents:
            if spec.id == agent_id:
                return spec
        raise KeyError(agent_id)


def read_scenario_map(map_file: Path, resolution: float | None, source: Path) -> OccupancyGrid:
    from swarm.core.maps import load_map  # PIL only where a map is read

    try:
        return load_map(map_file, resolution=resolution)
    except FileNotFoundError:
        raise InputError(
            f"map file not found: {map_file}",
            file=str(source),
            field="map.file",
            fix="the path is relative to the scenario file's folder",
        ) from None
    except InputError as exc:
        raise InputError(str(exc), file=str(source), field="map.file") from None


def make_scenario(
    name: str,
    grid: OccupancyGrid,
    agents: Sequence[AgentSpec],
    *,
    world: WorldSpec | None = None,
    controller: ControllerSpec | None = None,
    network: NetworkSpec | None = None,
) -> Scenario:
    """A scenario around ``grid`` (already in memory; its ``source`` stands for the map file),
    for the in-process runner and scripts. No file is read; the checks of the loader are not
    made (the world still refuses bodies that do not fit)."""
    sc = Scenario(
        name=name,
        source=Path(f"<{name}>"),
        map_file=Path(grid.source or f"<{name} map>"),
        resolution=grid.resolution,
        world=world or WorldSpec(),
        controller=controller or ControllerSpec(),
        agents=tuple(agents),
        network=network or NetworkSpec(),
    )
    sc._grid_cache["grid"] = grid
    return sc
