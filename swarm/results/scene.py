"""A run as Foxglove messages: the topics of ``run.mcap`` and of ``swarm view --foxglove``.

:class:`FoxgloveScene` owns one set of channels on a ``foxglove.Context``; whatever sink the context
has (an MCAP file, :func:`swarm.results.stream`; a Foxglove WebSocket server, the live view) gets
the same messages. Times are *simulated* seconds since the run started, as nanoseconds
(``log_time`` and every ``timestamp``), so Foxglove plays a run back at the pace of its
simulation; the wall-clock start is in the file's ``run`` metadata.

============================  ==================  ===============================================
topic                          schema              what
============================  ==================  ===============================================
``/world/map``                 ``foxglove.Grid``   the occupancy grid (``occupied``: 0 free, 1
                                                   blocked), once at the start
``/world/bodies``              ``SceneUpdate``     one entity per agent (``id`` = agent id): a disc
                                                   of its radius coloured by status, its label
``/world/paths``               ``SceneUpdate``     entity ``path/<id>``: the planned path and goal
``/world/contacts``            ``SceneUpdate``     entity ``contact/<k>``: a red sphere where a
                                                   contact began
``/world/events``              ``foxglove.Log``    every world event (spawned, arrived, lost, ...)
============================  ==================  ===============================================

The frame is ``world`` (x, y [m] of the map, z up). ``foxglove-sdk`` is imported here only.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from swarm.core.grid import OccupancyGrid
from swarm.results.style import CONTACT_COLOUR, STATUS_COLOURS, rgba

__all__ = ["FRAME", "TOPICS", "FoxgloveScene", "nanos"]

FRAME = "world"
TOPICS = {
    "map": "/world/map",
    "bodies": "/world/bodies",
    "paths": "/world/paths",
    "contacts": "/world/contacts",
    "events": "/world/events",
}
"""The topics (see the module docstring)."""

_DISC_HEIGHT = 0.1  # [m] drawn height of a disc
_EVENT_LEVELS = {
    "collision": "Warning",
    "refused": "Warning",
    "no_path": "Warning",
    "lost": "Error",
    "failed": "Error",
}


def nanos(t: float) -> int:
    """Simulated time ``t`` [s] as integer nanoseconds (negative times clamp to 0)."""
    return max(0, round(t * 1e9))


class FoxgloveScene:
    """The channels of a run on ``context`` (a ``foxglove.Context``) and the message builders.

    Every ``t`` is simulated time [s]; positions [m, world frame]."""

    def __init__(self, context: Any) -> None:
        from foxglove import channels as ch
        from foxglove import messages as fm

        self._fm = fm
        self.context = context  # channels close when their context is collected: keep it
        self._map = ch.GridChannel(TOPICS["map"], context=context)
        self._bodies = ch.SceneUpdateChannel(TOPICS["bodies"], context=context)
        self._paths = ch.SceneUpdateChannel(TOPICS["paths"], context=context)
        self._contacts = ch.SceneUpdateChannel(TOPICS["contacts"], context=context)
        self._events = ch.LogChannel(TOPICS["events"], context=context)
        self._q = fm.Quaternion(x=0.0, y=0.0, z=0.0, w=1.0)
        self._colours = {k: fm.Color(**dict(zip("rgba", rgba(v), strict=True)))
                         for k, v in STATUS_COLOURS.items()}  # fmt: skip
        self._white = fm.Color(r=1.0, g=1.0, b=1.0, a=1.0)
        self._contact_colour = fm.Color(**dict(zip("rgba", rgba(CONTACT_COLOUR), strict=True)))
        self._contact_count = 0

    def _ts(self, t: float) -> Any:
        n = nanos(t)
        return self._fm.Timestamp(n // 1_000_000_000, n % 1_000_000_000)

    def _pose(self, x: float, y: float, z: float = 0.0) -> Any:
        fm = self._fm
        return fm.Pose(position=fm.Vector3(x=float(x), y=float(y), z=z), orientation=self._q)

    def map(self, grid: OccupancyGrid, t: float = 0.0) -> None:
        """Log the occupancy grid (cell (0, 0) at the grid's origin, rows along +y)."""
        fm = self._fm
        data = np.ascontiguousarray(grid.occupied, dtype=np.uint8).tobytes()
        msg = fm.Grid(
            timestamp=self._ts(t),
            frame_id=FRAME,
            pose=self._pose(*grid.origin),
            column_count=grid.width,
            cell_size=fm.Vector2(x=grid.resolution, y=grid.resolution),
            row_stride=grid.width,
            cell_stride=1,
            fields=[
                fm.PackedElementField(
                    name="occupied", offset=0, type=fm.PackedElementFieldNumericType.Uint8
                )
            ],
            data=data,
        )
        self._map.log(msg, log_time=nanos(t))

    def bodies(
        self,
        t: float,
        ids: Sequence[str],
        positions: NDArray[np.float64],
        radii: NDArray[np.float64],
        statuses: Sequence[str],
        *,
        labels: bool = True,
    ) -> None:
        """Log every body at ``t``: one entity per agent, a disc coloured by its status."""
        fm = self._fm
        ts = self._ts(t)
        grey = self._colours["timeout"]
        entities = []
        for k, agent_id in enumerate(ids):
            x, y = positions[k]
            d = 2.0 * float(radii[k])
            colour = self._colours.get(statuses[k], grey)
            texts = []
            if labels:
                texts = [fm.TextPrimitive(pose=self._pose(x, y, _DISC_HEIGHT + 0.05),
                                          billboard=True, font_size=12.0, scale_invariant=True,
                                          color=self._white, text=agent_id)]  # fmt: skip
            entities.append(
                fm.SceneEntity(
                    timestamp=ts,
                    frame_id=FRAME,
                    id=agent_id,
                    metadata=[fm.KeyValuePair(key="status", value=statuses[k])],
                    cylinders=[
                        fm.CylinderPrimitive(
                            pose=self._pose(x, y, _DISC_HEIGHT / 2),
                            size=fm.Vector3(x=d, y=d, z=_DISC_HEIGHT),
                            bottom_scale=1.0,
                            top_scale=1.0,
                            color=colour,
                        )
                    ],
                    texts=texts,
                )
            )
        self._bodies.log(fm.SceneUpdate(entities=entities), log_time=nanos(t))

    def path(
        self,
        t: float,
        agent_id: str,
        waypoints: NDArray[np.float64],
        goal: tuple[float, float] | None = None,
    ) -> None:
        """Log agent ``agent_id``'s planned path (and its goal, a small cube) at ``t``."""
        fm = self._fm
        colour = self._colours["running"]
        pts = [fm.Point3(x=float(x), y=float(y), z=0.01) for x, y in np.asarray(waypoints)]
        cubes = []
        if goal is not None:
            cubes = [fm.CubePrimitive(pose=self._pose(goal[0], goal[1], 0.05),
                                      size=fm.Vector3(x=0.15, y=0.15, z=0.1),
                                      color=colour)]  # fmt: skip
        entity = fm.SceneEntity(
            timestamp=self._ts(t),
            frame_id=FRAME,
            id=f"path/{agent_id}",
            lines=[
                fm.LinePrimitive(
                    type=fm.LinePrimitiveLineType.LineStrip,
                    thickness=0.04,
                    points=pts,
                    color=colour,
                )
            ],
            cubes=cubes,
        )
        self._paths.log(fm.SceneUpdate(entities=[entity]), log_time=nanos(t))

    def contact(self, t: float, x: float, y: float, kind: str) -> None:
        """Log a contact that began at ``(x, y)`` at ``t`` (``kind``: agent_agent or
        agent_obstacle); it stays in the scene."""
        fm = self._fm
        self._contact_count += 1
        entity = fm.SceneEntity(
            timestamp=self._ts(t),
            frame_id=FRAME,
            id=f"contact/{self._contact_count}",
            metadata=[fm.KeyValuePair(key="kind", value=kind)],
            spheres=[
                fm.SpherePrimitive(
                    pose=self._pose(x, y, 0.15),
                    size=fm.Vector3(x=0.2, y=0.2, z=0.2),
                    color=self._contact_colour,
                )
            ],
        )
        self._contacts.log(fm.SceneUpdate(entities=[entity]), log_time=nanos(t))

    def event(self, t: float, kind: str, agent: str = "", detail: str = "") -> None:
        """Log a world event as a ``foxglove.Log`` line (warnings and errors by kind)."""
        fm = self._fm
        level = getattr(fm.LogLevel, _EVENT_LEVELS.get(kind, "Info"))
        text = " ".join(p for p in (kind, agent, detail and f"({detail})") if p)
        msg = fm.Log(timestamp=self._ts(t), level=level, message=text, name="world")
        self._events.log(msg, log_time=nanos(t))
