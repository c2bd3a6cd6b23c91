"""Non-cooperative movers (people) as the controllers see them.

The safety filter (:mod:`swarm.control.safety`) is reciprocal: for another robot it uses half
of the gap, trusting the other to brake too. A person yields to no one, so the robot must take
the whole gap *and* the person's own approach: with ``n`` the unit vector toward the mover and
``v_m`` its velocity, the robot needs ``n . v <= b(g - m) + n . v_m`` (the mover keeps its
course for the period). :func:`noncooperative_radii` encodes exactly that bound in the one
quantity every controller already takes, the peer's radius: it returns the radius for which
the reciprocal half-gap bound equals the non-cooperative one (never smaller than the mover's
own radius), so every controller (the dipole field's gap terms, the safety filter, ORCA's
radius) treats a person more conservatively than a robot, without a second code path.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from swarm.control.safety import closing_speed_bound
from swarm.control.state import AgentState

__all__ = ["as_seen_by", "inverse_bound", "noncooperative_radii"]

FloatArray = NDArray[np.float64]


def inverse_bound(bound: FloatArray, accel: float, period: FloatArray) -> FloatArray:
    """The share ``s`` [m] whose closing-speed bound is ``bound`` [m/s] (the inverse of
    :func:`~swarm.control.safety.closing_speed_bound`)."""
    at = accel * period
    mag = ((np.abs(bound) + at) ** 2 - at**2) / (2.0 * accel)
    return np.where(bound >= 0, mag, -mag)


def noncooperative_radii(
    position: FloatArray,
    radius: float,
    peer_positions: FloatArray,
    peer_velocities: FloatArray,
    peer_radii: FloatArray,
    movers: NDArray[np.bool_],
    *,
    accel: float,
    period: FloatArray,
    margin: float,
) -> FloatArray:
    """Peer radii (K,) [m] with every mover's replaced as the module docstring says.

    Args:
        position: the robot's centre (2,) [m]; ``radius`` its radius [m].
        peer_positions, peer_velocities, peer_radii: (K, 2), (K, 2), (K,) [m, m/s, m].
        movers: (K,) which peers are non-cooperative.
        accel: braking deceleration the filter assumes [m/s^2]; ``period``: (K,) or scalar
            ``T`` [s] per peer; ``margin``: the gap [m] kept to robots.
    """
    out = np.array(peer_radii, dtype=np.float64, copy=True)
    if not np.any(movers):
        return out
    rel = peer_positions - position[None, :]
    dist = np.hypot(rel[:, 0], rel[:, 1])
    k = np.flatnonzero(movers & (dist > 1e-9))
    if len(k) == 0:
        return out
    t = np.broadcast_to(np.asarray(period, dtype=np.float64), out.shape)[k]
    n = rel[k] / dist[k, None]
    gap = dist[k] - radius - out[k]
    approach = np.einsum("ij,ij->i", n, peer_velocities[k])  # < 0: the mover comes closer
    want = closing_speed_bound(gap - margin, accel, t) + approach
    share = inverse_bound(want, accel, t)  # the reciprocal half-gap that gives this bound
    out[k] = np.maximum(out[k], dist[k] - radius - margin - 2.0 * share)
    return out


def as_seen_by(
    controller: object,
    me: AgentState,
    peer_positions: FloatArray,
    peer_velocities: FloatArray,
    peer_radii: FloatArray,
    movers: list[bool],
    period: FloatArray,
) -> FloatArray:
    """:func:`noncooperative_radii` with the braking deceleration and robot margin of
    ``controller``'s parameters (``brake_accel``, ``safety_margin``; 2.0 m/s^2 and 0.05 m for a
    controller without them, e.g. ORCA) for the agent ``me``."""
    params = getattr(controller, "params", None)
    return noncooperative_radii(
        np.asarray(me.position, dtype=np.float64), me.radius, peer_positions, peer_velocities,
        peer_radii, np.asarray(movers, dtype=bool),
        accel=float(getattr(params, "brake_accel", 2.0)), period=period,
        margin=float(getattr(params, "safety_margin", 0.05)),
    )  # fmt: skip
