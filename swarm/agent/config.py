"""An agent's configuration: who it is, where it goes, and how it meets faults."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from swarm.scenario.spec import AgentSpec
from swarm.wire import keys

__all__ = ["AgentConfig"]


@dataclass(frozen=True)
class AgentConfig:
    """One agent. Positions [m, world frame]; ``radius`` [m]; ``max_speed`` [m/s];
    ``controller`` empty = the world's (scenario's) choice, else this one; timeouts [s, wall].

    Fault handling (see ``docs/runtime.md``): ``compensation`` predicts the agent itself and its
    peers forward by the age of their data and grows the peers' radii with that age (realtime
    only: in lockstep the world waits, data is never stale); ``stop_age`` [s, simulated]: data
    older than this makes the agent command zero; ``peer_timeout`` [s]: a peer not heard from
    for this long is dropped; ``max_accel`` [m/s^2] bounds how far a peer can deviate from its
    prediction (radius growth ``max_accel * age^2 / 2``, at most ``uncertainty_cap`` [m]).
    ``world_timeout``: no state for this long means the world is gone even though its token is
    still there (the token vanishing means it at once); the agent then waits for a world of the
    same name, re-spawns at its last known position, and gives up after ``world_gone_timeout``
    (exit 3 "world gone").

    State tiles (:mod:`swarm.agent.tiles`): the agent receives every tile within its
    controller's neighbour radius plus ``tile_margin`` [m] (room for the age of the data: its
    own and its peers' motion, 2 m = two bodies at 1 m/s for ``stop_age``), lets a tile go
    beyond ``tile_hysteresis`` [m] more, and in realtime waits at most ``tile_wait`` [s, wall]
    for the rest of a tick.
    """

    id: str
    start: tuple[float, float]
    goal: tuple[float, float]
    radius: float = 0.3
    max_speed: float = 1.0
    controller: str = ""
    params: dict[str, float] = field(default_factory=dict)
    world: str = keys.DEFAULT_WORLD
    pid: int | None = None
    connect_timeout: float = 30.0
    spawn_timeout: float = 90.0
    world_timeout: float = 10.0
    world_gone_timeout: float = 30.0
    ack_timeout: float = 3.0
    compensation: bool = True
    stop_age: float = 1.0
    peer_timeout: float = 3.0
    max_accel: float = 3.0
    uncertainty_cap: float = 1.0
    tile_margin: float = 2.0
    tile_hysteresis: float = 1.0
    tile_wait: float = 0.01

    @classmethod
    def from_spec(cls, spec: AgentSpec, *, world: str, **options: Any) -> AgentConfig:
        """The agent of a scenario's ``spec`` in world ``world``; ``options`` set any other
        field (its controller is the world's unless ``controller`` is given)."""
        return cls(
            id=spec.id,
            start=spec.start,
            goal=spec.goal,
            radius=spec.radius,
            max_speed=spec.max_speed,
            world=world,
            **options,
        )
