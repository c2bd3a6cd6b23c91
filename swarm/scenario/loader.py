"""Scenario files (TOML): the one validating loader (``docs/contract.md`` "Scenario file").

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
* ``[map] subdivide = k`` (optional integer; an extension of the contract): every map cell is
  split into ``k x k`` cells of ``resolution / k`` metres, same extent. Exact inflation closes a
  one-cell aisle for any radius > 0, a subdivided one keeps a lane on its centre line. Without
  the key the factor is automatic (:func:`swarm.core.grid.auto_subdivision` for the smallest
  agent radius: 1 unless a cell is wider than half the radius, else fine enough that the
  inflation over-approximates the radius by at most 10 %, at most 10^6 cells); ``subdivide = 1``
  turns it off. Consumers must get the grid from :meth:`Scenario.load_grid`, which applies it.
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
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid
from swarm.scenario.changes import check_map_changes, parse_map_changes
from swarm.scenario.groups import parse_group
from swarm.scenario.movers import check_movers, parse_movers
from swarm.scenario.reader import AgentDraft, TableReader, body, kind_of
from swarm.scenario.spec import (
    CLOCK_MODES,
    AgentSpec,
    ControllerSpec,
    NetworkSpec,
    Scenario,
    WorldSpec,
)

__all__ = ["check_controller", "check_positions", "load_scenario", "parse_scenario"]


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
    r = TableReader(shown if shown is not None else str(source))
    r.keys(data, "", _TOP_KEYS)

    name = r.string(data, "name", "name", default=source.stem)
    if not name.strip():
        raise r.error("name", "must not be empty", "give the scenario a name or drop the key")

    map_file, resolution, subdivide = _parse_map(r, data, source)
    world = _parse_world(r, data)
    controller = _parse_controller(r, data)
    check_controller(controller, shown=r.shown)
    network = _parse_network(r, data)
    map_changes = parse_map_changes(r, data)

    explicit = r.array_of_tables(data, "agents")
    groups = r.array_of_tables(data, "groups")
    drafts: list[AgentDraft] = [
        _parse_agent(r, tbl, f"agents[{i}]") for i, tbl in enumerate(explicit)
    ]
    for g, tbl in enumerate(groups):
        drafts.extend(parse_group(r, tbl, f"groups[{g}]"))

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
    movers = parse_movers(r, data, set(where))
    return Scenario(
        name=name,
        source=source.resolve(),
        map_file=map_file,
        resolution=resolution,
        world=world,
        controller=controller,
        agents=tuple(agents),
        network=network,
        map_changes=map_changes,
        movers=movers,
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
    check_map_changes(scenario.map_changes, grid, shown)
    check_movers(scenario.movers, grid, shown)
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


_TOP_KEYS = ("name", "map", "world", "controller", "agents", "groups", "network", "map_changes",
             "movers")  # fmt: skip
_MAP_KEYS = ("file", "resolution", "subdivide")
_WORLD_KEYS = ("dt", "rate", "time_limit", "mode", "realtime_factor", "tile_size", "near_size",
               "overload_grace")  # fmt: skip
_NETWORK_KEYS = ("delay_ms", "jitter_ms", "loss")
_AGENT_KEYS = ("id", "start", "goal", "radius", "max_speed", "spawn_at", "fail_at")


def _parse_map(
    r: TableReader, data: Mapping[str, Any], source: Path
) -> tuple[Path, float | None, int | None]:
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
    subdivide: int | None = None  # absent: automatic (Scenario.load_grid)
    if "subdivide" in tbl:
        subdivide = r.integer(tbl, "subdivide", "map.subdivide", lo=1)
    if not map_file.is_file():
        raise r.error(
            "map.file",
            f"map file {rel!r} not found (looked for {map_file})",
            "the path is relative to the scenario file's folder",
        )
    return map_file, resolution, subdivide


def _parse_world(r: TableReader, data: Mapping[str, Any]) -> WorldSpec:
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
    if mode not in CLOCK_MODES:
        close = difflib.get_close_matches(mode, CLOCK_MODES, n=1, cutoff=0.3)
        hint = f"did you mean {close[0]!r}? " if close else ""
        raise r.error(
            "world.mode", f"unknown mode {mode!r}", f"{hint}use one of {', '.join(CLOCK_MODES)}"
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
    tile = None
    if "tile_size" in tbl:
        tile = r.number(
            tbl, "tile_size", "world.tile_size", lo=0.0, what="metres >= 0 (0: no tiles)"
        )
    near = None
    if "near_size" in tbl:
        near = r.number(
            tbl, "near_size", "world.near_size", lo=0.0,
            what="metres >= 0 (0: no neighbourhood messages)",
        )  # fmt: skip
    grace = r.number(
        tbl, "overload_grace", "world.overload_grace", default=d.overload_grace, lo=0.0,
        what="seconds >= 0 (0: a starved world declares a gone token lost at once)",
    )  # fmt: skip
    return WorldSpec(dt=dt, rate=rate, time_limit=limit, mode=mode, realtime_factor=factor,
                     tile_size=tile, near_size=near, overload_grace=grace)  # fmt: skip


def _parse_controller(r: TableReader, data: Mapping[str, Any]) -> ControllerSpec:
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
                f"controller parameters must be numbers or booleans, got {kind_of(value)}",
                f"write {key} = <number>",
            )
        params[key] = float(value)
    return ControllerSpec(name=name, params=params)


def check_controller(spec: ControllerSpec, *, shown: str | None = None) -> None:
    """Refuse an unknown controller name or a parameter it does not have (or a bad value), here
    rather than in every agent process: :class:`InputError` naming ``shown`` (the file) and
    ``controller.<key>``."""
    from swarm.control.registry import params_from_mapping

    try:
        params_from_mapping(spec.name, spec.params, source=shown)
    except InputError as exc:
        if exc.field == "controller":  # the name itself
            raise InputError(str(exc.message), file=shown, field="controller.name",
                             fix=exc.fix) from None  # fmt: skip
        raise


def _parse_network(r: TableReader, data: Mapping[str, Any]) -> NetworkSpec:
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


def _parse_agent(r: TableReader, tbl: Mapping[str, Any], prefix: str) -> AgentDraft:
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
    radius, speed, spawn = body(r, tbl, prefix, "radius")
    fail: float | None = None
    if "fail_at" in tbl:
        fail = r.number(tbl, "fail_at", f"{prefix}.fail_at", what="simulated seconds")
        if fail <= spawn:
            raise r.error(
                f"{prefix}.fail_at",
                f"fail_at {fail:g} s is not after spawn_at {spawn:g} s",
                "make fail_at later than spawn_at",
            )
    return AgentDraft(agent_id, start, goal, radius, speed, spawn, fail, prefix, explicit=True)


def _check_overlaps(r: TableReader, agents: list[AgentSpec], drafts: list[AgentDraft]) -> None:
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
