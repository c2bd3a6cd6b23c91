"""Regenerate the synthetic bundled maps (not part of the installed package).

    python maps/make_maps.py            # rewrites maps/*.png next to this file
    python maps/make_maps.py --check    # exits 1 if a bundled PNG differs from what it would write

Deterministic: no randomness, only numpy and Pillow. Every map is drawn in cells of 0.1 m (the
intended resolution, see maps/SOURCE.md) in the world frame (row 0 = bottom, y up) and written as
an 8-bit grayscale PNG, white (255) free and black (0) blocked, top image row = largest y.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from numpy.typing import NDArray
from PIL import Image

RESOLUTION = 0.1
"""Intended resolution of every synthetic map [m/cell]."""
WALL = 0.2
"""Thickness of the outer wall [m]."""

Grid = NDArray[np.bool_]


def _cells(metres: float) -> int:
    """Metres -> whole cells; every coordinate below is a multiple of the resolution."""
    n = round(metres / RESOLUTION)
    if abs(n * RESOLUTION - metres) > 1e-9:
        raise ValueError(f"{metres} m is not a multiple of {RESOLUTION} m")
    return n


def _room(width: float, height: float) -> Grid:
    """A free rectangle ``width x height`` [m] with a blocked outer wall of thickness WALL."""
    occ = np.zeros((_cells(height), _cells(width)), dtype=bool)
    w = _cells(WALL)
    occ[:w, :] = occ[-w:, :] = True
    occ[:, :w] = occ[:, -w:] = True
    return occ


def _fill(occ: Grid, x0: float, y0: float, x1: float, y1: float, value: bool = True) -> None:
    """Set the cells of the world rectangle ``[x0, x1] x [y0, y1]`` [m] to ``value``."""
    occ[_cells(y0) : _cells(y1), _cells(x0) : _cells(x1)] = value


def paper_fig2() -> Grid:
    """20 m x 20 m indoor area: four L-shaped blocks leave a ring corridor (1.8 m), four arms
    (4 m wide) and a central open square [6, 14] x [6, 14] m where three crossing paths meet."""
    occ = _room(20.0, 20.0)
    for x0, x1, xi0, xi1 in ((2.0, 8.0, 2.0, 6.0), (12.0, 18.0, 14.0, 18.0)):
        for (y0, y1), (yi0, yi1) in (((2.0, 6.0), (6.0, 8.0)), ((14.0, 18.0), (12.0, 14.0))):
            _fill(occ, x0, y0, x1, y1)  # the long leg of the L, along the outer wall
            _fill(occ, xi0, yi0, xi1, yi1)  # the short leg, towards the arm
    return occ


def open_field() -> Grid:
    """24 m x 24 m, outer wall only."""
    return _room(24.0, 24.0)


def corridor() -> Grid:
    """One corridor, free space [0.2, 20.2] x [0.2, 2.2] m (20 m long, 2 m wide), closed ends."""
    return _room(20.4, 2.4)


def doorway() -> Grid:
    """Two 8 m x 8 m rooms (free [0.2, 8.2] and [8.4, 16.4] in x, [0.2, 8.2] in y) split by a
    0.2 m wall at x in [8.2, 8.4] with a 0.9 m door at y in [3.8, 4.7]."""
    occ = _room(16.6, 8.4)
    _fill(occ, 8.2, 0.0, 8.4, 8.4)
    _fill(occ, 8.2, 3.8, 8.4, 4.7, value=False)
    return occ


def two_doors() -> Grid:
    """Two 8 m x 10 m rooms (free [0.2, 8.2] and [8.4, 16.4] in x, [0.2, 10.2] in y) split by a
    0.2 m wall at x in [8.2, 8.4] with two 1.2 m doors: A at y in [2.0, 3.2], B at y in
    [7.4, 8.6] (a scenario closes one of them at runtime)."""
    occ = _room(16.6, 10.4)
    _fill(occ, 8.2, 0.0, 8.4, 10.4)
    _fill(occ, 8.2, 2.0, 8.4, 3.2, value=False)
    _fill(occ, 8.2, 7.4, 8.4, 8.6, value=False)
    return occ


def crossing() -> Grid:
    """20 m x 20 m, everything blocked but two 2 m corridors crossing at (10, 10):
    free x in [0.2, 19.8], y in [9, 11] and x in [9, 11], y in [0.2, 19.8]."""
    occ = np.ones((_cells(20.0), _cells(20.0)), dtype=bool)
    _fill(occ, 0.2, 9.0, 19.8, 11.0, value=False)
    _fill(occ, 9.0, 0.2, 11.0, 19.8, value=False)
    return occ


def hall() -> Grid:
    """60 m x 40 m, outer wall only, drawn at 0.2 m per cell (300 x 200 px; the one synthetic
    map meant for ``resolution = 0.2``: a hundred agents each keep the map, its inflation and its
    clearance field, which at 0.1 m would cost each 4 times the memory for nothing)."""
    return _room(60.0, 40.0)[::2, ::2].copy()


MAPS: dict[str, Callable[[], Grid]] = {
    "paper_fig2.png": paper_fig2,
    "open.png": open_field,
    "corridor.png": corridor,
    "doorway.png": doorway,
    "crossing.png": crossing,
    "two_doors.png": two_doors,
    "hall.png": hall,
}


def to_image(occ: Grid) -> Image.Image:
    """World-frame grid -> grayscale image (top row first, white free, black blocked)."""
    return Image.fromarray(np.where(np.flipud(occ), 0, 255).astype(np.uint8), mode="L")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parent)
    parser.add_argument("--check", action="store_true", help="compare instead of writing")
    args = parser.parse_args(argv)
    stale = []
    for name, build in MAPS.items():
        target = args.out / name
        image = to_image(build())
        if args.check:
            on_disk = np.asarray(Image.open(target).convert("L")) if target.exists() else None
            if on_disk is None or not np.array_equal(on_disk, np.asarray(image)):
                stale.append(name)
        else:
            image.save(target, format="PNG", optimize=True)
            print(f"wrote {target} ({image.width}x{image.height} px)")
    if stale:
        print("differs from the generator: " + ", ".join(stale), file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
