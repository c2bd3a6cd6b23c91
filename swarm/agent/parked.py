"""When an agent is stuck behind robots parked in its path (its own knowledge only).

A robot that arrived (or died) is parked by the world for good: braked, then frozen where it
stopped, and flagged ``FLAG_PARKED`` in every state the agent receives. If it stands in a
passage the agent's path runs through, the path is wrong and the reactive controller cannot
make up for it. :class:`ParkedWatch` notices that: no progress along the path (what is left of
it shrinks by less than ``stuck_progress`` in ``stuck_time``) while a peer parked at rest lies in
the path's corridor (closer to what is left of it than both radii plus
:data:`~swarm.agent.replan.CORRIDOR_MARGIN`, and within ``near`` of the agent). The agent then
plans again with those robots' discs as temporary obstacles
(:func:`swarm.planning.around.plan_around`, :meth:`swarm.agent.replan.PathKeeper.watch`) and
forgets a disc once its robot is seen elsewhere or moving.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.planning.around import Disc
from swarm.planning.replan import polyline_length
from swarm.wire.messages import FLAG_PARKED

__all__ = ["ParkedWatch", "parked_at_rest", "polyline_distance"]

MOVED = 0.05
"""[m] a remembered parked robot seen this far from its disc has moved."""


def parked_at_rest(flags: NDArray[np.uint8], velocities: NDArray[np.float64]) -> NDArray[np.bool_]:
    """Which bodies are parked and at rest (the world froze them: they never move again)."""
    out: NDArray[np.bool_] = (
        ((flags & FLAG_PARKED) != 0) & (velocities[:, 0] == 0.0) & (velocities[:, 1] == 0.0)
    )
    return out


def polyline_distance(
    points: NDArray[np.float64], polyline: NDArray[np.float64]
) -> NDArray[np.float64]:
    """Distance [m] from each of ``points`` (K, 2) to the polyline (M, 2) (M >= 1)."""
    p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    q = np.asarray(polyline, dtype=np.float64).reshape(-1, 2)
    if len(q) == 1:
        out1: NDArray[np.float64] = np.hypot(*(p - q[0]).T)
        return out1
    a, ab = q[:-1], np.diff(q, axis=0)
    den = np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-18)
    t = np.clip(np.einsum("kij,ij->ki", p[:, None, :] - a[None], ab) / den, 0.0, 1.0)
    foot = a[None] + t[..., None] * ab[None]
    out: NDArray[np.float64] = np.min(np.hypot(*(foot - p[:, None, :]).transpose(2, 0, 1)), axis=1)
    return out


class ParkedWatch:
    """Progress of one agent along its path, and the parked robots its plan goes around.

    Args:
        radius: the agent's [m].
        margin: corridor half-width beyond both radii [m].
        stuck_time: [s, simulated] without ``stuck_progress`` [m] of progress before it looks.
        near: only parked robots within this distance [m] of the agent count.
    """

    def __init__(
        self,
        radius: float,
        margin: float,
        *,
        stuck_time: float = 3.0,
        stuck_progress: float = 0.3,
        near: float = 3.0,
    ) -> None:
        self.radius = radius
        self.margin = margin
        self.stuck_time = stuck_time
        self.stuck_progress = stuck_progress
        self.near = near
        self.discs: dict[str, Disc] = {}  # the parked robots the current plan goes around
        self._best = math.inf
        self._best_at = 0.0

    def restart(self) -> None:
        """A new path: progress is measured afresh."""
        self._best = math.inf

    def moved(self, peers: Any) -> list[str]:
        """Forget the discs whose robot ``peers`` (ids, positions, velocities, flags) shows
        away from its disc or not parked at rest; their ids (a robot not seen is kept)."""
        if not self.discs:
            return []
        still = parked_at_rest(peers.flags, peers.velocities)
        gone = []
        for k, pid in enumerate(peers.ids):
            disc = self.discs.get(pid)
            if disc is None:
                continue
            x, y = float(peers.positions[k, 0]), float(peers.positions[k, 1])
            if not still[k] or math.hypot(x - disc[0], y - disc[1]) > MOVED:
                gone.append(pid)
                del self.discs[pid]
        return gone

    def blocking(
        self, t: float, position: tuple[float, float], rest: NDArray[np.float64], peers: Any
    ) -> dict[str, Disc]:
        """The parked robots (id -> disc) newly found in the way of an agent at ``position``
        with ``rest`` (K, 2) of its path left at time ``t`` [s], if it is stuck; else ``{}``.
        Looks once per ``stuck_time`` while stuck."""
        left = polyline_length(rest)
        if left < self._best - self.stuck_progress or self._best == math.inf:
            self._best, self._best_at = left, t
            return {}
        if t - self._best_at < self.stuck_time:
            return {}
        self._best_at = t  # a fresh window: one look per stuck_time
        if not len(peers.ids):
            return {}
        still = parked_at_rest(peers.flags, peers.velocities)
        pos = np.asarray(peers.positions, dtype=np.float64)
        d_me = np.hypot(pos[:, 0] - position[0], pos[:, 1] - position[1])
        cand = np.flatnonzero(still & (d_me <= self.near))
        if not len(cand):
            return {}
        d_path = polyline_distance(pos[cand], rest)
        found: dict[str, Disc] = {}
        for i, d in zip(cand.tolist(), d_path.tolist(), strict=True):
            pid = peers.ids[i]
            r = float(peers.radii[i])
            if pid not in self.discs and d < self.radius + r + self.margin:
                found[pid] = (float(pos[i, 0]), float(pos[i, 1]), r)
        return found
