"""Map edits: rectangles of the static map that become obstacles or free space.

One edit is a :class:`MapEdit`: ``remove`` rectangles are cleared first, then ``add``
rectangles are blocked (a rectangle in both ends blocked). A rectangle ``(x0, y0, x1, y1)``
[m, world frame] covers every cell whose square overlaps it with positive area, so the world
and every agent turn the same edit into the same cells (:func:`edit_cells`), whatever host they
run on: the wire carries the rectangles, never the grid.

:func:`check_edit` says why an edit cannot be applied to a grid (one line, naming the
rectangle), :func:`apply_edit` returns the edited grid.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from swarm.core.grid import OccupancyGrid

__all__ = ["MapEdit", "Rect", "apply_edit", "check_edit", "edit_cells", "parse_rect"]

Rect = tuple[float, float, float, float]
"""``(x0, y0, x1, y1)`` [m, world frame], ``x0 < x1``, ``y0 < y1``."""

_EPS = 1e-9


@dataclass(frozen=True)
class MapEdit:
    """Rectangles that become obstacles (``add``) or free space (``remove``)."""

    add: tuple[Rect, ...] = ()
    remove: tuple[Rect, ...] = ()

    @classmethod
    def of(
        cls, add: Iterable[Sequence[float]] = (), remove: Iterable[Sequence[float]] = ()
    ) -> MapEdit:
        """An edit from any sequences of four numbers (no check: see :func:`check_edit`)."""
        return cls(tuple(_rect(r) for r in add), tuple(_rect(r) for r in remove))

    @property
    def rects(self) -> tuple[Rect, ...]:
        """Every rectangle of the edit, added ones first."""
        return self.add + self.remove

    def __bool__(self) -> bool:
        return bool(self.add or self.remove)

    def describe(self) -> str:
        """One short line: ``add 1 (9.7,2,10.3,4), remove 0``."""

        def fmt(r: Rect) -> str:
            return "(" + ",".join(f"{v:g}" for v in r) + ")"

        parts = []
        if self.add:
            parts.append("add " + " ".join(fmt(r) for r in self.add))
        if self.remove:
            parts.append("remove " + " ".join(fmt(r) for r in self.remove))
        return "; ".join(parts) or "nothing"


def _rect(r: Sequence[float]) -> Rect:
    if len(r) != 4:
        raise ValueError(f"a rectangle is four numbers x0, y0, x1, y1, got {len(r)}")
    return (float(r[0]), float(r[1]), float(r[2]), float(r[3]))


def parse_rect(text: str) -> Rect:
    """``"X0,Y0,X1,Y1"`` -> a rectangle; ``ValueError`` with the fix otherwise."""
    parts = [p.strip() for p in text.split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise ValueError(f"{text!r} is not four numbers X0,Y0,X1,Y1 (metres)") from None
    if len(values) != 4:
        raise ValueError(f"{text!r} has {len(values)} numbers; write X0,Y0,X1,Y1 (metres)")
    return _rect(values)


def _check_rect(grid: OccupancyGrid, r: Rect) -> str | None:
    if not all(math.isfinite(v) for v in r):
        return f"rectangle {r} has a NaN or infinite coordinate"
    x0, y0, x1, y1 = r
    if not (x0 < x1 and y0 < y1):
        return f"rectangle {r} is empty: write x0 < x1 and y0 < y1"
    xmin, xmax, ymin, ymax = grid.extent
    if x0 < xmin - _EPS or y0 < ymin - _EPS or x1 > xmax + _EPS or y1 > ymax + _EPS:
        return (
            f"rectangle {r} is outside the map, which spans x {xmin:g}..{xmax:g} and "
            f"y {ymin:g}..{ymax:g} m"
        )
    return None


def check_edit(grid: OccupancyGrid, edit: MapEdit) -> str | None:
    """Why ``edit`` cannot be applied to ``grid`` (one line), or ``None``."""
    if not edit:
        return "the edit adds and removes nothing"
    for r in edit.rects:
        why = _check_rect(grid, r)
        if why is not None:
            return why
    return None


def edit_cells(grid: OccupancyGrid, r: Rect) -> tuple[int, int, int, int]:
    """The cells ``ix0 <= ix < ix1``, ``iy0 <= iy < iy1`` of ``grid`` whose squares overlap the
    rectangle ``r`` with positive area (clipped to the map)."""
    res = grid.resolution
    ox, oy = grid.origin
    x0, y0, x1, y1 = r
    ix0 = max(0, math.floor((x0 - ox) / res + _EPS))
    iy0 = max(0, math.floor((y0 - oy) / res + _EPS))
    ix1 = min(grid.width, math.ceil((x1 - ox) / res - _EPS))
    iy1 = min(grid.height, math.ceil((y1 - oy) / res - _EPS))
    return ix0, iy0, max(ix0, ix1), max(iy0, iy1)


def apply_edit(grid: OccupancyGrid, edit: MapEdit) -> OccupancyGrid:
    """``grid`` with ``edit`` applied (removals first, then additions). Raises ``ValueError``
    with the reason of :func:`check_edit` when the edit is not valid for ``grid``."""
    why = check_edit(grid, edit)
    if why is not None:
        raise ValueError(why)
    occ: NDArray[np.bool_] = np.array(grid.occupied, dtype=bool)
    for value, rects in ((False, edit.remove), (True, edit.add)):
        for r in rects:
            ix0, iy0, ix1, iy1 = edit_cells(grid, r)
            occ[iy0:iy1, ix0:ix1] = value
    return OccupancyGrid(occ, grid.resolution, grid.origin, grid.source)
