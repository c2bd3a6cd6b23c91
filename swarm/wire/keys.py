"""Every key expression of the runtime, namespaced by the world name ``<w>``.

========================================  =====================================================
``swarm/<w>/state``                       world -> all: :class:`~swarm.wire.messages.State` of
                                          every body, each tick (while anyone subscribes)
``swarm/<w>/state/<tx>/<ty>``             world -> agents: ``State`` of the bodies in tile
                                          ``(tx, ty)`` (:mod:`swarm.wire.tiles`), each tick
``swarm/<w>/state/**``                    everything of the state: the full key and every tile
``swarm/<w>/near/<tx>/<ty>``              world -> agents: ``State`` of the bodies in the 5 x 5
                                          neighbourhood tiles around ``(tx, ty)``
                                          (:mod:`swarm.wire.near`), each tick, for every
                                          such tile someone subscribes to
``swarm/<w>/clock``                       world -> all: ``Clock`` (tick, time, tile count)
``swarm/<w>/cmd/<id>``                    agent -> world: :class:`~swarm.wire.messages.Command`
``swarm/<w>/spawn``                       queryable: ``SpawnRequest`` -> ``SpawnReply``
``swarm/<w>/map``                         queryable: anything -> ``MapData`` (current version)
``swarm/<w>/map/changes``                 world -> all: ``MapChange`` (a diff per new version)
``swarm/<w>/edit``                        queryable: ``EditRequest`` or ``MapData`` ->
                                          ``EditReply`` (``swarm edit``)
``swarm/<w>/plan/<id>``                   agent -> world: ``Plan`` (for report and plot)
``swarm/<w>/paths/<id>``                  world -> observers: the ``Plan`` it accepted, relayed
                                          (agents' samples reach only the world in a peer
                                          topology) and repeated every few seconds
``swarm/<w>/events``                      world -> all: ``Event`` (every one, for observers)
``swarm/<w>/events/<id>``                 world -> agent ``<id>``: the events about it
``swarm/<w>/run``                         world -> agents: the run's own events (started, ended)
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
    "agent_events_key",
    "alive_key",
    "alive_prefix",
    "check_name",
    "clock_key",
    "cmd_key",
    "cmd_wildcard",
    "control_key",
    "edit_key",
    "events_key",
    "map_changes_key",
    "map_key",
    "near_key",
    "near_wildcard",
    "plan_key",
    "plan_wildcard",
    "relayed_plan_key",
    "relayed_plan_wildcard",
    "run_events_key",
    "spawn_key",
    "state_key",
    "state_tile_key",
    "state_tiles_wildcard",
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


def state_tile_key(world: str, tx: int, ty: int) -> str:
    """The state of the bodies in tile ``(tx, ty)`` of world ``world`` (:mod:`swarm.wire.tiles`)."""
    return f"swarm/{world}/state/{int(tx)}/{int(ty)}"


def state_tiles_wildcard(world: str) -> str:
    """Every state tile of ``world`` (not the full state)."""
    return f"swarm/{world}/state/*/*"


def state_wildcard(world: str) -> str:
    """Everything of the state of ``world``: the full-state key and every tile. A receiver tells
    them apart by :attr:`~swarm.wire.messages.State.tile` (``""`` = full state) and merges the
    tiles of one tick (:mod:`swarm.wire.tiles`)."""
    return f"swarm/{world}/state/**"


def near_key(world: str, tx: int, ty: int) -> str:
    """The neighbourhood message of tile ``(tx, ty)`` of ``world`` (:mod:`swarm.wire.near`)."""
    return f"swarm/{world}/near/{int(tx)}/{int(ty)}"


def near_wildcard(world: str) -> str:
    """Every neighbourhood message of ``world``."""
    return f"swarm/{world}/near/*/*"


def clock_key(world: str) -> str:
    """The world's :class:`~swarm.wire.messages.Clock`, once per tick."""
    return f"swarm/{world}/clock"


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


def map_changes_key(world: str) -> str:
    """The world's map changes (diffs with their version)."""
    return f"swarm/{world}/map/changes"


def edit_key(world: str) -> str:
    """The world's edit queryable (``swarm edit``)."""
    return f"swarm/{world}/edit"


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
    """Every world event (observers, the launcher, agent hosts)."""
    return f"swarm/{world}/events"


def agent_events_key(world: str, agent_id: str) -> str:
    """The events about agent ``agent_id`` (also on :func:`events_key`): what that agent
    listens to, so that an event is not sent to every agent of a large swarm."""
    return f"swarm/{world}/events/{agent_id}"


def run_events_key(world: str) -> str:
    """The events of the run itself, ``started`` and ``ended`` (also on :func:`events_key`)."""
    return f"swarm/{world}/run"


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
