"""The static fields of the method: the numpy reference (the test oracle).

* :class:`FlowField` -- eq. (1), the static flow field along the planned path's segments.
* :class:`ObstacleField` -- the conventional repulsion from static obstacles (Khatib form).

All positions are [m, world frame]; both fields are vectors in metres. See ``docs/method.md``
for the derivations and the sign conventions pinned by the tests. No Python loops over points or
segments; no transport, physics or plotting imports.

This is the readable definition and the oracle of the tests; the controllers evaluate the same
for one agent per command with the compiled twins of :mod:`swarm.control.fields_numba`
(:meth:`FlowField.__call__` / ``flow_at``, :class:`ObstacleField` / ``obstacle_repulsion_at``;
``tests/test_kernels.py`` checks each pair on random inputs).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import OccupancyGrid

__all__ = ["EPS", "TIE", "FlowField", "ObstacleField", "as_points", "segment_is_free"]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

EPS = 1e-12
"""Lengths [m] below this count as zero."""
TIE = 1e-9
"""[m] segment distances this close count as equal (nearest-segment ties)."""


def as_points(p: ArrayLike, what: str = "p") -> FloatArray:
    """``p`` as a float ``(N, 2)`` array; a single ``(2,)`` point becomes ``(1, 2)``."""
    arr = np.asarray(p, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[None, :]
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ValueError(f"{what} must have shape (N, 2) or (2,), got {arr.shape}")
    return arr


# --------------------------------------------------------------------------- eq. (1)
class FlowField:
    """The static flow field of eq. (1) along a polyline path.

    For a point ``p`` [m] and its nearest segment ``i`` (start ``a_i``, unit direction ``n_i``,
    ``d`` = Euclidean distance [m] from ``p`` to the closed segment)::

        F(p) = (1 - exp(-k1 d)) * ((a_i - p) - ((a_i - p) . n_i) n_i) + k2 * exp(-k1 d) * n_i

    The first term is the component of ``a_i - p`` perpendicular to ``n_i``: it points from ``p``
    to its foot on the *infinite line* through segment ``i`` and its length is the distance to
    that line [m]. The second term runs along the path. On the path (``d = 0``) ``F = k2 n_i``
    exactly; far from it ``F`` tends to the perpendicular vector back to the line.

    Ends of the path (the literal form, kept as the paper writes it): beyond the end of the
    *last* segment the perpendicular term only pulls onto the extended line, and the tangential
    term ``k2 exp(-k1 d) n`` keeps pushing *past the goal*. The field never brings an agent back
    to the goal; the controllers therefore switch to goal seeking within their slow-down radius
    (see :mod:`swarm.control.controllers.flow`). With ``clamp_to_segment=True`` (a dependable
    variant) the first term uses ``c_i - p`` instead, ``c_i`` the nearest point *of the
    segment*, which does pull back towards the segment's end points.

    Degenerate paths: consecutive duplicate waypoints are dropped; a path of one point (an agent
    already at its goal) becomes one zero-length segment with ``n = 0``, for which eq. (1)
    reduces to ``(1 - exp(-k1 d)) (a - p)``: a pull towards the point, zero on it.

    Args:
        waypoints: ``(K, 2)`` path [m, world frame], ``K >= 1``, first = start, last = goal.
        k1: decay rate [1/m] of the blend between "back to the path" and "along the path", > 0.
        k2: magnitude [m] of the along-path field on the path, > 0 (the perpendicular term is
            also in metres, so eq. (1) is a vector in metres).
        clamp_to_segment: use the vector to the nearest point of the segment instead of the
            perpendicular to its line (not the literal form).
    """

    def __init__(
        self,
        waypoints: ArrayLike,
        k1: float,
        k2: float,
        *,
        clamp_to_segment: bool = False,
    ) -> None:
        w = np.asarray(waypoints, dtype=np.float64)
        if w.ndim != 2 or w.shape[1] != 2 or len(w) == 0:
            raise ValueError(f"waypoints must have shape (K, 2) with K >= 1, got {w.shape}")
        if not np.all(np.isfinite(w)):
            raise ValueError("waypoints must be finite")
        if not (np.isfinite(k1) and k1 > 0):
            raise ValueError(f"k1 must be a positive number [1/m], got {k1!r}")
        if not (np.isfinite(k2) and k2 > 0):
            raise ValueError(f"k2 must be a positive number [m], got {k2!r}")
        keep = np.ones(len(w), dtype=bool)
        keep[1:] = np.linalg.norm(np.diff(w, axis=0), axis=1) > EPS
        w = w[keep]
        if len(w) == 1:
            starts = w.copy()
            dirs = np.zeros((1, 2))
            lengths = np.zeros(1)
        else:
            starts = w[:-1].copy()
            delta = np.diff(w, axis=0)
            lengths = np.linalg.norm(delta, axis=1)
            dirs = delta / lengths[:, None]
        for arr in (w, starts, dirs, lengths):
            arr.setflags(write=False)
        self.waypoints: FloatArray = w
        self.starts: FloatArray = starts  # (S, 2) a_i [m]
        self.directions: FloatArray = dirs  # (S, 2) n_i, unit (0 for a one-point path)
        self.lengths: FloatArray = lengths  # (S,) [m]
        self.k1 = float(k1)
        self.k2 = float(k2)
        self.clamp_to_segment = bool(clamp_to_segment)

    @property
    def goal(self) -> FloatArray:
        """The last waypoint [m, world frame]."""
        out: FloatArray = self.waypoints[-1]
        return out

    @property
    def n_segments(self) -> int:
        """Number of segments S (1 for a one-point path)."""
        return len(self.starts)

    def _segment_geometry(self, p: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Nearest points ``c[n, i]`` (N, S, 2) of every segment and distances (N, S) [m]."""
        rel = p[:, None, :] - self.starts[None, :, :]  # (N, S, 2) p - a_i
        t = np.einsum("nsk,sk->ns", rel, self.directions)  # along-segment coordinate [m]
        t = np.clip(t, 0.0, self.lengths[None, :])
        c = self.starts[None, :, :] + t[..., None] * self.directions[None, :, :]
        dist = np.linalg.norm(p[:, None, :] - c, axis=2)
        return c, dist

    def _restrict(
        self, dist: FloatArray, progress: int | ArrayLike | None, horizon: int | None
    ) -> FloatArray:
        """Distances with segments outside ``[progress, progress + horizon)`` set to ``inf``."""
        if progress is None and horizon is None:
            return dist
        n = dist.shape[0]
        s = np.zeros(n, dtype=np.int64) if progress is None else np.asarray(progress, np.int64)
        s = np.clip(np.broadcast_to(s, (n,)), 0, self.n_segments - 1)
        idx = np.arange(self.n_segments)[None, :]
        allowed = idx >= s[:, None]
        if horizon is not None:
            if horizon < 1:
                raise ValueError(f"horizon must be >= 1 segment, got {horizon}")
            allowed &= idx < s[:, None] + horizon
        return np.where(allowed, dist, np.inf)

    def nearest_segment(
        self,
        p: ArrayLike,
        progress: int | ArrayLike | None = None,
        horizon: int | None = None,
    ) -> tuple[IntArray, FloatArray]:
        """Index ``i`` (N,) of the nearest segment of each point and its distance ``d`` (N,) [m].

        The distance is to the closed segment (not to a waypoint, not to the infinite line).
        Ties (within 1e-9 m) go to the *higher* index: every point whose nearest path point is a
        corner waypoint is equally far from both segments meeting there, and the later one is
        the one that leads on. ``progress`` (an int, or one per point) only admits
        segments ``i >= progress``, and ``horizon`` only ``i < progress + horizon``: a path
        that doubles back then cannot capture an agent on a later segment. ``p`` is ``(N, 2)``
        or ``(2,)`` [m, world frame].
        """
        q = as_points(p)
        _, dist = self._segment_geometry(q)
        idx = self._argmin(self._restrict(dist, progress, horizon))
        return idx, dist[np.arange(len(q)), idx]

    def _argmin(self, dist: FloatArray) -> IntArray:
        """Nearest segment per row; among distances within ``TIE`` of the minimum, the highest
        index (the outer wedge of a corner is a tie region: the later segment takes over)."""
        best = np.min(dist, axis=1, keepdims=True)
        tied = dist <= best + TIE
        s = dist.shape[1]
        out: IntArray = (s - 1 - np.argmax(tied[:, ::-1], axis=1)).astype(np.int64)
        return out

    def __call__(
        self,
        p: ArrayLike,
        progress: int | ArrayLike | None = None,
        horizon: int | None = None,
    ) -> FloatArray:
        """Eq. (1) at points ``p`` ``(N, 2)`` [m, world frame] -> ``(N, 2)`` field [m].

        ``progress`` and ``horizon`` restrict the candidate segments as in
        :meth:`nearest_segment`; ``None`` is the literal form (all segments).
        """
        q = as_points(p)
        c, dist = self._segment_geometry(q)
        rows = np.arange(len(q))
        i = self._argmin(self._restrict(dist, progress, horizon))
        d = dist[rows, i]
        a = self.starts[i]
        n = self.directions[i]
        if self.clamp_to_segment:
            back = c[rows, i] - q
        else:
            ap = a - q
            back = ap - np.sum(ap * n, axis=1, keepdims=True) * n
        w = np.exp(-self.k1 * d)[:, None]
        out: FloatArray = (1.0 - w) * back + self.k2 * w * n
        return out


# --------------------------------------------------------------- static obstacles
class ObstacleField:
    """Repulsion from static obstacles, the classical Khatib potential-field form.

    With ``d`` the distance [m] from the query point to the nearest obstacle surface and
    ``d0 = influence``, the potential ``U = gain/2 (1/d - 1/d0)^2`` for ``d < d0`` (0 beyond)
    gives the force::

        F_r = -grad U = gain * (1/d - 1/d0) / d^2 * grad(d)     for d < d0,   0 otherwise

    ``d`` and ``grad(d)`` come from ``grid.clearance`` (a Euclidean distance transform between
    cell centres, computed once per map) and its finite-difference gradient (computed once
    here); each query is one bilinear lookup, no search. Because the transform measures
    centre-to-centre, half a cell is subtracted to approximate the distance to the obstacle's
    surface. ``d`` is floored at ``min_distance`` so the force stays bounded (its largest value
    is ``gain (1/min_distance - 1/d0) / min_distance^2``), and ``|grad(d)|`` is clipped to 1.
    The map border counts as an obstacle. On a ridge between two walls the gradient (and the
    force) cancels, as the two repulsions would.

    Args:
        grid: the occupancy grid (not inflated: the distance is to the real obstacles).
        influence: ``d0`` [m], > 0: no force at distance >= ``influence``.
        gain: ``gain`` [m^3] so the force is in metres like eq. (1), >= 0.
        min_distance: floor on ``d`` [m], > 0.
    """

    def __init__(
        self,
        grid: OccupancyGrid,
        influence: float,
        gain: float,
        *,
        min_distance: float = 0.1,
    ) -> None:
        if not (np.isfinite(influence) and influence > 0):
            raise ValueError(f"influence must be a positive distance [m], got {influence!r}")
        if not (np.isfinite(gain) and gain >= 0):
            raise ValueError(f"gain must be >= 0 [m^3], got {gain!r}")
        if not (np.isfinite(min_distance) and 0 < min_distance < influence):
            raise ValueError(
                f"min_distance must be in (0, influence={influence}) [m], got {min_distance!r}"
            )
        self.grid = grid
        self.influence = float(influence)
        self.gain = float(gain)
        self.min_distance = float(min_distance)
        res = grid.resolution
        clearance = np.asarray(grid.clearance, dtype=np.float64)
        self._dist = clearance - 0.5 * res  # (H, W) approx. distance to the obstacle surface [m]
        gy = np.gradient(clearance, res, axis=0) if grid.height > 1 else np.zeros_like(clearance)
        gx = np.gradient(clearance, res, axis=1) if grid.width > 1 else np.zeros_like(clearance)
        self._grad = np.stack([gx, gy], axis=-1)  # (H, W, 2), d/dx, d/dy
        # distance and gradient side by side, so that one lookup interpolates all three
        self._stack = np.ascontiguousarray(
            np.concatenate([self._dist[..., None], self._grad], axis=-1)
        )  # (H, W, 3)

    @property
    def stack(self) -> FloatArray:
        """(H, W, 3) distance [m], d/dx, d/dy per cell centre: what the compiled kernels of
        :mod:`swarm.control.fields_numba` interpolate (contiguous)."""
        return self._stack

    def distance(self, p: ArrayLike) -> FloatArray:
        """Approximate distance ``d`` (N,) [m] from points ``p`` to the nearest obstacle surface
        (before the ``min_distance`` floor); negative inside obstacles."""
        d, _ = self._lookup(as_points(p))
        return d

    def distance_at(self, x: float, y: float) -> float:
        """:meth:`distance` of the one point ``(x, y)`` [m], as a float: the same bilinear
        lookup in the same order of operations (the same value bit for bit, NaN for a NaN
        point), without numpy's per-call overhead: a controller asks it every tick, and the
        compiled ``fields_numba.bilinear`` is not in the agent's ahead-of-time build (measured
        here about 2.6 us against 32 us for :meth:`distance`)."""
        if x != x or y != y:
            return math.nan
        g = self.grid
        h, w = g.height, g.width
        ux = min(max((x - g.origin[0]) / g.resolution - 0.5, 0.0), w - 1.0)
        uy = min(max((y - g.origin[1]) / g.resolution - 0.5, 0.0), h - 1.0)
        ix0 = min(max(math.floor(ux), 0), max(w - 2, 0))
        iy0 = min(max(math.floor(uy), 0), max(h - 2, 0))
        ix1 = min(ix0 + 1, w - 1)
        iy1 = min(iy0 + 1, h - 1)
        fx = ux - ix0
        fy = uy - iy0
        d = self._dist
        v00 = float(d[iy0, ix0])
        v01 = float(d[iy0, ix1])
        v10 = float(d[iy1, ix0])
        v11 = float(d[iy1, ix1])
        return (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11)

    def distance_and_normal(self, p: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Approximate surface distance ``d`` (N,) [m] and the unit direction (N, 2) *away*
        from the nearest obstacle (the normalised clearance gradient; zero on a ridge where
        it cancels) at points ``p`` (N, 2) [m, world frame]. One bilinear lookup."""
        d, grad = self._lookup(as_points(p))
        norm = np.linalg.norm(grad, axis=1, keepdims=True)
        unit: FloatArray = np.where(norm > 1e-6, grad / np.maximum(norm, 1e-6), 0.0)
        return d, unit

    def _lookup(self, q: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Bilinear interpolation of distance (N,) and gradient (N, 2) at points (N, 2)."""
        g = self.grid
        h, w = g.height, g.width
        u = (q - np.asarray(g.origin)) / g.resolution - 0.5  # continuous cell-centre index
        ux = np.clip(u[:, 0], 0.0, w - 1.0)
        uy = np.clip(u[:, 1], 0.0, h - 1.0)
        ix0 = np.clip(np.floor(ux).astype(np.int64), 0, max(w - 2, 0))
        iy0 = np.clip(np.floor(uy).astype(np.int64), 0, max(h - 2, 0))
        ix1 = np.minimum(ix0 + 1, w - 1)
        iy1 = np.minimum(iy0 + 1, h - 1)
        fx = (ux - ix0)[:, None]
        fy = (uy - iy0)[:, None]
        stack = self._stack
        v00 = stack[iy0, ix0]
        v01 = stack[iy0, ix1]
        v10 = stack[iy1, ix0]
        v11 = stack[iy1, ix1]
        v = (1 - fy) * ((1 - fx) * v00 + fx * v01) + fy * ((1 - fx) * v10 + fx * v11)
        return v[:, 0], v[:, 1:]

    def __call__(self, p: ArrayLike) -> FloatArray:
        """Repulsion ``F_r`` ``(N, 2)`` [m] at points ``p`` ``(N, 2)`` [m, world frame]."""
        q = as_points(p)
        d, grad = self._lookup(q)
        norm = np.linalg.norm(grad, axis=1, keepdims=True)
        grad = grad / np.maximum(norm, 1.0)
        de = np.maximum(d, self.min_distance)
        mag = np.where(
            d < self.influence, self.gain * (1.0 / de - 1.0 / self.influence) / de**2, 0.0
        )
        out: FloatArray = mag[:, None] * grad
        return out


# --------------------------------------------------------------------- line of sight
def segment_is_free(grid: OccupancyGrid, a: ArrayLike, b: ArrayLike) -> bool:
    """Whether the segment from ``a`` to ``b`` [m, world frame] runs in free space of ``grid``:
    both ends inside the map and no point of the segment in the *open* interior of a blocked
    cell (touching a blocked cell's edge or corner is free). Exact; on a grid inflated by a
    robot's radius (:meth:`OccupancyGrid.inflate`) this says that the robot can drive the
    segment without touching an obstacle.

    Every blocked cell of the segment's bounding box is clipped against the segment at once
    (Liang-Barsky, the cell shrunk by :data:`TIE` cells).
    """
    pa = np.asarray(a, dtype=np.float64).reshape(2)
    pb = np.asarray(b, dtype=np.float64).reshape(2)
    if not bool(np.all(grid.contains(np.stack([pa, pb])))):
        return False
    qa, qb = grid.world_to_lattice(pa), grid.world_to_lattice(pb)
    lo = np.maximum(np.floor(np.minimum(qa, qb)).astype(np.int64) - 1, 0)
    hi = np.minimum(
        np.floor(np.maximum(qa, qb)).astype(np.int64) + 1, [grid.width - 1, grid.height - 1]
    )
    sub = grid.occupied[lo[1] : hi[1] + 1, lo[0] : hi[0] + 1]
    iy, ix = np.nonzero(sub)
    if len(ix) == 0:
        return True
    x0, y0 = ix + lo[0] + TIE, iy + lo[1] + TIE  # the open cells, shrunk a little
    x1, y1 = x0 + 1 - 2 * TIE, y0 + 1 - 2 * TIE
    d = qb - qa
    t_in = np.zeros(len(ix))
    t_out = np.ones(len(ix))
    inside = np.ones(len(ix), dtype=bool)
    for k, (c0, c1) in enumerate(((x0, x1), (y0, y1))):
        if abs(d[k]) < EPS:
            inside &= (qa[k] > c0) & (qa[k] < c1)
            continue
        ta, tb = (c0 - qa[k]) / d[k], (c1 - qa[k]) / d[k]
        t_in = np.maximum(t_in, np.minimum(ta, tb))
        t_out = np.minimum(t_out, np.maximum(ta, tb))
    hit = inside & (t_in < t_out)
    return not bool(hit.any())
