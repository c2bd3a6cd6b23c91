"""A test helper: every agent's command from one snapshot, the in-process two-phase step."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from swarm.control.state import AgentState, Controller, Neighbours

FloatArray = NDArray[np.float64]


def commands(
    controllers: Sequence[Controller],
    states: Sequence[AgentState],
    t: float,
) -> FloatArray:
    """All commands (N, 2) [m/s] from one snapshot (the in-process two-phase step).

    Agent ``k`` sees every other agent as a neighbour with age 0; each controller applies its
    own neighbour radius. One loop over agents, none over pairs.
    """
    if len(controllers) != len(states):
        raise ValueError(f"{len(controllers)} controllers for {len(states)} states")
    n = len(states)
    out = np.zeros((n, 2))
    if n == 0:
        return out
    ids = tuple(s.id for s in states)
    pos = np.array([s.position for s in states])
    vel = np.array([s.velocity for s in states])
    radii = np.array([s.radius for s in states])
    ages = np.zeros(n)
    for k, (ctrl, me) in enumerate(zip(controllers, states, strict=True)):
        keep = np.arange(n) != k
        peers = Neighbours(
            tuple(i for j, i in enumerate(ids) if j != k),
            pos[keep],
            vel[keep],
            radii[keep],
            ages[keep],
        )
        out[k] = ctrl.command(me, peers, t)
    return out
