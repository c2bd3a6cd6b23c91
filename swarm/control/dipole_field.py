"""The dynamic dipole field and its dependable extensions: the numpy reference (the test oracle).

* :func:`dipole_force` / :func:`dipole_forces` / :func:`dipole_pair_forces` -- eq. (2), the
  field between agents, each a magnetic dipole whose moment is proportional to its velocity.
* :func:`without_attraction`, :func:`gap_repulsion`, :func:`pass_right`, :func:`passing_side`
  -- the extensions of ``dipole-flow`` (``docs/method.md``), composed per peer by
  :func:`extended_pair_forces`.
* :func:`conflict_weights`, :func:`anticipation` -- the predicted conflicts of ``dipole-flow``
  (``conflict_gate``, ``anticipate``).
* :func:`combine` -- eq. (3), the unit direction an agent moves along.

Positions are [m, world frame], moments [m] (``m = moment_scale * v`` with ``moment_scale`` [s]
and ``v`` [m/s]); ``rho`` is [m^2] so that eq. (2) is dimensionless, like the unit flow
direction it is added to in eq. (3). No Python loops over pairs.

This is the readable definition and the oracle of the tests; ``dipole-flow`` evaluates
:func:`extended_pair_forces` summed over its peers with the compiled
:func:`swarm.control.fields_numba.pair_force_sum` (``tests/test_kernels.py`` checks that they
agree on random inputs), and :func:`conflict_weights` and :func:`anticipation` with
:func:`~swarm.control.fields_numba.conflict_weights_at` and
:func:`~swarm.control.fields_numba.anticipation_at`.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from swarm.control.static_field import EPS, ObstacleField, as_points

__all__ = [
    "anticipation",
    "combine",
    "conflict_weights",
    "dipole_force",
    "dipole_forces",
    "dipole_pair_forces",
    "extended_pair_forces",
    "gap_repulsion",
    "pass_right",
    "passing_side",
    "without_attraction",
]

FloatArray = NDArray[np.float64]


def _pair_terms(
    diff: FloatArray, m_k: FloatArray, m_j: FloatArray, rho: float, d_min: FloatArray | None
) -> FloatArray:
    """Eq. (2) for broadcast pairs: ``diff = p_k - p_j`` (..., 2), moments (..., 2) -> (..., 2).

    Written with the unit vector ``u = diff / |diff|``: ``3 rho / r^4 [(m_j.u) m_k + (m_k.u) m_j
    + (m_j.m_k) u - 5 (m_j.u)(m_k.u) u]``, which is eq. (2) exactly for ``r > 0``. ``r`` is
    replaced by ``max(r, d_min)`` when ``d_min`` is set; pairs at ``r = 0`` give 0.
    """
    r = np.linalg.norm(diff, axis=-1)
    safe = r > EPS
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
    out: FloatArray = dipole_pair_forces(p_k, m_k, p_j, m_j, rho, d_min=d_min).sum(axis=0)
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
    q = as_points(p)
    mm = as_points(m, "m")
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
    out: FloatArray = np.where(r[:, None] > EPS, diff / np.maximum(r, EPS)[:, None], 0.0)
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
    unit_flow = np.where(nf > EPS, ff / np.where(nf > EPS, nf, 1.0), 0.0)
    total = alpha * unit_flow + beta * fd
    nt = np.linalg.norm(total, axis=-1, keepdims=True)
    out: FloatArray = np.where(nt > EPS, total / np.where(nt > EPS, nt, 1.0), 0.0)
    return out


def passing_side(
    p_k: ArrayLike,
    r_k: float,
    p_j: ArrayLike,
    r_j: ArrayLike,
    v_j: ArrayLike,
    heading: ArrayLike,
    obstacles: ObstacleField,
    safety_margin: float,
    obstacle_margin: float,
) -> FloatArray:
    """The side (K,) each peer is passed on: +1 (right) or -1 (left).

    A stationary peer (speed of ``v_j`` below 0.05 m/s) takes no part in the pass-on-the-right
    rule, so the free space decides: it is passed on the left when its right-hand passing point
    (``p_j + (r_j + r_k + safety_margin) * right``, ``right`` the unit right of ``heading``)
    leaves ``k`` less than ``obstacle_margin`` [m] to the obstacles (``obstacles.distance``)
    and the left-hand one leaves more."""
    pj = np.asarray(p_j, dtype=np.float64).reshape(-1, 2)
    rj = np.asarray(r_j, dtype=np.float64).reshape(-1)
    vj = np.asarray(v_j, dtype=np.float64).reshape(-1, 2)
    h = np.asarray(heading, dtype=np.float64).reshape(2)
    side = np.ones(len(pj))
    slow = np.hypot(vj[:, 0], vj[:, 1]) < 0.05
    if not slow.any():
        return side
    right = np.array([h[1], -h[0]])
    reach = (rj[slow] + float(r_k) + safety_margin)[:, None]
    pts = np.vstack([pj[slow] + reach * right, pj[slow] - reach * right])
    room = obstacles.distance(pts) - float(r_k)
    n = int(slow.sum())
    r_room, l_room = room[:n], room[n:]
    side[slow] = np.where((r_room < obstacle_margin) & (l_room > r_room), -1.0, 1.0)
    return side


def extended_pair_forces(
    p_k: ArrayLike,
    m_k: ArrayLike,
    r_k: float,
    p_j: ArrayLike,
    m_j: ArrayLike,
    r_j: ArrayLike,
    v_j: ArrayLike,
    heading: ArrayLike,
    obstacles: ObstacleField,
    *,
    rho: float,
    bounded_near_field: bool,
    no_attraction: bool,
    see_stationary: bool,
    gap_gain: float,
    gap_influence: float,
    pass_on_right: bool,
    pass_gain: float,
    safety_margin: float,
    obstacle_margin: float,
) -> FloatArray:
    """``dipole-flow``'s pair force (K, 2) [-] of each peer ``j`` on agent ``k``.

    Per peer, in this order, each when its flag is set: eq. (2)
    (:func:`dipole_pair_forces`, with ``d_min = max(r_k + r_j, 1e-3)`` when
    ``bounded_near_field``), :func:`without_attraction`, plus :func:`gap_repulsion` (``min_gap``
    0.02 m), plus :func:`pass_right` on the sides of :func:`passing_side`. ``k`` at ``p_k`` [m]
    with moment ``m_k`` [m], radius ``r_k`` [m] and unit ``heading``; the peers' positions [m],
    moments [m], radii [m] and velocities ``v_j`` [m/s]."""
    pk = np.asarray(p_k, dtype=np.float64).reshape(2)
    pj = np.asarray(p_j, dtype=np.float64).reshape(-1, 2)
    rj = np.asarray(r_j, dtype=np.float64).reshape(-1)
    d_min = np.maximum(float(r_k) + rj, 1e-3) if bounded_near_field else None
    f = dipole_pair_forces(pk, m_k, pj, m_j, rho, d_min=d_min)
    if no_attraction:
        f = without_attraction(f, pk, pj)
    if see_stationary:
        f = f + gap_repulsion(pk, r_k, pj, rj, gap_gain, gap_influence, min_gap=0.02)
    if pass_on_right:
        side = passing_side(
            pk, r_k, pj, rj, v_j, heading, obstacles, safety_margin, obstacle_margin
        )
        f = f + pass_right(f, pk, pj, heading, pass_gain, side)
    return f


def conflict_weights(
    position: FloatArray,
    v_des: FloatArray,
    radius: float,
    pos: FloatArray,
    vel: FloatArray,
    radii: FloatArray,
    horizon: float,
    clearance: float,
    near: float,
) -> FloatArray:
    """Per peer (K,) in [0, 1]: how much a collision is predicted if the agent drove ``v_des``
    [m/s] straight on and the peers kept their velocities ``vel`` [m/s] (``conflict_gate``).

    The closest approach within ``horizon`` [s]: ``t* = clamp(-d.u / |u|^2, 0, horizon)`` for
    the relative position ``d`` and velocity ``u``, miss distance ``|d + u t*|``. Weight 1 when
    the miss leaves a surface gap below ``clearance`` [m], fading linearly to 0 at twice that;
    always 1 when the surface gap now is below ``near`` [m].
    """
    d = np.asarray(position, dtype=np.float64)[None, :] - pos
    u = np.asarray(v_des, dtype=np.float64)[None, :] - vel
    uu = np.einsum("ij,ij->i", u, u)
    t = np.where(uu > 1e-12, -np.einsum("ij,ij->i", d, u) / np.maximum(uu, 1e-12), 0.0)
    t = np.clip(t, 0.0, horizon)
    miss = np.hypot(d[:, 0] + u[:, 0] * t, d[:, 1] + u[:, 1] * t) - radius - radii
    w = np.clip((2.0 * clearance - miss) / max(clearance, 1e-9), 0.0, 1.0)
    gap_now = np.hypot(d[:, 0], d[:, 1]) - radius - radii
    out: FloatArray = np.where(gap_now < near, 1.0, w)
    return out


def anticipation(
    position: FloatArray,
    v_des: FloatArray,
    radius: float,
    pos: FloatArray,
    vel: FloatArray,
    radii: FloatArray,
    heading: FloatArray,
    horizon: float,
    clearance: float,
    share: float,
    tau: float,
) -> FloatArray:
    """The velocity correction (2,) [m/s] that would take this agent's share of every predicted
    conflict out of it (``anticipate``).

    For peer j: relative position ``d = p - p_j``, velocity ``u = v_des - v_j``; closest approach
    at ``t* = -d.u / |u|^2`` (conflicts only for ``0 < t* <= horizon``), miss vector
    ``e = d + u t*``. With ``R = r + r_j + clearance``, a miss ``|e| < R`` is a conflict: moving
    by ``dv`` along ``e / |e|`` adds ``|dv| t*`` to the miss, so the correction is
    ``share (R - |e|) / max(t*, tau)`` along it (``share`` for a moving peer, which is expected to
    do the rest, 1 for one at rest). A dead-on conflict (``|e|`` ~ 0) turns to the right of
    ``heading``, the pass-on-the-right rule."""
    d = np.asarray(position, dtype=np.float64)[None, :] - pos
    u = np.asarray(v_des, dtype=np.float64)[None, :] - vel
    uu = np.einsum("ij,ij->i", u, u)
    t = np.where(uu > 1e-9, -np.einsum("ij,ij->i", d, u) / np.maximum(uu, 1e-9), 0.0)
    e = d + u * t[:, None]
    miss = np.hypot(e[:, 0], e[:, 1])
    big_r = radius + radii + clearance
    act = (t > 0.0) & (t <= horizon) & (miss < big_r)
    if not act.any():
        return np.zeros(2)
    right = np.array([heading[1], -heading[0]])
    n = np.where(miss[:, None] > 1e-3, e / np.maximum(miss, 1e-3)[:, None], right[None, :])
    still = np.hypot(vel[:, 0], vel[:, 1]) < 0.05
    k = np.where(still, 1.0, share) * (big_r - miss) / np.maximum(t, tau)
    out: FloatArray = np.sum(np.where(act[:, None], k[:, None] * n, 0.0), axis=0)
    return out
