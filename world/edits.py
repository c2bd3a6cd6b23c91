"""The world's side of a changing map: scheduled ``[[map_changes]]`` and live edits
(``swarm edit``), applied to the physics and announced as versioned diffs.

Rules:

* The map version starts at 0 and grows by one per applied change; the map queryable always
  answers the current version (a late joiner gets it), and every change is published once on
  ``swarm/<w>/map/changes`` as a :class:`~swarm.wire.mapedit.MapChange` diff.
* A change never pushes a body through a new wall. A scheduled change whose added cells
  overlap a body (its disc closer than :data:`BODY_MARGIN` to them) waits until the bodies have
  left and is then applied (the world logs that it waits, once); a live edit in that case is
  refused with the reason (the operator can try again).
* A bad edit (outside the map, empty rectangle, a replacement map of another geometry) is
  refused with one line that says why.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from swarm.core.edits import MapEdit, apply_edit, check_edit, edit_cells
from swarm.core.grid import OccupancyGrid
from swarm.scenario.spec import MapChangeSpec
from swarm.transport.base import IncomingQuery
from swarm.wire import messages as m
from swarm.wire.mapedit import MapChange
from world.physics import World

__all__ = ["BODY_MARGIN", "MapEditor"]

BODY_MARGIN = 0.05
"""[m] a new obstacle cell must stay this far from every body's surface."""


@dataclass
class MapEditor:
    """Applies map edits to ``world`` and keeps the version, the schedule and a log."""

    world: World
    schedule: list[MapChangeSpec] = field(default_factory=list)
    version: int = 0
    log: list[dict[str, Any]] = field(default_factory=list)
    _waiting: set[str] = field(default_factory=set)

    def __post_init__(self) -> None:
        self.schedule = sorted(self.schedule, key=lambda c: c.at)

    def in_the_way(self, edit: MapEdit) -> str | None:
        """The first body an added rectangle would overlap, as a reason, or ``None``."""
        st = self.world.state()
        grid = self.world.grid
        if not len(st.ids) or not edit.add:
            return None
        res, (ox, oy) = grid.resolution, grid.origin
        for r in edit.add:
            ix0, iy0, ix1, iy1 = edit_cells(grid, r)
            if ix1 <= ix0 or iy1 <= iy0:
                continue
            box = (ox + ix0 * res, oy + iy0 * res, ox + ix1 * res, oy + iy1 * res)
            p = st.positions
            dx = np.maximum(np.maximum(box[0] - p[:, 0], p[:, 0] - box[2]), 0.0)
            dy = np.maximum(np.maximum(box[1] - p[:, 1], p[:, 1] - box[3]), 0.0)
            hit = np.flatnonzero(np.hypot(dx, dy) < st.radii + BODY_MARGIN)
            if len(hit):
                k = int(hit[0])
                return (
                    f"body {st.ids[k]} at ({p[k, 0]:.2f}, {p[k, 1]:.2f}) is in the way of "
                    f"rectangle {tuple(round(v, 3) for v in r)}"
                )
        return None

    def due(self, time: float) -> list[MapChange]:
        """Apply every scheduled change due at simulated ``time`` [s] whose cells are clear of
        bodies (the others wait); the diffs to publish."""
        out: list[MapChange] = []
        keep: list[MapChangeSpec] = []
        for spec in self.schedule:
            if spec.at > time + 1e-9:
                keep.append(spec)
                continue
            why = self.in_the_way(spec.edit)
            if why is not None:
                if spec.origin not in self._waiting:
                    self._waiting.add(spec.origin)
                    print(f"world: {spec.origin or 'a map change'} waits: {why}", file=sys.stderr)
                keep.append(spec)
                continue
            out.append(self._apply(spec.edit, time, spec.origin or "schedule", spec.at))
        self.schedule = keep
        return out

    def serve(
        self, queries: Iterable[IncomingQuery], time: float, drops: m.DropCounter
    ) -> list[MapChange]:
        """Answer edit queries (an :class:`~swarm.wire.mapedit.EditRequest`, or a
        :class:`~swarm.wire.messages.MapData` that replaces the map): each is applied at once
        or refused with the reason; the diffs to publish."""
        out: list[MapChange] = []
        for q in queries:
            try:
                msg = m.decode(q.payload)
            except m.MessageError as exc:
                drops.drop(exc, q.key)
                q.reply(m.encode(m.EditReply(False, self.version, f"bad edit: {exc}")))
                continue
            got: MapChange | str
            if isinstance(msg, m.EditRequest):
                got = self.live(msg.edit, time, msg.origin)
            elif isinstance(msg, m.MapData):
                got = self.replace(msg.to_grid(), time, msg.source)
            else:
                got = f"expected an edit or a map, got {msg.TAG}"
            if isinstance(got, str):
                print(f"world: edit refused: {got}", file=sys.stderr)
                q.reply(m.encode(m.EditReply(False, self.version, got)))
                continue
            out.append(got)
            q.reply(m.encode(m.EditReply(True, got.version)))
        return out

    def live(self, edit: MapEdit, time: float, origin: str) -> MapChange | str:
        """Apply a live edit now, or the reason it is refused."""
        why = check_edit(self.world.grid, edit) or self.in_the_way(edit)
        if why is not None:
            return why
        return self._apply(edit, time, origin or "edit", time)

    def replace(self, grid: OccupancyGrid, time: float, origin: str) -> MapChange | str:
        """Replace the whole map (same geometry), or the reason it is refused."""
        old = self.world.grid
        if (grid.width, grid.height) != (old.width, old.height) or not math.isclose(
            grid.resolution, old.resolution
        ):
            return (
                f"the new map is {grid.width} x {grid.height} cells of {grid.resolution:g} m; "
                f"the world's is {old.width} x {old.height} of {old.resolution:g} m"
            )
        grid = OccupancyGrid(grid.occupied, old.resolution, old.origin, grid.source)
        added = grid.occupied & ~old.occupied
        if added.any():
            iy, ix = np.nonzero(added)
            res, (ox, oy) = old.resolution, old.origin
            rects = tuple(
                (ox + i * res, oy + j * res, ox + (i + 1) * res, oy + (j + 1) * res)
                for i, j in zip(ix.tolist(), iy.tolist(), strict=True)
            )
            why = self.in_the_way(MapEdit(rects, ()))
            if why is not None:
                return why
        self.world.replace_grid(grid)
        self.version += 1
        self.log.append({"version": self.version, "time": time, "origin": origin, "full": True})
        return MapChange(self.version, time, np.zeros((0, 4)), np.zeros((0, 4)), full=True)

    def _apply(self, edit: MapEdit, time: float, origin: str, at: float) -> MapChange:
        self.world.replace_grid(apply_edit(self.world.grid, edit))
        self.version += 1
        self.log.append(
            {
                "version": self.version,
                "time": time,
                "scheduled": at,
                "origin": origin,
                "add": [list(r) for r in edit.add],
                "remove": [list(r) for r in edit.remove],
            }
        )
        add = np.array(edit.add, dtype=np.float64).reshape(-1, 4)
        remove = np.array(edit.remove, dtype=np.float64).reshape(-1, 4)
        return MapChange(self.version, time, add, remove)
