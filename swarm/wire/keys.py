"""Every key expression of the runtime, namespaced by the world name ``<w>``.

========================================  =====================================================
``swarm/<w>/state``                       world -> all: :class:`~swarm.wire.messages.State` of
                                          every body, each tick
``swarm/<w>/state/<tile>``                reserved: per-region tiles (``State.tile`` names it);
                                          observers subscribe ``swarm/<w>/state/**``
                                          (:func:`state_wildcard`), which matches both
``swarm/<w>/cmd/<id>``                    agent -> world: :class:`~swarm.wire.messages.Command`
``swarm/<w>/spawn``                       queryable: ``SpawnRequest`` -> ``SpawnReply``
``swarm/<w>/map``                         queryable: anything -> ``MapData``
``swarm/<w>/plan/<id>``                   agent -> world: ``Plan`` (for report and plot)
``swarm/<w>/paths/<id>``                  world -> observers: the ``Plan`` it accepted, relayed
                                          (agents' samples reach only the world in a peer
                                          topology) and repeated every few seconds
``swarm/<w>/events``                      world -> all: ``Event``
``swarm/<w>/control``                     anyone -> world: ``Control`` (end the run)
``swarm/<w>/stats``                       queryable: anything -> ``Stats`` (drop counters)
``@swarm/<w>/alive/<id>``                 liveliness token of agent ``<id>``
``@swarm/<w>/world``                      liveliness token of the world
========================================  =====================================================

Liveliness keys start with ``@`` so that data wildcards (``swarm/**``) never match them.
World names and agent ids are single key chunks (:func:`check_name`).
"""

from __future__ import annotations

import re

__all__ = [
    "DEFAULT_WORLD",
    "NAME_PATTERN",
    "alive_key",
    "alive_prefix",
    "check_name",
    "cmd_key",
    "cmd_wildcard",
    "control_key",
    "events_key",
    "map_key",
    "plan_key",
    "plan_wildcard",
    "relayed_plan_key",
    "relayed_plan_wildcard",
    "spawn_key",
    "state_key",
    "state_wildcard",
    "stats_key",
    "world_alive_key",
]

DEFAULT_WORLD = "default"
"""The world name when none is given (``--name``, ``SWARM_NAME``)."""

NAME_PATTERN = re.compile(r"^[A-Za-z0-9_.\-]{1,64}$")


def check_name(kind: str, name: str) -> str:
    """Validate a world name or agent id for use as one key-expression chunk.

    Raises ``ValueError`` naming ``kind`` when ``name`` has characters other than letters,
    digits, ``_ . -`` or is longer than 64.
    """
    if not NAME_PATTERN.match(name):
        raise ValueError(f"{kind} {name!r} is not valid: use 1-64 letters, digits, '_', '.' or '-'")
    return name


def state_key(world: str) -> str:
    """Full-state broadcasts of world ``world``."""
    return f"swarm/{world}/state"


def state_wildcard(world: str) -> str:
    """Every state message of world ``world``: the full state and any per-region tile (``**``
    also matches zero chunks). Observers subscribe to this and merge by tick."""
    return f"swarm/{world}/state/**"


def cmd_key(world: str, agent_id: str) -> str:
    """Commands of one agent."""
    return f"swarm/{world}/cmd/{agent_id}"


def cmd_wildcard(world: str) -> str:
    """Commands of every agent (the world subscribes to this)."""
    return f"swarm/{world}/cmd/*"


def spawn_key(world: str) -> str:
    """The world's spawn queryable."""
    return f"swarm/{world}/spawn"


def map_key(world: str) -> str:
    """The world's map queryable."""
    return f"swarm/{world}/map"


def plan_key(world: str, agent_id: str) -> str:
    """One agent's planned path."""
    return f"swarm/{world}/plan/{agent_id}"


def plan_wildcard(world: str) -> str:
    """Every agent's planned path."""
    return f"swarm/{world}/plan/*"


def relayed_plan_key(world: str, agent_id: str) -> str:
    """One agent's planned path as the world relays it to observers."""
    return f"swarm/{world}/paths/{agent_id}"


def relayed_plan_wildcard(world: str) -> str:
    """Every relayed planned path (``swarm view`` subscribes to this)."""
    return f"swarm/{world}/paths/*"


def events_key(world: str) -> str:
    """World events."""
    return f"swarm/{world}/events"


def control_key(world: str) -> str:
    """Run control (end the run)."""
    return f"swarm/{world}/control"


def stats_key(world: str) -> str:
    """The world's statistics queryable (drop counters)."""
    return f"swarm/{world}/stats"


def alive_key(world: str, agent_id: str) -> str:
    """Liveliness token of one agent."""
    return f"@swarm/{world}/alive/{agent_id}"


def alive_prefix(world: str) -> str:
    """Liveliness key expression matching every agent of ``world``."""
    return f"@swarm/{world}/alive/*"


def world_alive_key(world: str) -> str:
    """Liveliness token of the world process."""
    return f"@swarm/{world}/world"
