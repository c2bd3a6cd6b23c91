"""The one neighbour selection and the one default neighbour radius.

Every controller that reacts to other agents picks them with :func:`select_neighbours` (or its array
form :func:`near_arrays`) and its own ``neighbour_radius`` parameter, whose default is
:data:`~swarm.control.params.DEFAULT_NEIGHBOUR_RADIUS`. The world advertises the same value in its
spawn reply (what an agent needs to receive around itself); the agent passes every fresh peer it
knows to its controller and lets the controller choose. The compiled selection is
:func:`swarm.control.neighbours_numba.select_peers` (through :mod:`swarm.control.kernels`).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from swarm.control.kernels import select_peers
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
    return select_peers(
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
