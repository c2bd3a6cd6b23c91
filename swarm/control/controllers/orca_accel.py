"""The fair ORCA baseline under bounded acceleration: ``"orca-accel"``.

RVO2's guarantee assumes that a robot has its new velocity within one step; the World's
actuator changes a velocity by at most ``a_max`` = 3 m/s^2, so plain ORCA's half-planes are
violated while a robot is still turning. ``orca-accel`` follows the *tracking-error* construction
of NH-ORCA (J. Alonso-Mora, A. Breitenmoser, M. Rufli, P. Beardsley, R. Siegwart, "Optimal
Reciprocal Collision Avoidance for Multiple Non-Holonomic Robots", Distributed Autonomous
Robotic Systems, Springer 2013, sec. 4): a robot that can track a holonomic velocity ``u`` with a
position error of at most ``epsilon`` runs ORCA on discs grown by ``epsilon``, with ``u``
restricted to the velocities it can track within ``epsilon``. For a double integrator with
acceleration bound ``a`` starting at velocity ``v0``, reaching ``u`` at full acceleration lags the
holonomic trajectory by ``|u - v0|^2 / (2 a)``, so the trackable set is the disc
``|u - v0| <= sqrt(2 a epsilon)``.

Per tick: the ``orca`` controller's private RVO2 simulator (radii + ``tracking_error``) gives the
ORCA half-planes of agent 0 (its obstacle lines first, then one line per neighbouring agent,
read back from RVO2); the command is the velocity closest to the preferred one that satisfies
the obstacle lines, the trackable disc (a 16-gon inscribed in it) and the speed limit (a 16-gon
circumscribing it, then clipped) as hard constraints and the agent lines as soft ones (the exact
2-D QP of :mod:`swarm.control.safety`; with no feasible point, the candidate of least worst
violation of the agent lines, as RVO2's own ``linearProgram3`` falls back to).
"""

from __future__ import annotations

import math
from typing import ClassVar

import numpy as np

from swarm.control.controllers.orca import OrcaController
from swarm.control.params import FlowParams, OrcaAccelParams
from swarm.control.safety_numba import half_plane_qp_kernel
from swarm.control.state import AgentState, FloatArray, Neighbours, PathLike
from swarm.core.grid import OccupancyGrid

__all__ = ["OrcaAccelController", "orca_half_planes", "trackable_speed_change"]

_SIDES = 16
_ANG = np.arange(_SIDES) * (2.0 * math.pi / _SIDES)
_POLY = np.column_stack([np.cos(_ANG), np.sin(_ANG)])


def trackable_speed_change(tracking_error: float, max_accel: float) -> float:
    """The largest velocity change [m/s] a robot with acceleration bound ``max_accel`` [m/s^2]
    tracks within ``tracking_error`` [m] of the holonomic trajectory: ``sqrt(2 a eps)``."""
    return math.sqrt(2.0 * max_accel * tracking_error)


def orca_half_planes(sim: object, agent: int = 0) -> tuple[FloatArray, FloatArray, int]:
    """Agent ``agent``'s ORCA lines after a ``do_step`` of the RVO2 simulator ``sim`` as
    half-planes ``n . v <= b``: normals (K, 2), bounds (K,), and how many of them (the first
    ones) are obstacle lines. RVO2's line (direction ``d``, point ``p``) admits the velocities
    left of ``d`` through ``p``: ``n = (d_y, -d_x)``, ``b = n . p`` (``d`` renormalised in double
    precision)."""
    k = int(sim.get_agent_num_orca_lines(agent))  # type: ignore[attr-defined]
    n_agents = int(sim.get_agent_num_agent_neighbors(agent))  # type: ignore[attr-defined]
    normals = np.empty((k, 2))
    bounds = np.empty(k)
    for i in range(k):
        (dx, dy), (px, py) = sim.get_agent_orca_line(agent, i)  # type: ignore[attr-defined]
        norm = math.hypot(dx, dy)  # float32 in RVO2: renormalised, or a projection onto the
        dx, dy = dx / norm, dy / norm  # line misses it by ~1e-7 and counts as infeasible
        normals[i] = (dy, -dx)
        bounds[i] = dy * px - dx * py
    return normals, bounds, k - n_agents


class OrcaAccelController(OrcaController):
    """``"orca-accel"``: ORCA with the acceleration bound as a velocity constraint (module
    docstring)."""

    name: str = "orca-accel"
    params_type: ClassVar[type[FlowParams]] = OrcaAccelParams
    params: OrcaAccelParams

    def __init__(
        self, path: PathLike, grid: OccupancyGrid, params: FlowParams | None = None
    ) -> None:
        p = params if params is not None else OrcaAccelParams()
        if not isinstance(p, OrcaAccelParams):
            raise TypeError(f"orca-accel needs OrcaAccelParams, got {type(params)}")
        super().__init__(path, grid, p)

    @property
    def margin(self) -> float:
        """[m] ``radius_margin + tracking_error`` (NH-ORCA's grown discs)."""
        return self.params.radius_margin + self.params.tracking_error

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        """Velocity command (2,) [m/s, world frame] (module docstring)."""
        if self.arrived(me):
            return np.zeros(2)
        p = self.params
        self._load_sim(me, peers)
        sim = self._sim
        sim.do_step()
        normals, bounds, n_obst = orca_half_planes(sim)
        dv = trackable_speed_change(p.tracking_error, p.max_accel) * math.cos(math.pi / _SIDES)
        v0 = np.asarray(me.velocity, dtype=np.float64)
        window = _POLY @ v0 + dv
        speed = np.full(_SIDES, me.max_speed)
        n = np.ascontiguousarray(np.vstack([normals, _POLY, _POLY]))
        b = np.concatenate([bounds, window, speed])
        hard = np.ones(len(b), dtype=np.bool_)
        hard[n_obst : len(bounds)] = False
        pref = self._pref
        vx, vy = half_plane_qp_kernel(float(pref[0]), float(pref[1]), n, b, hard)
        out = np.array([vx, vy])
        s = float(np.hypot(vx, vy))
        if s > me.max_speed:
            out *= me.max_speed / s
        if not np.all(np.isfinite(out)):
            return np.zeros(2)
        return out
