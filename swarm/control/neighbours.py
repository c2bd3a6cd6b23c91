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
    _idx, pos, vel, radii, ages = _pick(me, peers, radius, extrapolate)
    return pos, vel, radii, ages


def select_neighbours(
    me: AgentState, peers: Neighbours, radius: float, *, extrapolate: bool
) -> Neighbours:
    """:func:`near_arrays` as :class:`~swarm.control.state.Neighbours` (ids and ages kept)."""
    if len(peers) == 0:
        return peers
    idx, pos, vel, radii, _ages = _pick(me, peers, radius, extrapolate)
    return Neighbours(tuple(peers.ids[i] for i in idx), pos, vel, radii, peers.ages[idx])


def _pick(
    me: AgentState, peers: Neighbours, radius: float, extrapolate: bool
) -> tuple[NDArray[np.int64], FloatArray, FloatArray, FloatArray, FloatArray]:
    ids = peers.ids
    own = np.array([i == me.id for i in ids], dtype=np.bool_) if me.id in ids else _none(len(ids))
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


_NONE: dict[int, NDArray[np.bool_]] = {}


def _none(k: int) -> NDArray[np.bool_]:
    """``k`` falses, read-only (an agent passes its peers without itself: no mask to build)."""
    out = _NONE.get(k)
    if out is None:
        out = np.zeros(k, dtype=np.bool_)
        out.setflags(write=False)
        if len(_NONE) < 256:
            _NONE[k] = out
    return out
