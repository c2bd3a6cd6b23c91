"""The one neighbour selection and the one default neighbour radius.

Every controller that reacts to other agents picks them with :func:`select_neighbours` (or its array
form :func:`near_arrays`) and its own ``neighbour_radius`` parameter, whose default is
:data:`~swarm.control.params.DEFAULT_NEIGHBOUR_RADIUS`. The world advertises the same value in its
spawn reply (what an agent needs to receive around itself); the agent passes every fresh peer it
knows to its controller and lets the controller choose.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from numpy.typing import NDArray

from swarm.control.state import AgentState, FloatArray, Neighbours

__all__ = ["near_arrays", "select_neighbours"]


def near_arrays(
    me: AgentState, peers: Neighbours, radius: float, *, extrapolate: bool
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """The peers that act on ``me`` as fresh arrays: positions (K', 2) [m], velocities
    (K', 2) [m/s], radii (K',) [m], ages (K',) [s, >= 0].

    Kept: finite position, velocity and radius; an id other than ``me.id``; within ``radius``
    [m] of ``me.position`` after moving the peer by ``velocity * age`` when ``extrapolate`` (the
    returned positions are the moved ones). Non-finite or negative ages count as 0."""
    if len(peers) == 0:
        return np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0)
    idx, pos = _pick(me, peers, radius, extrapolate)
    ages = peers.ages[idx]
    ages = np.where(np.isfinite(ages), np.maximum(ages, 0.0), 0.0)
    return pos, peers.velocities[idx], peers.radii[idx], ages


def select_neighbours(
    me: AgentState, peers: Neighbours, radius: float, *, extrapolate: bool
) -> Neighbours:
    """:func:`near_arrays` as :class:`~swarm.control.state.Neighbours` (ids and ages kept)."""
    if len(peers) == 0:
        return peers
    idx, pos = _pick(me, peers, radius, extrapolate)
    return Neighbours(
        tuple(peers.ids[i] for i in idx),
        pos,
        peers.velocities[idx],
        peers.radii[idx],
        peers.ages[idx],
    )


def _pick(
    me: AgentState, peers: Neighbours, radius: float, extrapolate: bool
) -> tuple[NDArray[np.int64], FloatArray]:
    own = np.array([i == me.id for i in peers.ids], dtype=np.bool_)
    return _select(
        peers.positions,
        peers.velocities,
        peers.radii,
        peers.ages,
        own,
        float(me.position[0]),
        float(me.position[1]),
        float(radius),
        bool(extrapolate),
    )


@njit(cache=True, nogil=True)
def _select(
    pos: FloatArray,
    vel: FloatArray,
    radii: FloatArray,
    ages: FloatArray,
    own: NDArray[np.bool_],
    px: float,
    py: float,
    radius: float,
    extrapolate: bool,
) -> tuple[NDArray[np.int64], FloatArray]:
    """Indices and (extrapolated) positions (K', 2) [m] of the kept peers (see
    :func:`near_arrays`), in their input order."""
    k = pos.shape[0]
    idx = np.empty(k, dtype=np.int64)
    out = np.empty((k, 2))
    n = 0
    for j in range(k):
        if own[j]:
            continue
        if not (
            np.isfinite(pos[j, 0])
            and np.isfinite(pos[j, 1])
            and np.isfinite(vel[j, 0])
            and np.isfinite(vel[j, 1])
            and np.isfinite(radii[j])
        ):
            continue
        x, y = pos[j, 0], pos[j, 1]
        if extrapolate:
            a = ages[j] if np.isfinite(ages[j]) else 0.0
            a = max(a, 0.0)
            x += vel[j, 0] * a
            y += vel[j, 1] * a
        if np.hypot(x - px, y - py) <= radius:
            idx[n] = j
            out[n, 0] = x
            out[n, 1] = y
            n += 1
    return idx[:n], out[:n].copy()
