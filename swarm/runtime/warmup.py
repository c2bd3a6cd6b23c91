"""Fill numba's on-disk cache before many agent processes start at once.

The planner and the controllers run compiled numba kernels (``cache=True``). The first process
after an install compiles them (a few seconds) and writes the cache; every later process loads
it. Without a warm-up, N agent processes started together would each compile the same kernels
on a cold cache. ``swarm run`` and ``make .venv`` call :func:`warm_caches` once, up front.
"""

from __future__ import annotations

import logging
import time

import numpy as np

__all__ = ["warm_caches"]


def warm_caches(controller: str = "dipole-flow") -> float:
    """Plan one tiny query and compute one command with ``controller``, so that every numba
    kernel they use is compiled and cached. Returns the time taken [s]. Never raises: a failure
    here only costs the agents their own compile, so it is reported on stderr and ignored."""
    t0 = time.perf_counter()
    try:
        from swarm.control.registry import make_controller
        from swarm.control.state import AgentState, Neighbours
        from swarm.core.grid import OccupancyGrid
        from swarm.planning.thetastar import plan

        occ = np.zeros((40, 40), dtype=bool)
        occ[10:30, 18:22] = True
        grid = OccupancyGrid(occ, 0.25, (0.0, 0.0), "<warm-up>")
        path = plan(grid, (1.0, 5.0), (9.0, 5.0), radius=0.3)
        ctrl = make_controller(controller, path=path, grid=grid)
        me = AgentState(
            "w1", np.array([1.0, 5.0]), np.array([0.5, 0.0]), 0.3, 1.0, np.array([9.0, 5.0])
        )
        peers = Neighbours(
            ("w2",),
            np.array([[2.5, 5.2]]),
            np.array([[-0.5, 0.0]]),
            np.array([0.3]),
            np.array([0.0]),
        )
        ctrl.command(me, peers, 0.0)
    except Exception as exc:  # a warm-up must never stop a run
        logging.getLogger(__name__).warning("numba warm-up skipped: %s", exc)
    return time.perf_counter() - t0


if __name__ == "__main__":
    print(f"numba caches warm ({warm_caches():.1f} s)")
