"""``"dipole-flow-paper"``: eqs. (1)-(3) of the paper, literally (kept for comparison)."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from swarm.control.controllers.flow import FlowController
from swarm.control.dipole_field import combine, dipole_force
from swarm.control.neighbours import select_neighbours
from swarm.control.params import DipoleParams, FlowParams
from swarm.control.state import AgentState, FloatArray, Neighbours

__all__ = ["PaperDipoleFlowController"]


class PaperDipoleFlowController(FlowController):
    """``"dipole-flow-paper"``: eqs. (1)-(3) literally.

    ``m = moment_scale * v`` from the *measured* velocities, eq. (2) summed over the peers
    within ``neighbour_radius`` without any near-field bound, eq. (3) for the direction. Known
    defects (see ``docs/method.md``): a stationary robot has zero moment (neither feels nor
    exerts a force); in-line followers attract; an exactly symmetric head-on encounter gets no
    sideways force; the force grows as ``1/d^4`` at contact.
    """

    name: str = "dipole-flow-paper"
    params_type: ClassVar[type[FlowParams]] = DipoleParams
    params: DipoleParams

    @property
    def neighbour_radius(self) -> float:
        """``params.neighbour_radius`` [m]."""
        return self.params.neighbour_radius

    def _peers(self, me: AgentState, peers: Neighbours) -> Neighbours:
        """The peers that act on ``me``: other ids with finite data within
        ``neighbour_radius`` (:func:`~swarm.control.neighbours.select_neighbours`)."""
        return select_neighbours(me, peers, self.params.neighbour_radius, extrapolate=False)

    def dipole_vector(self, me: AgentState, peers: Neighbours) -> FloatArray:
        """``sum_j F_dipole(j -> me)`` (2,) [-], eq. (2)."""
        near = self._peers(me, peers)
        if len(near) == 0:
            return np.zeros(2)
        c = self.params.moment_scale
        return dipole_force(
            me.position,
            c * me.velocity,
            near.positions,
            c * near.velocities,
            self.params.rho,
        )

    def direction(self, me: AgentState, peers: Neighbours) -> FloatArray:
        """Eq. (3): ``unit(alpha unit(F_flow) + beta sum F_dipole)``."""
        p = self.params
        return combine(self.flow_vector(me), self.dipole_vector(me, peers), p.alpha, p.beta)
