"""dipole-swarm: decentralised, dependable path planning for many mobile robots.

Public API (see ``docs/contract.md``)::

    from swarm import load_map, plan, NoPathError
    grid = load_map("maps/den312d.map", resolution=1.0)
    path = plan(grid, start=(3.5, 70.5), goal=(40.5, 22.5), radius=0.0)

Heavy modules (the numba planner, zenoh, pymunk) are imported on first use, so ``import swarm``
stays cheap.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from swarm.core.grid import MapError, OccupancyGrid
    from swarm.core.maps import load_map
    from swarm.planning.thetastar import NoPathError, PlannedPath, ThetaStar, plan

    Path = PlannedPath

__all__ = [
    "MapError",
    "NoPathError",
    "OccupancyGrid",
    "Path",
    "PlannedPath",
    "ThetaStar",
    "load_map",
    "plan",
]
__version__ = "0.1.0"

_LAZY = {
    "MapError": "swarm.core.grid",
    "OccupancyGrid": "swarm.core.grid",
    "load_map": "swarm.core.maps",
    "plan": "swarm.planning.thetastar",
    "PlannedPath": "swarm.planning.thetastar",
    "ThetaStar": "swarm.planning.thetastar",
    "NoPathError": "swarm.planning.thetastar",
}


def __getattr__(name: str) -> Any:
    if name == "Path":  # the planner's result type under its earlier name
        name = "PlannedPath"
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'swarm' has no attribute {name!r}")
    return getattr(import_module(module), name)
