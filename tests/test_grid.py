"""OccupancyGrid: conversions, containment, free space, exact inflation, clearance."""

from __future__ import annotations

import math
from typing import Any

import numpy as np
import pytest
from numpy.typing import NDArray

from swarm.core.grid import MapError, OccupancyGrid


def _grid(
    rows: list[str], resolution: float = 1.0, origin: tuple[float, float] = (0.0, 0.0)
) -> OccupancyGrid:
    """Grid from rows written top row first ('#' blocked, '.' free)."""
    occ = np.array([[c == "#" for c in row] for row in rows[::-1]], dtype=bool)
    return OccupancyGrid(occ, resolution=resolution, origin=origin, source="test")


# ------------------------------------------------------------------------------ conversions
def test_world_cell_round_trip() -> None:
    rng = np.random.default_rng(1)
    g = OccupancyGrid(np.zeros((7, 11), dtype=bool), resolution=0.25, origin=(-1.5, 2.0))
    ij = np.stack([rng.integers(0, 11, 200), rng.integers(0, 7, 200)], axis=1)
    centres = g.cell_to_world(ij)
    assert np.array_equal(g.world_to_cell(centres), ij)
    # any point of a cell's interior maps back to that cell
    jitter = rng.uniform(-0.49, 0.49, size=centres.shape) * g.resolution
    assert np.array_equal(g.world_to_cell(centres + jitter), ij)
    pts = rng.uniform([-1.5, 2.0], [-1.5 + 11 * 0.25, 2.0 + 7 * 0.25], size=(200, 2))
    back = g.cell_to_world(g.world_to_cell(pts))
    assert np.all(np.abs(back - pts) <= 0.5 * g.resolution + 1e-12)


def test_corner_and_lattice_are_inverse() -> None:
    g = OccupancyGrid(np.zeros((3, 4), dtype=bool), resolution=0.5, origin=(1.0, -2.0))
    ij = np.array([[0, 0], [4, 3], [2, 1]])
    assert np.allclose(g.corner_to_world(ij), [[1.0, -2.0], [3.0, -0.5], [2.0, -1.5]])
    assert np.allclose(g.world_to_lattice(g.corner_to_world(ij)), ij)


def test_world_to_cell_edge_goes_up_right() -> None:
    g = OccupancyGrid(np.zeros((3, 3), dtype=bool))
    assert g.world_to_cell([1.0, 2.0]).tolist() == [1, 2]
    assert g.world_to_cell([0.999, 1.999]).tolist() == [0, 1]


def test_extent_and_shape() -> None:
    g = OccupancyGrid(np.zeros((3, 5), dtype=bool), resolution=0.1, origin=(1.0, 2.0))
    assert (g.width, g.height) == (5, 3)
    assert g.extent == pytest.approx((1.0, 1.5, 2.0, 2.3))


# --------------------------------------------------------------------- contains / is_free
def test_contains_boundary_included() -> None:
    g = OccupancyGrid(np.zeros((2, 3), dtype=bool), resolution=0.5, origin=(1.0, 1.0))
    inside = [[1.0, 1.0], [2.5, 2.0], [1.7, 1.3]]
    outside = [[0.999, 1.5], [2.501, 1.5], [1.5, 2.001], [1.5, 0.999]]
    assert g.contains(inside).tolist() == [True, True, True]
    assert g.contains(outside).tolist() == [False, False, False, False]


def test_is_free_edges_corners_inside_outside() -> None:
    g = _grid(
        [
            "..#",
            ".#.",
            "...",
        ]
    )
    # blocked cells: (1, 1) and (2, 2) in (ix, iy)
    cases = {
        (0.5, 0.5): True,  # inside a free cell
        (1.5, 1.5): False,  # inside a blocked cell
        (1.0, 1.5): True,  # on the edge between free (0,1) and blocked (1,1)
        (1.5, 2.0): True,  # on the edge between blocked (1,1) and free (1,2)
        (2.0, 2.0): True,  # corner where the two diagonal blocked cells meet, two free
        (2.5, 3.0): False,  # top boundary of the blocked cell (2,2): outside above
        (2.5, 2.5): False,  # inside blocked (2,2)
        (0.0, 0.0): True,  # map corner of a free cell
        (3.0, 0.5): True,  # right boundary of free cell (2,0)
        (-0.001, 0.5): False,  # outside
        (1.5, 3.2): False,  # outside
    }
    pts = np.array(list(cases))
    assert g.is_free(pts).tolist() == list(cases.values())
    assert g.is_free(pts.reshape(1, -1, 2)).shape == (1, len(cases))
    assert g.is_free([0.5, 0.5]).shape == ()


def test_is_free_corner_of_four_blocked_is_not_free() -> None:
    g = _grid(["##.", "##.", "..."])
    assert not bool(g.is_free([1.0, 2.0]))
    assert bool(g.is_free([2.0, 2.0]))  # touches free (2, 1) and (2, 2)


# ------------------------------------------------------------------------------- inflation
def _square_distance_to_blocked(occ: NDArray[np.bool_], res: float) -> NDArray[np.float64]:
    """Brute force: for every cell, the smallest distance between its closed square and the
    closed square of a blocked cell or the outside of the map [m]."""
    h, w = occ.shape
    iy, ix = np.mgrid[0:h, 0:w]
    # the outside of the map begins at the map edge: ix cells left of cell ix, and so on
    best = np.minimum.reduce([ix, iy, w - 1 - ix, h - 1 - iy]).astype(np.float64)
    by, bx = np.nonzero(occ)
    for y, x in zip(by, bx, strict=True):
        dx = np.maximum(np.abs(ix - x) - 1, 0)
        dy = np.maximum(np.abs(iy - y) - 1, 0)
        d = np.hypot(dx, dy)
        d[y, x] = 0.0
        best = np.minimum(best, d)
    out: NDArray[np.float64] = best * res
    return out


@pytest.mark.parametrize("seed", range(12))
def test_inflate_is_exact_against_brute_force(seed: int) -> None:
    rng = np.random.default_rng(seed)
    h, w = rng.integers(3, 14, size=2)
    occ = rng.random((h, w)) < rng.uniform(0.02, 0.25)
    res = float(rng.choice([0.1, 0.25, 1.0]))
    g = OccupancyGrid(occ, resolution=res)
    dist = _square_distance_to_blocked(occ, res)
    radii = [res * k for k in (0.5, 1.0, 1.5, math.sqrt(2), 2.0, 2.3, 3.0)]
    for r in radii:
        inflated = g.inflate(r).occupied
        assert np.all(inflated[occ]), "an obstacle cell became free"
        free = ~inflated
        assert np.all(dist[free] >= r - 1e-9), f"free cell closer than r={r}"
        # every cell whose square comes closer than r (by a clear margin) is blocked
        assert np.all(inflated[dist < r - 1e-9]), f"cell closer than r={r} left free"
        # and (up to float ties at exactly r) nothing else is blocked
        assert np.all(dist[inflated & ~occ] < r + 1e-9)


def test_inflate_clearance_of_free_closure_on_dense_samples() -> None:
    """Every sampled point in a free cell of the inflated grid is >= r from every obstacle."""
    g = _grid(
        [
            "..........",
            "...##.....",
            "...##...#.",
            "..........",
            "#.........",
        ],
        resolution=0.5,
    )
    r = 0.6
    inf = g.inflate(r)
    by, bx = np.nonzero(g.occupied)
    lo = np.stack([bx, by], axis=1) * 0.5
    hi = lo + 0.5
    fy, fx = np.nonzero(~inf.occupied)
    u = np.linspace(0.0, 1.0, 6)
    offs = np.stack(np.meshgrid(u, u), axis=-1).reshape(-1, 2) * 0.5
    pts = (np.stack([fx, fy], axis=1)[:, None, :] * 0.5 + offs[None]).reshape(-1, 2)
    # distance from each point to each obstacle box
    d = np.maximum(np.maximum(lo[None] - pts[:, None], pts[:, None] - hi[None]), 0.0)
    to_obstacles = np.hypot(d[..., 0], d[..., 1]).min(axis=1)
    xmax, ymax = g.width * 0.5, g.height * 0.5
    to_border = np.minimum.reduce([pts[:, 0], pts[:, 1], xmax - pts[:, 0], ymax - pts[:, 1]])
    assert np.all(np.minimum(to_obstacles, to_border) >= r - 1e-12)


def test_inflate_zero_negative_nonfinite_and_cache() -> None:
    g = _grid(["...", ".#.", "..."])
    assert g.inflate(0.0) is g
    assert g.inflate(-1.0) is g
    with pytest.raises(ValueError, match="finite"):
        g.inflate(float("nan"))
    assert g.inflate(0.3) is g.inflate(0.3)
    assert g.inflate(0.3).resolution == g.resolution
    assert g.inflate(0.3).origin == g.origin


def test_inflate_border_counts_as_blocked() -> None:
    g = OccupancyGrid(np.zeros((5, 5), dtype=bool), resolution=1.0)
    inf = g.inflate(1.0).occupied
    expected = np.ones((5, 5), dtype=bool)
    expected[1:4, 1:4] = False
    assert np.array_equal(inf, expected)
    assert g.inflate(1.01).occupied.sum() == 24  # only the centre cell (2 m from outside) stays
    assert not g.inflate(2.0).occupied[2, 2]
    assert g.inflate(2.01).occupied.all()


# ------------------------------------------------------------------------------- clearance
def test_clearance_matches_brute_force() -> None:
    rng = np.random.default_rng(7)
    occ = rng.random((9, 12)) < 0.15
    g = OccupancyGrid(occ, resolution=0.2)
    h, w = occ.shape
    padded = np.pad(occ, 1, constant_values=True)
    by, bx = np.nonzero(padded)
    iy, ix = np.mgrid[0:h, 0:w]
    d = np.hypot(ix[..., None] + 1 - bx, iy[..., None] + 1 - by).min(axis=-1) * 0.2
    assert np.allclose(g.clearance, d)
    assert np.all(g.clearance[occ] == 0.0)
    assert not g.clearance.flags.writeable


def test_clearance_values_by_hand() -> None:
    g = _grid([".....", ".....", "....."], resolution=0.5)
    # centre cell of the middle row: 2 cells from the padded ring left/right, 2 from top/bottom
    assert g.clearance[1, 2] == pytest.approx(1.0)
    assert g.clearance[0, 0] == pytest.approx(0.5)


# -------------------------------------------------------------------------------- validation
def test_constructor_copies_and_freezes_its_own_array() -> None:
    a = np.zeros((3, 3), dtype=bool)
    g = OccupancyGrid(a)
    a[1, 1] = True  # the caller's array stays writable and does not alias the grid
    assert not g.occupied[1, 1]
    assert not g.occupied.flags.writeable


@pytest.mark.parametrize(
    ("occ", "kwargs", "match"),
    [
        (np.zeros((0, 3), dtype=bool), {}, "non-empty 2-D"),
        (np.zeros(4, dtype=bool), {}, "non-empty 2-D"),
        (np.zeros((2, 2), dtype=bool), {"resolution": 0.0}, "resolution"),
        (np.zeros((2, 2), dtype=bool), {"resolution": -1.0}, "resolution"),
        (np.zeros((2, 2), dtype=bool), {"resolution": float("inf")}, "resolution"),
        (np.zeros((2, 2), dtype=bool), {"origin": (float("nan"), 0.0)}, "origin"),
    ],
)
def test_constructor_rejects_bad_input(
    occ: NDArray[np.bool_], kwargs: dict[str, Any], match: str
) -> None:
    with pytest.raises(MapError, match=match) as info:
        OccupancyGrid(occ, source="bad.png", **kwargs)
    assert "bad.png" in str(info.value)


def test_free_fraction_and_repr() -> None:
    g = _grid(["#...", "...."])
    assert g.free_fraction == pytest.approx(7 / 8)
    assert "4x2 cells" in repr(g)
