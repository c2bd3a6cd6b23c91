"""The fields of the dipole flow field method (pure numpy, vectorised).

* :class:`FlowField` -- eq. (1), the static flow field along the planned path's segments.
* :class:`ObstacleField` -- the conventional repulsion from static obstacles (Khatib form).
* :func:`dipole_force` / :func:`dipole_forces` -- eq. (2), the dynamic field between agents, each
  a magnetic dipole whose moment is proportional to its velocity.
* :func:`combine` -- eq. (3), the unit direction an agent moves along.

All positions are [m, world frame], moments [m] (``m = moment_scale * v`` with ``moment_scale``
[s] and ``v`` [m/s]); ``rho`` is [m^2] so that eq. (2) is dimensionless, like the unit flow
direction it is added to in eq. (3). See ``docs/method.md`` for the derivations and the sign
conventions pinned by the tests.

No Python loops over points, segments or pairs; no transport, physics or plotting imports.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from swarm.core.grid import OccupancyGrid

__all__ = [
    "FlowField",
    "ObstacleField",
    "bilinear",
    "combine",
    "dipole_force",
    "dipole_forces",
    "dipole_pair_forces",
    "flow_at",
    "gap_repulsion",
    "obstacle_repulsion_at",
    "pair_force_sum",
    "pass_right",
    "without_attraction",
]

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

_EPS = 1e-12
_TIE = 1e-9  # [m] segment distances this close count as equal (nearest-segment ties)


def _points(p: ArrayLike, what: str = "p") -> FloatArray:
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
    (see :mod:`swarm.control.controllers`). With ``clamp_to_segment=True`` (a dependable variant) the
    first term uses ``c_i - p`` instead, ``c_i`` the nearest point *of the segment*, which does
    pull back towards the segment's end points.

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
        keep[1:] = np.linalg.norm(np.diff(w, axis=0), axis=1) > _EPS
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
        q = _points(p)
        _, dist = self._segment_geometry(q)
        idx = self._argmin(self._restrict(dist, progress, horizon))
        return idx, dist[np.arange(len(q)), idx]

    def _argmin(self, dist: FloatArray) -> IntArray:
        """Nearest segment per row; among distances within ``_TIE`` of the minimum, the highest
        index (the outer wedge of a corner is a tie region: the later segment takes over)."""
        best = np.min(dist, axis=1, keepdims=True)
        tied = dist <= best + _TIE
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
        q = _points(p)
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
        self._stack = np.concatenate([self._dist[..., None], self._grad], axis=-1)  # (H, W, 3)

    def distance(self, p: ArrayLike) -> FloatArray:
        """Approximate distance ``d`` (N,) [m] from points ``p`` to the nearest obstacle surface
        (before the ``min_distance`` floor); negative inside obstacles."""
        d, _ = self._lookup(_points(p))
        return d

    def distance_and_normal(self, p: ArrayLike) -> tuple[FloatArray, FloatArray]:
        """Approximate surface distance ``d`` (N,) [m] and the unit direction (N, 2) *away*
        from the nearest obstacle (the normalised clearance gradient; zero on a ridge where
        it cancels) at points ``p`` (N, 2) [m, world frame]. One bilinear lookup."""
        d, grad = self._lookup(_points(p))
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
        q = _points(p)
        d, grad = self._lookup(q)
        norm = np.linalg.norm(grad, axis=1, keepdims=True)
        grad = grad / np.maximum(norm, 1.0)
        de = np.maximum(d, self.min_distance)
        mag = np.where(
            d < self.influence, self.gain * (1.0 / de - 1.0 / self.influence) / de**2, 0.0
        )
        out: FloatArray = mag[:, None] * grad
        return out


# --------------------------------------------------------------------------- eq. (2)
def _pair_terms(
    diff: FloatArray, m_k: FloatArray, m_j: FloatArray, rho: float, d_min: FloatArray | None
) -> FloatArray:
    """Eq. (2) for broadcast pairs: ``diff = p_k - p_j`` (..., 2), moments (..., 2) -> (..., 2).

    Written with the unit vector ``u = diff / |diff|``: ``3 rho / r^4 [(m_j.u) m_k + (m_k.u) m_j
    + (m_j.m_k) u - 5 (m_j.u)(m_k.u) u]``, which is eq. (2) exactly for ``r > 0``. ``r`` is
    replaced by ``max(r, d_min)`` when ``d_min`` is set; pairs at ``r = 0`` give 0.
    """
    r = np.linalg.norm(diff, axis=-1)
    safe = r > _EPS
    u = np.where(safe[..., None], diff / np.where(safe, r, 1.0)[..., None], 0.0)
    r_eff = r if d_min is None else np.maximum(r, d_min)
    coef = np.where(safe, 3.0 * rho / np.where(safe, r_eff, 1.0) ** 4, 0.0)
    a = np.sum(m_j * u, axis=-1)  # m_j . u
    b = np.sum(m_k * u, axis=-1)  # m_k . u
    g = np.sum(m_j * m_k, axis=-1)  # m_j . m_k
    out: FloatArray = coef[..., None] * (
        a[..., None] * m_k + b[..., None] * m_j + (g - 5.0 * a * b)[..., None] * u
    )
    return out


def _check_dmin(d_min: ArrayLike | None) -> FloatArray | None:
    """``d_min`` as an array (scalar or per pair), or ``None``; rejects non-positive values."""
    if d_min is None:
        return None
    arr = np.asarray(d_min, dtype=np.float64)
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise ValueError(f"d_min must be None or positive distances [m], got {d_min!r}")
    return arr


def dipole_force(
    p_k: ArrayLike,
    m_k: ArrayLike,
    p_j: ArrayLike,
    m_j: ArrayLike,
    rho: float,
    *,
    d_min: ArrayLike | None = None,
) -> FloatArray:
    """Eq. (2): the force ``(2,)`` of the dipoles ``j`` on dipole ``k``, summed over ``j``.

    With ``d = p_k - p_j`` and ``|d|`` its length::

        F = 3 rho / |d|^5 [(m_j.d) m_k + (m_k.d) m_j + (m_j.m_k) d - 5 (m_j.d)(m_k.d)/|d|^2 d]

    the magnetostatic force on ``m_k`` (positive along ``d`` = pushes ``k`` away from ``j``).
    Head-on antiparallel dipoles in line repel with ``6 rho |m|^2 / |d|^4``; in-line parallel
    ones attract with the same magnitude; side-by-side parallel ones repel with
    ``3 rho |m|^2 / |d|^4``. ``F_kj = -F_jk`` exactly.

    Args:
        p_k: position (2,) [m, world frame] of the agent acted on.
        m_k: its moment (2,) [m].
        p_j: positions (K, 2) [m] of the acting agents (K may be 0).
        m_j: their moments (K, 2) [m].
        rho: strength [m^2], >= 0.
        d_min: ``None`` is the literal form (no bound; a pair at zero distance is skipped).
            A distance [m] (scalar, or (K,) one per pair) bounds the near field: ``|d|`` is
            replaced by ``max(|d|, d_min)`` in the magnitude, the direction is kept.
    """
    dm = _check_dmin(d_min)
    pk = np.asarray(p_k, dtype=np.float64).reshape(2)
    mk = np.asarray(m_k, dtype=np.float64).reshape(2)
    pj = np.asarray(p_j, dtype=np.float64).reshape(-1, 2)
    mj = np.asarray(m_j, dtype=np.float64).reshape(-1, 2)
    if len(pj) != len(mj):
        raise ValueError(f"p_j and m_j must have the same length, got {len(pj)} and {len(mj)}")
    if len(pj) == 0:
        return np.zeros(2)
    terms = _pair_terms(pk[None, :] - pj, mk[None, :], mj, float(rho), dm)
    out: FloatArray = terms.sum(axis=0)
    return out


def dipole_forces(
    p: ArrayLike,
    m: ArrayLike,
    rho: float,
    mask: NDArray[np.bool_] | None = None,
    *,
    d_min: ArrayLike | None = None,
) -> FloatArray:
    """Eq. (2) for all pairs at once: the net dipole force ``(N, 2)`` on each of N agents.

    Args:
        p: positions (N, 2) [m, world frame].
        m: moments (N, 2) [m].
        rho: strength [m^2].
        mask: optional (N, N) bool, ``mask[k, j]`` = agent ``j`` acts on agent ``k`` (e.g. only
            neighbours within a radius). The diagonal is always excluded.
        d_min: near-field bound [m] as in :func:`dipole_force` (scalar or (N, N));
            ``None`` = literal.
    """
    dm = _check_dmin(d_min)
    q = _points(p)
    mm = _points(m, "m")
    n = len(q)
    if mm.shape != q.shape:
        raise ValueError(f"p and m must have the same shape, got {q.shape} and {mm.shape}")
    act = ~np.eye(n, dtype=bool)
    if mask is not None:
        mk = np.asarray(mask, dtype=bool)
        if mk.shape != (n, n):
            raise ValueError(f"mask must have shape ({n}, {n}), got {mk.shape}")
        act &= mk
    diff = q[:, None, :] - q[None, :, :]  # [k, j] = p_k - p_j
    terms = _pair_terms(diff, mm[:, None, :], mm[None, :, :], float(rho), dm)
    out: FloatArray = np.sum(np.where(act[..., None], terms, 0.0), axis=1)
    return out


def dipole_pair_forces(
    p_k: ArrayLike,
    m_k: ArrayLike,
    p_j: ArrayLike,
    m_j: ArrayLike,
    rho: float,
    *,
    d_min: ArrayLike | None = None,
) -> FloatArray:
    """Eq. (2) per acting agent: the force (K, 2) of each dipole ``j`` on dipole ``k``.

    The rows sum to :func:`dipole_force`; arguments as there.
    """
    dm = _check_dmin(d_min)
    pk = np.asarray(p_k, dtype=np.float64).reshape(2)
    mk = np.asarray(m_k, dtype=np.float64).reshape(2)
    pj = np.asarray(p_j, dtype=np.float64).reshape(-1, 2)
    mj = np.asarray(m_j, dtype=np.float64).reshape(-1, 2)
    if len(pj) != len(mj):
        raise ValueError(f"p_j and m_j must have the same length, got {len(pj)} and {len(mj)}")
    return _pair_terms(pk[None, :] - pj, mk[None, :], mj, float(rho), dm)


def _units(diff: FloatArray) -> FloatArray:
    r = np.hypot(diff[:, 0], diff[:, 1])
    out: FloatArray = np.where(r[:, None] > _EPS, diff / np.maximum(r, _EPS)[:, None], 0.0)
    return out


def without_attraction(forces: ArrayLike, p_k: ArrayLike, p_j: ArrayLike) -> FloatArray:
    """Pair forces (K, 2) with any component pulling ``k`` toward ``j`` removed.

    With ``u`` the unit vector from ``j`` to ``k``, the radial part ``(F.u) u`` is kept only
    where ``F.u >= 0`` (away from ``j``); the tangential part is kept. Followers in line and
    agents passing antiparallel side by side no longer attract (eq. (2)'s factor -2 and -1).
    """
    f = np.asarray(forces, dtype=np.float64).reshape(-1, 2)
    u = _units(np.asarray(p_k, dtype=np.float64).reshape(1, 2) - np.reshape(p_j, (-1, 2)))
    radial = np.sum(f * u, axis=1)
    out: FloatArray = f - np.minimum(radial, 0.0)[:, None] * u
    return out


def gap_repulsion(
    p_k: ArrayLike,
    r_k: float,
    p_j: ArrayLike,
    r_j: ArrayLike,
    gain: float,
    influence: float,
    min_gap: float,
) -> FloatArray:
    """A short-range repulsion (K, 2) [-] on ``k`` from each robot ``j``, moving or not.

    The Khatib form on the *surface gap* ``g = |p_k - p_j| - r_k - r_j`` [m]::

        F = gain (1/g - 1/g0) / g^2 u    for g < g0 = influence,   0 beyond

    with ``u`` the unit vector from ``j`` to ``k``, ``g`` floored at ``min_gap`` (bounded at
    contact and in overlap). It depends on the peer's radius and position only, so a parked
    or dead robot (zero velocity, zero moment, invisible to eq. (2)) is seen. ``gain`` [m^3].
    """
    pk = np.asarray(p_k, dtype=np.float64).reshape(1, 2)
    pj = np.asarray(p_j, dtype=np.float64).reshape(-1, 2)
    diff = pk - pj
    r = np.hypot(diff[:, 0], diff[:, 1])
    g = r - float(r_k) - np.asarray(r_j, dtype=np.float64).reshape(-1)
    ge = np.maximum(g, min_gap)
    mag = np.where(g < influence, gain * (1.0 / ge - 1.0 / influence) / ge**2, 0.0)
    out: FloatArray = mag[:, None] * _units(diff)
    return out


def pass_right(
    forces: ArrayLike,
    p_k: ArrayLike,
    p_j: ArrayLike,
    heading: ArrayLike,
    gain: float,
    side: ArrayLike | None = None,
) -> FloatArray:
    """The symmetry-breaking term (K, 2): everyone passes on the right.

    For a peer ``j`` ahead of ``k`` (``u`` from ``j`` to ``k``, ``h`` the unit heading of
    ``k``), the repulsion is turned toward ``k``'s right by adding ::

        T = gain * max(F.u, 0) * max(-u.h, 0) * R(+90 deg) u

    ``R(+90 deg) u`` (``u`` turned counter-clockwise) is ``k``'s right-hand side when ``j`` is
    dead ahead. The rule has one handedness for everyone, so two agents meeting exactly head-on
    turn to *their own* right and pass left side to left side, with no tie to break; the term
    vanishes for peers beside or behind (``-u.h <= 0``). ``side`` (K,) of +1 (right, the
    default) or -1 (left) overrides the side per peer (used for stationary peers whose right
    side is blocked).
    """
    f = np.asarray(forces, dtype=np.float64).reshape(-1, 2)
    u = _units(np.asarray(p_k, dtype=np.float64).reshape(1, 2) - np.reshape(p_j, (-1, 2)))
    h = np.asarray(heading, dtype=np.float64).reshape(2)
    radial = np.maximum(np.sum(f * u, axis=1), 0.0)
    ahead = np.maximum(-(u @ h), 0.0)
    left_turn = np.column_stack([-u[:, 1], u[:, 0]])
    sgn = np.ones(len(f)) if side is None else np.asarray(side, dtype=np.float64).reshape(-1)
    out: FloatArray = (gain * radial * ahead * sgn)[:, None] * left_turn
    return out


# --------------------------------------------------------------------------- eq. (3)
def combine(f_flow: ArrayLike, f_dipole: ArrayLike, alpha: float, beta: float) -> FloatArray:
    """Eq. (3): the unit direction ``F/|F|`` with ``F = alpha f_flow/|f_flow| + beta f_dipole``.

    Works on ``(2,)`` or ``(N, 2)`` (same shape out). A zero ``f_flow`` contributes nothing
    (instead of NaN); where ``|F|`` is zero the result is the zero vector (no preferred
    direction). ``alpha`` and ``beta`` are dimensionless weights.
    """
    ff = np.asarray(f_flow, dtype=np.float64)
    fd = np.asarray(f_dipole, dtype=np.float64)
    nf = np.linalg.norm(ff, axis=-1, keepdims=True)
    unit_flow = np.where(nf > _EPS, ff / np.where(nf > _EPS, nf, 1.0), 0.0)
    total = alpha * unit_flow + beta * fd
    nt = np.linalg.norm(total, axis=-1, keepdims=True)
    out: FloatArray = np.where(nt > _EPS, total / np.where(nt > _EPS, nt, 1.0), 0.0)
    return out


# ------------------------------------------------------------ compiled per-command kernels
# The controllers call these once per command for one agent and its few neighbours, where
# numpy's per-call overhead (~1-5 us per operation on arrays of ten rows) dominates. They
# compute exactly the functions above (the tests compare them on random inputs); loops run
# over one agent's segments and neighbours only. ``cache=True`` keeps the compiled code in
# ``__pycache__`` so an agent process loads it instead of compiling it again.
@njit(cache=True, nogil=True)
def bilinear(
    stack: FloatArray, ox: float, oy: float, res: float, px: float, py: float
) -> tuple[float, float, float]:
    """Bilinear interpolation of ``stack`` (H, W, 3) (distance, d/dx, d/dy) at ``(px, py)``
    [m, world frame]; the map origin ``(ox, oy)`` [m], ``res`` [m/cell]. As
    :meth:`ObstacleField._lookup` for one point."""
    h = stack.shape[0]
    w = stack.shape[1]
    ux = min(max((px - ox) / res - 0.5, 0.0), w - 1.0)
    uy = min(max((py - oy) / res - 0.5, 0.0), h - 1.0)
    ix0 = min(max(int(np.floor(ux)), 0), max(w - 2, 0))
    iy0 = min(max(int(np.floor(uy)), 0), max(h - 2, 0))
    ix1 = min(ix0 + 1, w - 1)
    iy1 = min(iy0 + 1, h - 1)
    fx = ux - ix0
    fy = uy - iy0
    out = np.empty(3)
    for c in range(3):
        v0 = (1 - fx) * stack[iy0, ix0, c] + fx * stack[iy0, ix1, c]
        v1 = (1 - fx) * stack[iy1, ix0, c] + fx * stack[iy1, ix1, c]
        out[c] = (1 - fy) * v0 + fy * v1
    return out[0], out[1], out[2]


@njit(cache=True, nogil=True)
def obstacle_repulsion_at(
    stack: FloatArray,
    ox: float,
    oy: float,
    res: float,
    px: float,
    py: float,
    gain: float,
    influence: float,
    min_distance: float,
) -> tuple[float, float]:
    """:class:`ObstacleField` at one point ``(px, py)`` [m] -> ``(fx, fy)`` [m]."""
    d, gx, gy = bilinear(stack, ox, oy, res, px, py)
    norm = max(np.hypot(gx, gy), 1.0)
    if d >= influence:
        return 0.0, 0.0
    de = max(d, min_distance)
    mag = gain * (1.0 / de - 1.0 / influence) / de**2
    return mag * gx / norm, mag * gy / norm


@njit(cache=True, nogil=True)
def flow_at(
    starts: FloatArray,
    dirs: FloatArray,
    lengths: FloatArray,
    k1: float,
    k2: float,
    clamp: bool,
    px: float,
    py: float,
    lo: int,
    hi: int,
) -> tuple[float, float, int]:
    """Eq. (1) at one point ``(px, py)`` [m] over the segments ``lo <= i < hi`` ->
    ``(fx, fy, i)``: the field [m] and the nearest segment (ties to the higher index), as
    :meth:`FlowField.__call__` with ``progress=lo, horizon=hi-lo``."""
    s = starts.shape[0]
    lo = min(max(lo, 0), s - 1)
    hi = min(max(hi, lo + 1), s)
    best = np.inf
    for i in range(lo, hi):
        t = min(max((px - starts[i, 0]) * dirs[i, 0] + (py - starts[i, 1]) * dirs[i, 1], 0.0),
                lengths[i])  # fmt: skip
        d = np.hypot(px - starts[i, 0] - t * dirs[i, 0], py - starts[i, 1] - t * dirs[i, 1])
        best = min(best, d)
    k = lo
    cx = 0.0
    cy = 0.0
    dk = 0.0
    for i in range(lo, hi):
        t = min(max((px - starts[i, 0]) * dirs[i, 0] + (py - starts[i, 1]) * dirs[i, 1], 0.0),
                lengths[i])  # fmt: skip
        qx = starts[i, 0] + t * dirs[i, 0]
        qy = starts[i, 1] + t * dirs[i, 1]
        d = np.hypot(px - qx, py - qy)
        if d <= best + _TIE:
            k, cx, cy, dk = i, qx, qy, d
    nx, ny = dirs[k, 0], dirs[k, 1]
    if clamp:
        bx, by = cx - px, cy - py
    else:
        ax, ay = starts[k, 0] - px, starts[k, 1] - py
        dot = ax * nx + ay * ny
        bx, by = ax - dot * nx, ay - dot * ny
    w = np.exp(-k1 * dk)
    return (1.0 - w) * bx + k2 * w * nx, (1.0 - w) * by + k2 * w * ny, k


@njit(cache=True, nogil=True)
def pair_force_sum(
    pkx: float,
    pky: float,
    mkx: float,
    mky: float,
    rk: float,
    pj: FloatArray,
    mj: FloatArray,
    rj: FloatArray,
    vj: FloatArray,
    rho: float,
    bounded: bool,
    no_attraction: bool,
    see_stationary: bool,
    gap_gain: float,
    gap_influence: float,
    pass_on_right: bool,
    pass_gain: float,
    hx: float,
    hy: float,
    stack: FloatArray,
    ox: float,
    oy: float,
    res: float,
    safety_margin: float,
    obstacle_margin: float,
) -> FloatArray:
    """The sum (2,) over the K peers of ``dipole-flow``'s extended pair force on agent ``k``.

    Per peer: eq. (2) (:func:`dipole_pair_forces`, with ``d_min = max(rk + rj, 1e-3)`` when
    ``bounded``), then :func:`without_attraction`, :func:`gap_repulsion` (``min_gap`` 0.02 m)
    and :func:`pass_right`, each when its flag is set, in this order. The passing side of a
    stationary peer (speed of ``vj`` below 0.05 m/s) is the left when the clearance (``stack``,
    as :meth:`ObstacleField.distance`) at its right-hand passing point leaves less than
    ``obstacle_margin`` and the left leaves more (``DipoleFlowController._passing_side``).
    Agent ``k`` at ``(pkx, pky)`` [m] with moment ``(mkx, mky)`` [m] and unit heading
    ``(hx, hy)``; peers' positions [m], moments [m], velocities ``vj`` [m/s], radii [m].
    """
    out = np.zeros(2)
    for j in range(pj.shape[0]):
        dx = pkx - pj[j, 0]
        dy = pky - pj[j, 1]
        r = np.hypot(dx, dy)
        if r > _EPS:
            ux, uy = dx / r, dy / r
        else:
            ux, uy = 0.0, 0.0
        fx = 0.0
        fy = 0.0
        if r > _EPS:
            r_eff = max(r, max(rk + rj[j], 1e-3)) if bounded else r
            coef = 3.0 * rho / r_eff**4
            a = mj[j, 0] * ux + mj[j, 1] * uy
            b = mkx * ux + mky * uy
            g = mj[j, 0] * mkx + mj[j, 1] * mky
            fx = coef * (a * mkx + b * mj[j, 0] + (g - 5.0 * a * b) * ux)
            fy = coef * (a * mky + b * mj[j, 1] + (g - 5.0 * a * b) * uy)
        if no_attraction:
            radial = fx * ux + fy * uy
            if radial < 0.0:
                fx -= radial * ux
                fy -= radial * uy
        if see_stationary:
            gap = r - rk - rj[j]
            if gap < gap_influence:
                ge = max(gap, 0.02)
                mag = gap_gain * (1.0 / ge - 1.0 / gap_influence) / ge**2
                fx += mag * ux
                fy += mag * uy
        if pass_on_right:
            side = 1.0
            if np.hypot(vj[j, 0], vj[j, 1]) < 0.05:
                reach = rj[j] + rk + safety_margin
                rxp, ryp = pj[j, 0] + reach * hy, pj[j, 1] - reach * hx
                lxp, lyp = pj[j, 0] - reach * hy, pj[j, 1] + reach * hx
                r_room = bilinear(stack, ox, oy, res, rxp, ryp)[0] - rk
                l_room = bilinear(stack, ox, oy, res, lxp, lyp)[0] - rk
                if r_room < obstacle_margin and l_room > r_room:
                    side = -1.0
            radial = max(fx * ux + fy * uy, 0.0)
            ahead = max(-(ux * hx + uy * hy), 0.0)
            c = pass_gain * radial * ahead * side
            fx += c * -uy
            fy += c * ux
        out[0] += fx
        out[1] += fy
    return out
