"""The compiled kernels the controllers call, from one place.

Each name is the ahead-of-time build of its numba twin when that build is current (an agent
process then imports no numba; :mod:`swarm.core.native`), else the numba twin itself:

==============================  ==========================================
kernel                          twin module (numpy reference in its docstring)
==============================  ==========================================
``flow_at``                     :mod:`swarm.control.fields_numba`
``obstacle_repulsion_at``       :mod:`swarm.control.fields_numba`
``pair_force_sum``              :mod:`swarm.control.fields_numba`
``segment_free``                :mod:`swarm.control.fields_numba`
``conflict_weights_at``         :mod:`swarm.control.fields_numba`
``anticipation_at``             :mod:`swarm.control.fields_numba`
``obstacle_constraints_kernel`` :mod:`swarm.control.safety_numba`
``filter_velocity_kernel``      :mod:`swarm.control.safety_numba`
``select_peers``                :mod:`swarm.control.neighbours_numba`
==============================  ==========================================
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from swarm.core.native import twin

__all__ = [
    "anticipation_at",
    "conflict_weights_at",
    "filter_velocity_kernel",
    "flow_at",
    "obstacle_constraints_kernel",
    "obstacle_repulsion_at",
    "pair_force_sum",
    "segment_free",
    "select_peers",
]

if TYPE_CHECKING:
    from swarm.control.fields_numba import (
        anticipation_at,
        conflict_weights_at,
        flow_at,
        obstacle_repulsion_at,
        pair_force_sum,
        segment_free,
    )
    from swarm.control.neighbours_numba import select_peers
    from swarm.control.safety_numba import filter_velocity_kernel, obstacle_constraints_kernel
else:
    _F = "swarm.control.fields_numba"
    _S = "swarm.control.safety_numba"
    flow_at = twin(_F, "flow_at")
    conflict_weights_at = twin(_F, "conflict_weights_at")
    anticipation_at = twin(_F, "anticipation_at")
    obstacle_repulsion_at = twin(_F, "obstacle_repulsion_at")
    pair_force_sum = twin(_F, "pair_force_sum")
    segment_free = twin(_F, "segment_free")
    obstacle_constraints_kernel = twin(_S, "obstacle_constraints_kernel")
    filter_velocity_kernel = twin(_S, "filter_velocity_kernel")
    select_peers = twin("swarm.control.neighbours_numba", "select_peers")
