"""Where the agent's own body is now: its last measured state carried forward through the
commands it has sent since (the world's actuator model), for data that arrives late; and where
its peers can be now (:func:`compensate_peers`)."""

from __future__ import annotations

import bisect
import math

import numpy as np
from numpy.typing import NDArray

from swarm.agent.parked import parked_at_rest
from swarm.core.native import twin

__all__ = ["compensate_peers", "peer_state", "predict_own"]

peer_state = twin("swarm.agent.peers_numba", "peer_state")
"""The compiled :func:`compensate_peers` the agent calls each tick, which also takes the peers'
ages from their times and counts the movers (:func:`swarm.agent.peers_numba.peer_state`)."""


def predict_own(
    position: NDArray[np.float64],
    velocity: NDArray[np.float64],
    t0: float,
    t1: float,
    commands: list[tuple[float, NDArray[np.float64]]],
    max_accel: float,
    step: float = 0.01,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where a body measured at ``position`` / ``velocity`` [m, m/s, world frame] at simulated
    time ``t0`` [s] is at ``t1``, given the ``commands`` it was sent (``(time [s], velocity
    (2,))``, oldest first): its velocity moves toward the command in force with at most
    ``max_accel`` [m/s^2] (the world's actuator model), integrated with ``step`` [s]."""
    if not t1 > t0:
        return np.array(position, dtype=np.float64), np.array(velocity, dtype=np.float64)
    # plain floats: a tick integrates a few steps, where numpy's per-call cost would dominate
    px, py = float(position[0]), float(position[1])
    vx, vy = float(velocity[0]), float(velocity[1])
    times = [c[0] for c in commands]
    t = t0
    while t < t1 - 1e-12:
        h = min(step, t1 - t)
        k = bisect.bisect_right(times, t + 1e-12) - 1
        if k >= 0:
            want = commands[k][1]
            dvx, dvy = float(want[0]) - vx, float(want[1]) - vy
            n = math.hypot(dvx, dvy)
            lim = max_accel * h
            if n > lim:
                dvx, dvy = dvx * (lim / n), dvy * (lim / n)
            nvx, nvy = vx + dvx, vy + dvy
        else:
            nvx, nvy = vx, vy
        px += 0.5 * (vx + nvx) * h
        py += 0.5 * (vy + nvy) * h
        vx, vy = nvx, nvy
        t += h
    return np.array([px, py]), np.array([vx, vy])


def compensate_peers(
    positions: NDArray[np.float64],
    velocities: NDArray[np.float64],
    radii: NDArray[np.float64],
    ages: NDArray[np.float64],
    flags: NDArray[np.uint8],
    max_accel: float,
    cap: float,
    extrapolate: bool = True,
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Where peers seen ``ages`` (K,) [s] ago can be now: ``(positions, radii)``, positions
    carried forward by their velocities (``extrapolate``; off when the controller does it
    itself), radii grown by ``max_accel age^2 / 2`` (an unknown acceleration since), at most
    ``cap`` [m]. A body that was parked and at rest (``FLAG_PARKED``, velocity exactly 0: the
    world froze it for good, ``world.physics``) does not move again: no growth. Without that, at
    400 ms of delay a robot parked on its goal grew by 0.24 m and its neighbour's goal 0.9 m
    away was out of reach (``docs/results.md``, walls at 400 ms)."""
    grow = np.minimum(0.5 * max_accel * ages**2, cap)
    grow = np.where(parked_at_rest(flags, velocities), 0.0, grow)
    pos = positions + velocities * ages[:, None] if extrapolate else positions
    return pos, radii + grow
