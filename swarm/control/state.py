"""What a controller sees: the agent's own state, its neighbours, its path.

All positions [m, world frame], velocities [m/s, world frame]. The types are frozen and their
arrays read-only, so a controller cannot change what the runtime hands it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["AgentState", "Controller", "FloatArray", "Neighbours", "PathLike"]

FloatArray = NDArray[np.float64]


def _vec2(value: ArrayLike, what: str) -> FloatArray:
    arr = np.array(value, dtype=np.float64).reshape(-1)
    if arr.shape != (2,):
        raise ValueError(f"{what} must be a 2-vector, got shape {np.shape(value)}")
    arr.setflags(write=False)
    return arr


@dataclass(frozen=True, eq=False)
class AgentState:
    """What an agent knows about itself at one instant.

    Attributes:
        id: the agent's id.
        position: (2,) [m, world frame].
        velocity: (2,) measured velocity [m/s, world frame].
        radius: disc radius [m].
        max_speed: largest speed it may command [m/s].
        goal: (2,) goal position [m, world frame].
        age: how old the measurement this state is predicted from is [s] (0 = measured now;
            the agent predicts its position over it, the controller may allow for the error).
    """

    id: str
    position: FloatArray
    velocity: FloatArray
    radius: float
    max_speed: float
    goal: FloatArray
    age: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "position", _vec2(self.position, "position"))
        object.__setattr__(self, "velocity", _vec2(self.velocity, "velocity"))
        object.__setattr__(self, "goal", _vec2(self.goal, "goal"))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "max_speed", float(self.max_speed))
        object.__setattr__(self, "age", max(float(self.age), 0.0))

    @property
    def distance_to_goal(self) -> float:
        """``|goal - position|`` [m]."""
        g, p = self.goal, self.position
        return math.hypot(float(g[0]) - float(p[0]), float(g[1]) - float(p[1]))


@dataclass(frozen=True, eq=False)
class Neighbours:
    """The latest known state of the other agents (K of them, K may be 0).

    Attributes:
        ids: their ids.
        positions: (K, 2) [m, world frame].
        velocities: (K, 2) [m/s, world frame].
        radii: (K,) [m].
        ages: (K,) how old each peer's data is [s] (0 = measured now).
    """

    ids: tuple[str, ...]
    positions: FloatArray
    velocities: FloatArray
    radii: FloatArray
    ages: FloatArray

    def __post_init__(self) -> None:
        k = len(self.ids)
        object.__setattr__(self, "ids", tuple(self.ids))
        for name, shape in (
            ("positions", (k, 2)),
            ("velocities", (k, 2)),
            ("radii", (k,)),
            ("ages", (k,)),
        ):
            arr = np.array(getattr(self, name), dtype=np.float64).reshape(shape)
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)

    def __len__(self) -> int:
        return len(self.ids)

    @classmethod
    def empty(cls) -> Neighbours:
        """No neighbours."""
        return cls((), np.zeros((0, 2)), np.zeros((0, 2)), np.zeros(0), np.zeros(0))

    def select(self, keep: NDArray[np.bool_]) -> Neighbours:
        """The neighbours where ``keep`` (K,) is true."""
        idx = np.flatnonzero(keep)
        return Neighbours(
            tuple(self.ids[i] for i in idx),
            self.positions[idx],
            self.velocities[idx],
            self.radii[idx],
            self.ages[idx],
        )


class PathLike(Protocol):
    """Anything with ``.waypoints`` (K, 2) [m, world frame], e.g.
    :class:`swarm.planning.thetastar.PlannedPath`."""

    @property
    def waypoints(self) -> NDArray[np.float64]: ...


class Controller(Protocol):
    """Turns one snapshot into a velocity command. One instance per agent (it may keep state,
    e.g. progress along its path)."""

    name: str

    @property
    def neighbour_radius(self) -> float:
        """Peers farther than this [m, centre to centre] do not affect the command (0 for a
        controller that ignores its peers): what an agent needs to receive around itself."""
        ...

    def command(self, me: AgentState, peers: Neighbours, t: float) -> FloatArray:
        """Velocity command (2,) [m/s, world frame] at simulated time ``t`` [s]."""
        ...

    def arrived(self, me: AgentState) -> bool:
        """Whether ``me`` is within the goal tolerance of its goal."""
        ...
