"""``[[map_changes]]``: edits of the static map at scheduled simulated times.

.. code-block:: toml

    [[map_changes]]
    at = 3.0                              # simulated seconds
    add = [[9.7, 2.0, 10.3, 4.0]]         # rectangles [x0, y0, x1, y1] [m] that become obstacles
    remove = [[4.0, 4.0, 5.0, 6.0]]       # rectangles that become free

The world applies a change at the first tick at or after ``at``, once no body overlaps an
added rectangle (a change never pushes a body through a new wall: it waits until the bodies
have left, and says so in a ``map_changed`` event).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

from swarm.core.edits import MapEdit, Rect, check_edit
from swarm.core.errors import InputError
from swarm.core.grid import OccupancyGrid
from swarm.scenario.reader import TableReader, kind_of
from swarm.scenario.spec import MapChangeSpec

__all__ = ["check_map_changes", "parse_map_changes"]

_KEYS = ("at", "add", "remove")


def _rects(r: TableReader, tbl: Mapping[str, Any], key: str, fld: str) -> tuple[Rect, ...]:
    value = tbl.get(key, [])
    fix = f"write {key} = [[x0, y0, x1, y1], ...] in metres, x0 < x1 and y0 < y1"
    if not isinstance(value, list):
        raise r.error(fld, f"must be a list of rectangles, got {kind_of(value)}", fix)
    out: list[Rect] = []
    for i, rect in enumerate(value):
        f = f"{fld}[{i}]"
        if (
            not isinstance(rect, list)
            or len(rect) != 4
            or any(isinstance(v, bool) or not isinstance(v, int | float) for v in rect)
            or not all(math.isfinite(float(v)) for v in rect)
        ):
            raise r.error(f, f"must be four numbers [x0, y0, x1, y1], got {rect!r}", fix)
        x0, y0, x1, y1 = (float(v) for v in rect)
        if not (x0 < x1 and y0 < y1):
            raise r.error(f, f"rectangle {rect!r} is empty", fix)
        out.append((x0, y0, x1, y1))
    return tuple(out)


def parse_map_changes(r: TableReader, data: Mapping[str, Any]) -> tuple[MapChangeSpec, ...]:
    """The ``[[map_changes]]`` tables, sorted by ``at`` (stable)."""
    out = []
    for i, tbl in enumerate(r.array_of_tables(data, "map_changes")):
        prefix = f"map_changes[{i}]"
        r.keys(tbl, prefix, _KEYS)
        at = r.number(tbl, "at", f"{prefix}.at", lo=0.0, what="simulated seconds >= 0")
        add = _rects(r, tbl, "add", f"{prefix}.add")
        remove = _rects(r, tbl, "remove", f"{prefix}.remove")
        if not add and not remove:
            raise r.error(prefix, "changes nothing", "give add = [...] or remove = [...]")
        out.append(MapChangeSpec(at, MapEdit(add, remove), prefix))
    return tuple(sorted(out, key=lambda c: c.at))


def check_map_changes(changes: tuple[MapChangeSpec, ...], grid: OccupancyGrid, shown: str) -> None:
    """Refuse a change whose rectangles leave the map: :class:`InputError` naming the field."""
    for c in changes:
        why = check_edit(grid, c.edit)
        if why is not None:
            raise InputError(
                why, file=shown, field=c.origin, fix="keep every rectangle inside the map"
            )
