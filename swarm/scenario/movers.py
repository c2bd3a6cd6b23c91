"""``[[movers]]``: people and other non-cooperative bodies that follow a scripted path.

.. code-block:: toml

    [[movers]]
    id = "walker"
    radius = 0.3
    speed = 1.0                  # [m/s]
    path = [[7.0, 1.5], [7.0, 12.5]]
    loop = true                  # back and forth along the path forever (false: stop at its end)
    spawn_at = 0.0               # [s, simulated]

The world drives them (:mod:`world.movers`); they avoid no one. Agents see them in the state
like any body, flagged non-cooperative; contacts with them count as ``agent_mover``.
"""

from __future__ import annotations

import itertools
from collections.abc import Mapping
from typing import Any

from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid
from swarm.scenario.reader import TableReader
from swarm.scenario.spec import MoverSpec

__all__ = ["check_movers", "parse_movers"]

_KEYS = ("id", "radius", "speed", "path", "loop", "spawn_at")


def parse_movers(
    r: TableReader, data: Mapping[str, Any], agent_ids: set[str]
) -> tuple[MoverSpec, ...]:
    """The ``[[movers]]`` tables (ids unique among agents and movers)."""
    out: list[MoverSpec] = []
    seen = set(agent_ids)
    for i, tbl in enumerate(r.array_of_tables(data, "movers")):
        prefix = f"movers[{i}]"
        r.keys(tbl, prefix, _KEYS)
        mover_id = r.string(tbl, "id", f"{prefix}.id", default=f"m{i + 1}")
        if not mover_id.strip() or any(c in mover_id for c in "/*$#? \t\n"):
            raise r.error(
                f"{prefix}.id", f"bad id {mover_id!r}", "use an id without spaces or / * $ # ?"
            )
        if mover_id in seen:
            raise r.error(
                f"{prefix}.id", f"id {mover_id!r} is already used", "give every body its own id"
            )
        seen.add(mover_id)
        radius = r.number(
            tbl, "radius", f"{prefix}.radius", default=0.3, lo=0.0, lo_open=True, what="metres > 0"
        )
        speed = r.number(
            tbl, "speed", f"{prefix}.speed", default=1.0, lo=0.0, lo_open=True, what="m/s > 0"
        )
        spawn = r.number(
            tbl,
            "spawn_at",
            f"{prefix}.spawn_at",
            default=0.0,
            lo=0.0,
            what="simulated seconds >= 0",
        )
        raw = tbl.get("path")
        if not isinstance(raw, list) or len(raw) < 2:
            raise r.error(
                f"{prefix}.path",
                "must be a list of at least two points [x, y]",
                "write path = [[x0, y0], [x1, y1], ...] in metres",
            )
        pts = tuple(r.point({"p": p}, "p", f"{prefix}.path[{k}]") for k, p in enumerate(raw))
        if any(a == b for a, b in itertools.pairwise(pts)):
            raise r.error(
                f"{prefix}.path", "two consecutive points are equal", "drop the repeated point"
            )
        loop = tbl.get("loop", False)
        if not isinstance(loop, bool):
            raise r.error(
                f"{prefix}.loop", f"must be true or false, got {loop!r}", "write loop = true"
            )
        out.append(MoverSpec(mover_id, pts, radius, speed, loop, spawn, prefix))
    return tuple(out)


def check_movers(movers: tuple[MoverSpec, ...], grid: OccupancyGrid, shown: str) -> None:
    """Every point of a mover's path lies in the map and is free for its radius."""
    for mv in movers:
        free = grid.inflate(mv.radius)
        for k, p in enumerate(mv.path):
            if not (bool(grid.contains(p)) and bool(free.is_free(p))):
                raise InputError(
                    f"point ({p[0]:g}, {p[1]:g}) is outside the map or closer than the radius "
                    f"{mv.radius:g} m to an obstacle",
                    file=shown, field=f"{mv.origin}.path[{k}]",
                    fix="move the point into free space",
                )  # fmt: skip
