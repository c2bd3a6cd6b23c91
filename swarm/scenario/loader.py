"""Scenario files (TOML): the one validating loader (CONTRACT.md "Scenario file").

Data types are fixed here so that the launcher, the world and the agents agree on them; the
loader fills them.

Loader rules (beyond the contract's schema):

* Every table rejects unknown keys with the dotted field and a did-you-mean hint, e.g.
  ``s.toml: agents[2].strat: unknown key (did you mean 'start'?)``. Indices in field names are
  0-based positions in the TOML array (``agents[0]`` is the first ``[[agents]]`` table).
* Default ids: an agent without ``id`` is ``a<k>``, ``k`` its 1-based position in the final agent
  list, which holds every ``[[agents]]`` table in file order followed by the agents of each
  ``[[groups]]`` table in file order. Ids must be unique.
* Group generators (``[[groups]]``, ``kind`` selects one):

  - ``circle``: ``count`` agents evenly spaced on the circle ``center``/``radius`` [m], the first
    at angle ``phase`` [rad, from +x, counter-clockwise], each going to the antipodal point.
  - ``line``: ``count`` agents evenly spread on the segment ``starts = [[x0, y0], [x1, y1]]``
    (ends included; a single agent sits at the midpoint), agent ``k`` going to point ``k`` of the
    segment ``goals`` spread the same way.
  - ``swap``: two queues of ``count`` agents each swap the ends of a corridor: ``ends = [A, B]``;
    the queue at ``A`` stands at ``A - k*spacing*u`` (``u`` the unit vector from A to B, so it
    queues behind ``A``), the queue at ``B`` at ``B + k*spacing*u``; each queue drives through
    to the other end keeping its order (the front agent goes to the deepest slot), so no agent
    has to pass a queue-mate that has already arrived. ``spacing`` [m, centre to centre]
    defaults to ``2*agent_radius + 0.2``.

  Every group also takes ``agent_radius`` (0.3 m), ``max_speed`` (1.0 m/s) and ``spawn_at``
  (0.0 s).
* ``[map] subdivide = k`` (optional integer, default 1; an extension of the contract): every map
  cell is split into ``k x k`` cells of ``resolution / k`` metres, same extent. Needed for maps
  with one-cell aisles (MovingAI warehouses): exact inflation closes a one-cell aisle for any
  radius > 0, a subdivided one keeps a lane on its centre line. Consumers must get the grid from
  :meth:`Scenario.load_grid`, which applies it.
* Checks that need the map (done by :func:`load_scenario` unless ``check_map=False``): every start
  and goal lies in the map and is free for the agent's radius (``grid.inflate(r).is_free(p)``).
  Independently of the map: agents spawning at the same time must not overlap at their starts,
  and the goals of agents that are not made to fail must not overlap (they could never all
  arrive).
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from swarm.core.errors import InputError

if TYPE_CHECKING:
    from swarm.core.grid import OccupancyGrid

__all__ = [
    "DEFAULT_AGENT_RADIUS",
    "DEFAULT_MAX_SPEED",
    "GROUP_KINDS",
    "MODES",
    "AgentSpec",
    "ControllerSpec",
    "NetworkSpec",
    "Scenario",
    "WorldSpec",
    "apply_overrides",
    "check_positions",
    "circle_positions",
    "load_scenario",
    "parse_scenario",
    "scenario_with",
    "subdivide_grid",
    "swap_positions",
]

DEFAULT_AGENT_RADIUS = 0.3
DEFAULT_MAX_SPEED = 1.0
MODES = ("lockstep", "realtime")
GROUP_KINDS = ("circle", "line", "swap")
IMAGE_SUFFIXES = (".png", ".pgm", ".bmp", ".jpg", ".jpeg", ".tif", ".tiff", ".gif")


@dataclass(frozen=True)
class AgentSpec:
    """One agent. Positions [m, world frame], radius [m], speed [m/s], times [s, simulated]."""

    id: str
    start: tuple[float, float]
    goal: tuple[float, float]
    radius: float = 0.3
    max_speed: float = 1.0
    spawn_at: float = 0.0
    fail_at: float | None = None


@dataclass(frozen=True)
class WorldSpec:
    """The world's clock. ``dt`` physics step [s]; ``rate`` state broadcasts [Hz];
    ``time_limit`` [s, simulated]; ``mode`` "lockstep" or "realtime"."""

    dt: float = 0.01
    rate: float = 20.0
    time_limit: float = 120.0
    mode: str = "lockstep"
    realtime_factor: float = 1.0


@dataclass(frozen=True)
class NetworkSpec:
    """Injected receive-side impairment of every message an agent receives."""

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    loss: float = 0.0


@dataclass(frozen=True)
class ControllerSpec:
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
    subdivide: int = 1
    """``[map] subdivide = k`` (extension): every map cell is split into ``k x k`` cells of
    ``resolution / k`` [m] before use; the map's extent in metres is unchanged."""
    _grid_cache: dict[str, OccupancyGrid] = field(
        default_factory=dict, init=False, repr=False, compare=False
    )

    def load_grid(self) -> OccupancyGrid:
        """The scenario's map as an :class:`~swarm.core.grid.OccupancyGrid` (loaded once, cached).

        Raises :class:`~swarm.core.errors.InputError` naming ``map.file`` when the map cannot be read.
        """
        cached = self._grid_cache.get("grid")
        if cached is not None:
            return cached
        grid = _read_map(self.map_file, self.resolution, self.source)
        if self.subdivide > 1:
            grid = subdivide_grid(grid, self.subdivide)
        self._grid_cache["grid"] = grid
        return grid

    def agent(self, agent_id: str) -> AgentSpec:
        """The agent with ``agent_id``; ``KeyError`` if there is none."""
        for spec in self.agents:
            if spec.id == agent_id:
                return spec
        raise KeyError(agent_id)


# ---------------------------------------------------------------------------------- loading


def load_scenario(path: str | Path, *, check_map: bool = True) -> Scenario:
    """Read and validate a scenario TOML file.

    Args:
        path: the TOML file; ``map.file`` inside it is relative to the file's folder.
        check_map: also load the map and check that every start and goal is inside it and free
            for the agent's radius (the map is then cached on the returned scenario).

    Raises:
        InputError: unreadable file, TOML syntax error (with its line), unknown key (with a
            did-you-mean hint), bad value, missing map file, or a start/goal outside the map or
            in an (inflated) obstacle. The message names the file, the field and the fix.
    """
    src = Path(path)
    shown = str(path)
    try:
        text = src.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise InputError(
            "scenario file not found", file=shown, fix="check the path to the .toml file"
        ) from None
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"cannot read scenario file: {exc}", file=shown) from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(
            f"TOML syntax error: {exc}", file=shown, fix="fix the TOML syntax at that line"
        ) from None
    scenario = parse_scenario(data, src, shown=shown)
    if check_map:
        check_positions(scenario)
    return scenario


def parse_scenario(data: Mapping[str, Any], source: Path, *, shown: str | None = None) -> Scenario:
    """Validate an already parsed TOML document (``data``) read from ``source``.

    Does everything :func:`load_scenario` does except loading the map (see
    :func:`check_positions`). ``shown`` is how the file is named in error messages (default:
    ``str(source)``).
    """
    r = _Reader(shown if shown is not None else str(source))
    r.keys(data, "", _TOP_KEYS)

    name = r.string(data, "name", "name", default=source.stem)
    if not name.strip():
        raise r.error("name", "must not be empty", "give the scenario a name or drop the key")

    map_file, resolution, subdivide = _parse_map(r, data, source)
    world = _parse_world(r, data)
    controller = _parse_controller(r, data)
    network = _parse_network(r, data)

    explicit = r.array_of_tables(data, "agents")
    groups = r.array_of_tables(data, "groups")
    drafts: list[_Draft] = [_parse_agent(r, tbl, f"agents[{i}]") for i, tbl in enumerate(explicit)]
    for g, tbl in enumerate(groups):
        drafts.extend(_parse_group(r, tbl, f"groups[{g}]"))

    agents: list[AgentSpec] = []
    where: dict[str, str] = {}
    for k, d in enumerate(drafts, start=1):
        agent_id = d.id if d.id is not None else f"a{k}"
        if agent_id in where:
            raise r.error(
                d.field_of("id"),
                f"duplicate agent id {agent_id!r} (also used by {where[agent_id]})",
                "give every agent a unique id (agents without one are a1, a2, ... by position)",
            )
        where[agent_id] = d.origin
        agents.append(
            AgentSpec(
                id=agent_id,
                start=d.start,
                goal=d.goal,
                radius=d.radius,
                max_speed=d.max_speed,
                spawn_at=d.spawn_at,
                fail_at=d.fail_at,
            )
        )
    _check_overlaps(r, agents, drafts)
    return Scenario(
        name=name,
        source=source.resolve(),
        map_file=map_file,
        resolution=resolution,
        world=world,
        controller=controller,
        agents=tuple(agents),
        network=network,
        origins=tuple(d.origin.split(" ")[0] for d in drafts),
        subdivide=subdivide,
    )


def check_positions(scenario: Scenario, grid: OccupancyGrid | None = None) -> None:
    """Check that every start and goal is inside the map and free for its agent's radius.

    ``grid`` defaults to :meth:`Scenario.load_grid`. Raises :class:`InputError` naming
    ``agents[i].start`` / ``agents[i].goal`` (or the group that generated the agent) and the
    nearest free point as the fix.
    """
    grid = scenario.load_grid() if grid is None else grid
    shown = str(scenario.source)
    origins = scenario.origins or tuple(f"agents[{i}]" for i in range(len(scenario.agents)))
    for radius in sorted({a.radius for a in scenario.agents}):
        inflated = grid.inflate(radius)
        idx = [i for i, a in enumerate(scenario.agents) if a.radius == radius]
        for which in ("start", "goal"):
            pts = np.array([getattr(scenario.agents[i], which) for i in idx], dtype=np.float64)
            inside = grid.contains(pts)
            free = inflated.is_free(pts)
            bad = np.flatnonzero(~(inside & free))
            if len(bad) == 0:
                continue
            i = idx[int(bad[0])]
            a = scenario.agents[i]
            p = getattr(a, which)
            fld = f"{origins[i]}.{which}" if origins[i].startswith("agents[") else origins[i]
            label = f"agent {a.id} {which} ({p[0]:g}, {p[1]:g})"
            xmin, xmax, ymin, ymax = grid.extent
            if not bool(inside[bad[0]]):
                raise InputError(
                    f"{label} is outside the map "
                    f"(x in [{xmin:g}, {xmax:g}], y in [{ymin:g}, {ymax:g}] m)",
                    file=shown,
                    field=fld,
                    fix=_nearest_free_hint(inflated, p, radius),
                )
            raise InputError(
                f"{label} is inside an obstacle or closer than the agent's radius "
                f"{radius:g} m to one",
                file=shown,
                field=fld,
                fix=_nearest_free_hint(inflated, p, radius),
            )


def subdivide_grid(grid: OccupancyGrid, k: int) -> OccupancyGrid:
    """``grid`` with every cell split into ``k x k`` cells of ``grid.resolution / k`` [m]; same
    origin and extent, same blocked area. Lets a disc robot of radius < half a cell use a one-cell
    aisle, which exact inflation of the coarse grid closes (its cells touch the walls)."""
    from swarm.core.grid import OccupancyGrid

    if k < 1:
        raise ValueError(f"subdivide must be >= 1, got {k}")
    if k == 1:
        return grid
    fine = np.repeat(np.repeat(grid.occupied, k, axis=0), k, axis=1)
    return OccupancyGrid(fine, grid.resolution / k, grid.origin, grid.source)


def scenario_with(scenario: Scenario, **changes: Any) -> Scenario:
    """A copy of ``scenario`` with fields replaced (``dataclasses.replace``); the grid cache is
    kept when the map stays the same."""
    new = replace(scenario, **changes)
    same_map = (new.map_file, new.resolution, new.subdivide) == (
        scenario.map_file,
        scenario.resolution,
        scenario.subdivide,
    )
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
    world = scenario.world
    if mode is not None:
        if mode not in MODES:
            raise InputError(
                f"unknown mode {mode!r}", field="--mode", fix=f"use one of {', '.join(MODES)}"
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


# ---------------------------------------------------------------------------------- internals

_TOP_KEYS = ("name", "map", "world", "controller", "agents", "groups", "network")
_MAP_KEYS = ("file", "resolution", "subdivide")
_WORLD_KEYS = ("dt", "rate", "time_limit", "mode", "realtime_factor")
_NETWORK_KEYS = ("delay_ms", "jitter_ms", "loss")
_AGENT_KEYS = ("id", "start", "goal", "radius", "max_speed", "spawn_at", "fail_at")
_GROUP_COMMON = ("kind", "count", "agent_radius", "max_speed", "spawn_at")
_GROUP_KEYS: dict[str, tuple[str, ...]] = {
    "circle": (*_GROUP_COMMON, "center", "radius", "phase"),
    "line": (*_GROUP_COMMON, "starts", "goals"),
    "swap": (*_GROUP_COMMON, "ends", "spacing"),
}


@dataclass
class _Draft:
    """An agent before its default id is known; ``origin`` names where it came from."""

    id: str | None
    start: tuple[float, float]
    goal: tuple[float, float]
    radius: float
    max_speed: float
    spawn_at: float
    fail_at: float | None
    origin: str  # "agents[3]" or "groups[1] (agent 4 of 8)"
    explicit: bool

    def field_of(self, key: str) -> str:
        return f"{self.origin}.{key}" if self.explicit else self.origin


class _Reader:
    """Typed access to TOML values that raises InputError naming the file and the field."""

    def __init__(self, shown: str) -> None:
        self.shown = shown

    def error(self, fld: str, message: str, fix: str | None = None) -> InputError:
        return InputError(message, file=self.shown, field=fld or None, fix=fix)

    def keys(self, table: Mapping[str, Any], prefix: str, known: Iterable[str]) -> None:
        known = tuple(known)
        for key in table:
            if key in known:
                continue
            fld = f"{prefix}.{key}" if prefix else key
            close = difflib.get_close_matches(key, known, n=1, cutoff=0.5)
            listing = f"known keys here: {', '.join(known)}"
            fix = f"did you mean {close[0]!r}?" if close else listing
            raise self.error(fld, "unknown key", fix)

    def table(self, data: Mapping[str, Any], key: str) -> Mapping[str, Any]:
        value = data.get(key, {})
        if not isinstance(value, Mapping):
            raise self.error(key, f"must be a table, got {_kind(value)}", f"write it as [{key}]")
        return value

    def array_of_tables(self, data: Mapping[str, Any], key: str) -> list[Mapping[str, Any]]:
        value = data.get(key, [])
        if isinstance(value, Mapping) or not isinstance(value, list):
            raise self.error(
                key, f"must be an array of tables, got {_kind(value)}", f"write each as [[{key}]]"
            )
        for i, item in enumerate(value):
            if not isinstance(item, Mapping):
                raise self.error(f"{key}[{i}]", f"must be a table, got {_kind(item)}")
        return list(value)

    def string(self, tbl: Mapping[str, Any], key: str, fld: str, *, default: str) -> str:
        value = tbl.get(key, default)
        if not isinstance(value, str):
            raise self.error(fld, f"must be a string, got {_kind(value)}", f'write {key} = "..."')
        return value

    def number(
        self,
        tbl: Mapping[str, Any],
        key: str,
        fld: str,
        *,
        default: float | None = None,
        lo: float | None = None,
        hi: float | None = None,
        lo_open: bool = False,
        what: str = "a number",
    ) -> float:
        if key not in tbl:
            if default is None:
                raise self.error(fld, "is required", f"add {key} = <{what}>")
            return default
        value = tbl[key]
        if isinstance(value, bool) or not isinstance(value, int | float):
            raise self.error(fld, f"must be {what}, got {_kind(value)}", f"write {key} = <{what}>")
        x = float(value)
        if not math.isfinite(x):
            raise self.error(fld, f"must be finite, got {value!r}", f"write {key} = <{what}>")
        if (lo is not None and (x < lo or (lo_open and x == lo))) or (hi is not None and x > hi):
            raise self.error(fld, f"must be {what}, got {value!r}", f"write {key} = <{what}>")
        return x

    def integer(self, tbl: Mapping[str, Any], key: str, fld: str, *, lo: int) -> int:
        if key not in tbl:
            raise self.error(fld, "is required", f"add {key} = <an integer >= {lo}>")
        value = tbl[key]
        if isinstance(value, bool) or not isinstance(value, int) or value < lo:
            raise self.error(
                fld, f"must be an integer >= {lo}, got {value!r}", f"write {key} = <integer>"
            )
        return int(value)

    def point(self, tbl: Mapping[str, Any], key: str, fld: str) -> tuple[float, float]:
        if key not in tbl:
            raise self.error(fld, "is required", f"add {key} = [x, y] in metres")
        value = tbl[key]
        if (
            not isinstance(value, list)
            or len(value) != 2
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in value)
            or not all(math.isfinite(float(v)) for v in value)
        ):
            raise self.error(
                fld,
                f"must be a point [x, y] of two numbers [m], got {value!r}",
                f"write {key} = [x, y]",
            )
        return (float(value[0]), float(value[1]))

    def segment(
        self, tbl: Mapping[str, Any], key: str, fld: str
    ) -> tuple[tuple[float, float], tuple[float, float]]:
        value = tbl.get(key)
        if not isinstance(value, list) or len(value) != 2:
            raise self.error(
                fld,
                f"must be two points [[x0, y0], [x1, y1]] [m], got {value!r}",
                f"write {key} = [[x0, y0], [x1, y1]]",
            )
        pair = {"a": value[0], "b": value[1]}
        return self.point(pair, "a", f"{fld}[0]"), self.point(pair, "b", f"{fld}[1]")


def _kind(value: object) -> str:
    if isinstance(value, bool):
        return f"a boolean ({str(value).lower()})"
    if isinstance(value, str):
        return f"a string ({value!r})"
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list):
        return "an array"
    return f"{type(value).__name__} ({value!r})"


def _parse_map(r: _Reader, data: Mapping[str, Any], source: Path) -> tuple[Path, float | None, int]:
    if "map" not in data:
        raise r.error("map", "is required", 'add a [map] table with file = "maps/....png"')
    tbl = r.table(data, "map")
    r.keys(tbl, "map", _MAP_KEYS)
    if "file" not in tbl:
        raise r.error("map.file", "is required", 'add file = "maps/....png" under [map]')
    rel = r.string(tbl, "file", "map.file", default="")
    if not rel.strip():
        raise r.error("map.file", "must not be empty", "name a .png/.pgm, .yaml or .map file")
    map_file = (source.parent / rel).resolve()
    suffix = map_file.suffix.lower()
    resolution: float | None = None
    if "resolution" in tbl:
        if suffix == ".yaml" or suffix == ".yml":
            raise r.error(
                "map.resolution",
                "a ROS map .yaml sets its own resolution",
                "drop map.resolution (or change it in the .yaml)",
            )
        resolution = r.number(
            tbl, "resolution", "map.resolution", lo=0.0, lo_open=True, what="metres per cell > 0"
        )
    subdivide = 1
    if "subdivide" in tbl:
        subdivide = r.integer(tbl, "subdivide", "map.subdivide", lo=1)
    if not map_file.is_file():
        raise r.error(
            "map.file",
            f"map file {rel!r} not found (looked for {map_file})",
            "the path is relative to the scenario file's folder",
        )
    return map_file, resolution, subdivide


def _parse_world(r: _Reader, data: Mapping[str, Any]) -> WorldSpec:
    tbl = r.table(data, "world")
    r.keys(tbl, "world", _WORLD_KEYS)
    d = WorldSpec()
    dt = r.number(tbl, "dt", "world.dt", default=d.dt, lo=0.0, lo_open=True, what="seconds > 0")
    rate = r.number(tbl, "rate", "world.rate", default=d.rate, lo=0.0, lo_open=True, what="Hz > 0")
    limit = r.number(
        tbl,
        "time_limit",
        "world.time_limit",
        default=d.time_limit,
        lo=0.0,
        lo_open=True,
        what="simulated seconds > 0",
    )
    mode = r.string(tbl, "mode", "world.mode", default=d.mode)
    if mode not in MODES:
        close = difflib.get_close_matches(mode, MODES, n=1, cutoff=0.3)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise r.error(
            "world.mode", f"unknown mode {mode!r}", f"{hint}use one of {', '.join(MODES)}"
        )
    factor = r.number(
        tbl,
        "realtime_factor",
        "world.realtime_factor",
        default=d.realtime_factor,
        lo=0.0,
        lo_open=True,
        what="a speed-up factor > 0",
    )
    return WorldSpec(dt=dt, rate=rate, time_limit=limit, mode=mode, realtime_factor=factor)


def _parse_controller(r: _Reader, data: Mapping[str, Any]) -> ControllerSpec:
    tbl = r.table(data, "controller")
    name = r.string(tbl, "name", "controller.name", default=ControllerSpec().name)
    if not name.strip():
        raise r.error("controller.name", "must not be empty", 'e.g. name = "dipole-flow"')
    params: dict[str, float] = {}
    for key, value in tbl.items():
        if key == "name":
            continue
        fld = f"controller.{key}"
        if isinstance(value, bool):
            params[key] = value
            continue
        if not isinstance(value, int | float) or not math.isfinite(float(value)):
            raise r.error(
                fld,
                f"controller parameters must be numbers or booleans, got {_kind(value)}",
                f"write {key} = <number>",
            )
        params[key] = float(value)
    return ControllerSpec(name=name, params=params)


def _parse_network(r: _Reader, data: Mapping[str, Any]) -> NetworkSpec:
    tbl = r.table(data, "network")
    r.keys(tbl, "network", _NETWORK_KEYS)
    ms = "milliseconds >= 0"
    return NetworkSpec(
        delay_ms=r.number(tbl, "delay_ms", "network.delay_ms", default=0.0, lo=0.0, what=ms),
        jitter_ms=r.number(tbl, "jitter_ms", "network.jitter_ms", default=0.0, lo=0.0, what=ms),
        loss=r.number(
            tbl, "loss", "network.loss", default=0.0, lo=0.0, hi=1.0, what="a probability in [0, 1]"
        ),
    )


def _parse_agent(r: _Reader, tbl: Mapping[str, Any], prefix: str) -> _Draft:
    r.keys(tbl, prefix, _AGENT_KEYS)
    agent_id: str | None = None
    if "id" in tbl:
        agent_id = r.string(tbl, "id", f"{prefix}.id", default="")
        if not agent_id.strip() or any(c in agent_id for c in "/*$#? \t\n"):
            raise r.error(
                f"{prefix}.id",
                f"bad id {agent_id!r}",
                "use a non-empty id without spaces or any of / * $ # ?",
            )
    start = r.point(tbl, "start", f"{prefix}.start")
    goal = r.point(tbl, "goal", f"{prefix}.goal")
    if start == goal:
        raise r.error(f"{prefix}.goal", f"goal equals start {start}", "move the goal")
    radius, speed, spawn = _body(r, tbl, prefix, "radius")
    fail: float | None = None
    if "fail_at" in tbl:
        fail = r.number(tbl, "fail_at", f"{prefix}.fail_at", what="simulated seconds")
        if fail <= spawn:
            raise r.error(
                f"{prefix}.fail_at",
                f"fail_at {fail:g} s is not after spawn_at {spawn:g} s",
                "make fail_at later than spawn_at",
            )
    return _Draft(agent_id, start, goal, radius, speed, spawn, fail, prefix, explicit=True)


def _body(
    r: _Reader, tbl: Mapping[str, Any], prefix: str, radius_key: str
) -> tuple[float, float, float]:
    """``(radius [m], max_speed [m/s], spawn_at [s])`` of an agent or a group, with defaults."""
    radius = r.number(
        tbl,
        radius_key,
        f"{prefix}.{radius_key}",
        default=DEFAULT_AGENT_RADIUS,
        lo=0.0,
        lo_open=True,
        what="metres > 0",
    )
    speed = r.number(
        tbl,
        "max_speed",
        f"{prefix}.max_speed",
        default=DEFAULT_MAX_SPEED,
        lo=0.0,
        lo_open=True,
        what="m/s > 0",
    )
    spawn = r.number(
        tbl, "spawn_at", f"{prefix}.spawn_at", default=0.0, lo=0.0, what="simulated seconds >= 0"
    )
    return radius, speed, spawn


def _parse_group(r: _Reader, tbl: Mapping[str, Any], prefix: str) -> list[_Draft]:
    if "kind" not in tbl:
        raise r.error(
            f"{prefix}.kind", "is required", f"add kind = one of {', '.join(GROUP_KINDS)}"
        )
    kind = r.string(tbl, "kind", f"{prefix}.kind", default="")
    if kind not in GROUP_KINDS:
        close = difflib.get_close_matches(kind, GROUP_KINDS, n=1, cutoff=0.4)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise r.error(
            f"{prefix}.kind",
            f"unknown group kind {kind!r}",
            f"{hint}use one of {', '.join(GROUP_KINDS)}",
        )
    r.keys(tbl, prefix, _GROUP_KEYS[kind])
    count = r.integer(tbl, "count", f"{prefix}.count", lo=1)
    radius, speed, spawn = _body(r, tbl, prefix, "agent_radius")
    if kind == "circle":
        starts, goals = _circle(r, tbl, prefix, count, radius)
    elif kind == "line":
        starts, goals = _line(r, tbl, prefix, count)
    else:
        starts, goals = _swap(r, tbl, prefix, count, radius)
    n = len(starts)
    return [
        _Draft(
            None,
            (float(starts[k, 0]), float(starts[k, 1])),
            (float(goals[k, 0]), float(goals[k, 1])),
            radius,
            speed,
            spawn,
            None,
            f"{prefix} (agent {k + 1} of {n})",
            explicit=False,
        )
        for k in range(n)
    ]


def circle_positions(
    count: int, center: tuple[float, float], radius: float, phase: float = 0.0
) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals ``(count, 2)`` [m, world frame] of the antipodal circle: agent ``k`` at
    angle ``phase + 2*pi*k/count`` [rad] on the circle, its goal the opposite point."""
    ang = phase + 2.0 * np.pi * np.arange(count) / count
    offs = radius * np.stack([np.cos(ang), np.sin(ang)], axis=1)
    c = np.asarray(center, dtype=np.float64)
    return c + offs, c - offs


def _circle(
    r: _Reader, tbl: Mapping[str, Any], prefix: str, count: int, agent_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    center = r.point(tbl, "center", f"{prefix}.center")
    radius = r.number(
        tbl,
        "radius",
        f"{prefix}.radius",
        lo=0.0,
        lo_open=True,
        what="the circle radius in metres > 0",
    )
    phase = r.number(tbl, "phase", f"{prefix}.phase", default=0.0, what="an angle in radians")
    if count > 1:
        chord = 2.0 * radius * math.sin(math.pi / count)
        if chord < 2.0 * agent_radius:
            need = agent_radius / math.sin(math.pi / count)
            raise r.error(
                f"{prefix}.radius",
                f"{count} agents of radius {agent_radius:g} m overlap on a circle of radius "
                f"{radius:g} m (neighbours {chord:.3g} m apart)",
                f"use radius >= {need:.3g} or fewer agents",
            )
    return circle_positions(count, center, radius, phase)


def _spread(a: tuple[float, float], b: tuple[float, float], count: int) -> np.ndarray:
    s = np.array([0.5]) if count == 1 else np.linspace(0.0, 1.0, count)
    pa, pb = np.asarray(a), np.asarray(b)
    return np.asarray(pa + s[:, None] * (pb - pa), dtype=np.float64)


def _line(
    r: _Reader, tbl: Mapping[str, Any], prefix: str, count: int
) -> tuple[np.ndarray, np.ndarray]:
    sa, sb = r.segment(tbl, "starts", f"{prefix}.starts")
    ga, gb = r.segment(tbl, "goals", f"{prefix}.goals")
    return _spread(sa, sb, count), _spread(ga, gb, count)


def swap_positions(
    a: tuple[float, float], b: tuple[float, float], count: int, spacing: float
) -> tuple[np.ndarray, np.ndarray]:
    """Starts and goals ``(2*count, 2)`` [m, world frame] of a corridor swap between ends ``a``
    and ``b``: the queue behind ``a`` first (front agent first), then the queue behind ``b``.
    The front agent of each queue goes to the deepest slot at the other end."""
    pa, pb = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    u = (pb - pa) / np.linalg.norm(pb - pa)
    k = np.arange(count, dtype=np.float64)[:, None] * spacing
    slots_a = pa - k * u  # k = 0 is the front of the queue at a
    slots_b = pb + k * u
    starts = np.concatenate([slots_a, slots_b])
    goals = np.concatenate([slots_b[::-1], slots_a[::-1]])
    return starts, goals


def _swap(
    r: _Reader, tbl: Mapping[str, Any], prefix: str, count: int, agent_radius: float
) -> tuple[np.ndarray, np.ndarray]:
    a, b = r.segment(tbl, "ends", f"{prefix}.ends")
    if a == b:
        raise r.error(f"{prefix}.ends", "the two ends are the same point", "move one end")
    spacing = r.number(
        tbl,
        "spacing",
        f"{prefix}.spacing",
        default=2.0 * agent_radius + 0.2,
        lo=2.0 * agent_radius,
        what=f"metres >= 2*agent_radius = {2 * agent_radius:g}",
    )
    return swap_positions(a, b, count, spacing)


def _check_overlaps(r: _Reader, agents: list[AgentSpec], drafts: list[_Draft]) -> None:
    """Agents spawning together must not overlap at their starts; goals of agents that are
    meant to arrive must not overlap."""
    if len(agents) < 2:
        return
    starts = np.array([a.start for a in agents])
    goals = np.array([a.goal for a in agents])
    radii = np.array([a.radius for a in agents])
    spawn = np.array([a.spawn_at for a in agents])
    stays = np.array([a.fail_at is None for a in agents])
    reach = radii[:, None] + radii[None, :]
    upper = np.triu(np.ones((len(agents), len(agents)), dtype=bool), k=1)
    for which, pts, mask in (
        ("start", starts, spawn[:, None] == spawn[None, :]),
        ("goal", goals, stays[:, None] & stays[None, :]),
    ):
        dist = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=-1)
        clash = np.argwhere(upper & mask & (dist < reach))
        if len(clash):
            i, j = (int(v) for v in clash[0])
            raise r.error(
                drafts[j].field_of(which),
                f"agent {agents[j].id}'s {which} is {dist[i, j]:.3g} m from agent "
                f"{agents[i].id}'s {which}, closer than their radii {reach[i, j]:.3g} m",
                f"move one of the two {which}s at least {reach[i, j]:.3g} m apart",
            )


def _nearest_free_hint(inflated: OccupancyGrid, p: tuple[float, float], radius: float) -> str:
    free = np.argwhere(~inflated.occupied)  # (K, 2) as (iy, ix)
    if len(free) == 0:
        return f"the map has no free space for an agent of radius {radius:g} m"
    centres = inflated.cell_to_world(free[:, ::-1])
    k = int(np.argmin(np.linalg.norm(centres - np.asarray(p), axis=1)))
    q = centres[k]
    return f"nearest free point for radius {radius:g} m: [{q[0]:.2f}, {q[1]:.2f}]"


def _read_map(map_file: Path, resolution: float | None, source: Path) -> OccupancyGrid:
    from swarm.core.maps import load_map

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


def _check_opt(value: float, option: str, what: str, *, lo: float, hi: float | None = None) -> None:
    x = float(value)
    if not math.isfinite(x) or x < lo or (hi is not None and x > hi):
        raise InputError(f"must be {what}, got {value!r}", field=option, fix=f"pass {what}")
