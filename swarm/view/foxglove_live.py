"""``swarm view --foxglove``: the live picture also on a Foxglove WebSocket server.

The same topics as ``run.mcap`` (:mod:`swarm.results.scene`), fed from the view's
:class:`~swarm.view.model.LiveModel`: bodies at the view's frame rate, events and paths as they
arrive, the map and every path again every few seconds (a Foxglove client that connects later
gets them). In the Foxglove app: *Open connection* -> *Foxglove WebSocket* ->
``ws://127.0.0.1:8766``. ``foxglove-sdk`` is imported only when this is used.
"""

from __future__ import annotations

import time
from typing import Any

import numpy as np

from swarm.view.model import LiveModel

__all__ = ["FoxgloveLive"]

_REPEAT = 5.0  # [s, wall] between repeats of the map and the paths


class FoxgloveLive:
    """A Foxglove WebSocket server on ``host:port`` showing ``model``."""

    def __init__(self, model: LiveModel, host: str, port: int) -> None:
        import foxglove

        from swarm.results.scene import FoxgloveScene

        self.model = model
        self.context = foxglove.Context()
        self.server: Any = foxglove.start_server(
            name=f"swarm {model.world}", host=host, port=port, context=self.context
        )
        self.scene = FoxgloveScene(self.context)
        self.port = int(self.server.port)
        self._event_seq = 0
        self._paths_version = -1
        self._repeat_at = 0.0

    def update(self) -> None:
        """Log what changed in the model since the last call."""
        model, scene = self.model, self.scene
        t = model.time
        now = time.monotonic()
        repeat = now >= self._repeat_at
        if repeat:
            self._repeat_at = now + _REPEAT
            if model.grid is not None:
                scene.map(model.grid, t)
        if repeat or model.paths_version != self._paths_version:
            self._paths_version = model.paths_version
            for agent_id, pts in model.paths.items():
                goal = model.goals.get(agent_id)
                g = (goal[0], goal[1]) if goal else None
                scene.path(t, agent_id, np.asarray(pts, dtype=np.float64), g)
        for seq, te, kind, agent, detail in model.events:
            if seq > self._event_seq:
                scene.event(te, kind, agent, detail)
                self._event_seq = seq
        if model.bodies:
            ids = list(model.bodies)
            bodies = [model.bodies[i] for i in ids]
            pos = np.array([[b.x, b.y] for b in bodies], dtype=np.float64)
            radii = np.array([b.r for b in bodies], dtype=np.float64)
            statuses = [model.status.get(i, "running") for i in ids]
            scene.bodies(t, ids, pos, radii, statuses)

    def close(self) -> None:
        """Stop the server."""
        self.server.stop()
