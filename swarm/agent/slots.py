"""Scenario slots: which agent of a scenario an agent process drives.

``swarm agent --scenario S.toml --slot auto|N|ID`` takes its id, start and goal from one of
the scenario's agents (a "slot"). A scaled container service (``docker compose up --scale
agent=8``) starts identical replicas with identical environments, so no replica can be told
its slot; with ``--slot auto`` each one *claims* a free one:

1. it watches for ``observe`` seconds (1 s) which slots the other processes have claimed
   (liveliness tokens ``@swarm/<w>/claim/<slot>/<nonce>``, ``nonce`` random per process) and
   which ids already have a body (the world's state broadcast);
2. it claims one of the free slots at random by declaring its own token, watches again, and
   keeps the slot unless another process claimed the same slot meanwhile with a smaller nonce
   (both sides settle a tie the same way); otherwise it withdraws and claims another;
3. it runs that agent (its claim token lives as long as its transport). A refusal by the world
   because the id has a body already (an agent started by hand) makes it claim another slot.

Claims go through Zenoh only, not the world, so they also work while a lockstep world holds
its first tick for the scenario's agents to arrive.

``--slot N`` (1-based index into the scenario's agents, as a compose replica number) or
``--slot ID`` (an agent id) pins the slot; ``SWARM_SLOT`` gives the default. The world runs
the same scenario. This module is the claiming logic only; the command line is
``swarm/cli/agent.py``.
"""

from __future__ import annotations

import logging
import os
import random
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from swarm.core.errors import EXIT_NOT_ARRIVED, EXIT_OK, InputError
from swarm.scenario.spec import AgentSpec, Scenario
from swarm.transport.base import Transport

if TYPE_CHECKING:
    from swarm.agent.process import AgentProcess

__all__ = [
    "ENV_VARS",
    "AgentFactory",
    "claim_prefix",
    "free_slots",
    "pick_slot",
    "run_slot_agent",
]

log = logging.getLogger(__name__)

ENV_VARS: dict[str, str] = {
    "SWARM_SLOT": "scenario slot of `swarm agent --scenario`: auto, a 1-based index or an id "
    "(--slot; default auto)",
}
"""Environment variables of ``swarm agent``'s scenario slot (the Zenoh ones and ``SWARM_NAME``
are in :data:`swarm.cli.options.ENV_VARS`)."""

AgentFactory = Callable[[AgentSpec, Transport, float], "AgentProcess"]
"""Builds the agent of a claimed slot: ``(spec, transport, connect_timeout [s]) -> agent``."""

_TAKEN = "already"  # the world refuses an id in use: "already in the world" / "already used"


def _is_taken(reason: str, agent_id: str) -> bool:
    """Whether ``reason`` is the world refusing ``agent_id`` because a body has that id."""
    return reason.startswith("spawn refused") and _TAKEN in reason and repr(agent_id) in reason


def pick_slot(scenario: Scenario, slot: str) -> AgentSpec:
    """The scenario agent named by ``slot``: a 1-based index or an agent id.

    Raises :class:`InputError` naming ``--slot`` when there is no such agent."""
    agents = scenario.agents
    if slot.isdigit():
        k = int(slot)
        if 1 <= k <= len(agents):
            return agents[k - 1]
        raise InputError(
            f"slot {k} out of range",
            file=str(scenario.source),
            field="--slot",
            fix=f"use 1..{len(agents)}, an agent id or auto",
        )
    for spec in agents:
        if spec.id == slot:
            return spec
    raise InputError(
        f"no agent {slot!r} in the scenario",
        file=str(scenario.source),
        field="--slot",
        fix=f"use auto, 1..{len(agents)} or one of {', '.join(a.id for a in agents[:8])}",
    )


def free_slots(scenario: Scenario, taken: set[str]) -> list[AgentSpec]:
    """The scenario's agents whose id is not in ``taken``, in scenario order."""
    return [a for a in scenario.agents if a.id not in taken]


def claim_prefix(world: str) -> str:
    """Liveliness key prefix of the slot claims of world ``world``."""
    return f"@swarm/{world}/claim/"


class _Observer:
    """What the other replicas claimed (liveliness tokens) and what the world holds (ids in
    its state broadcast), as seen through one transport."""

    def __init__(self, transport: Transport, world: str) -> None:
        from swarm.wire import keys

        self.transport = transport
        self.world = world
        self._prefix = claim_prefix(world)
        self._claims = transport.subscribe_liveliness(self._prefix + "**", history=True)
        self._state = transport.subscribe(keys.state_key(world), capacity=4)
        self.claims: set[tuple[str, str]] = set()  # (slot id, nonce)
        self.bodies: set[str] = set()

    def watch(self, seconds: float) -> None:
        """Collect claims and bodies for ``seconds`` [s, wall]."""
        from swarm.wire import messages as m

        deadline = time.monotonic() + seconds
        while True:
            for change in self._claims.drain():
                slot, _, nonce = change.key[len(self._prefix) :].partition("/")
                (self.claims.add if change.alive else self.claims.discard)((slot, nonce))
            for item in self._state.drain():
                try:
                    msg = m.decode(item.payload)
                except m.MessageError:
                    continue
                if isinstance(msg, m.State):
                    self.bodies.update(msg.ids)
            left = deadline - time.monotonic()
            if left <= 0:
                return
            self.transport.wait(min(0.05, left))

    def claim(self, scenario: Scenario, nonce: str, rng: random.Random, watch: float) -> str:
        """Claim a free slot: returns its id, or ``""`` when none is free.

        Declares ``@swarm/<w>/claim/<slot>/<nonce>``, watches ``watch`` seconds, and keeps the
        slot only if no other replica claimed it with a smaller nonce meanwhile (claims made
        at the same moment are settled the same way on both sides)."""
        lost: set[str] = set()
        self.watch(watch)
        while True:
            taken = self.bodies | {s for s, n in self.claims if n != nonce} | lost
            free = [a.id for a in free_slots(scenario, taken)]
            if not free:
                return ""
            slot = rng.choice(free)
            token = self.transport.declare_token(f"{self._prefix}{slot}/{nonce}")
            self.watch(watch)
            rivals = sorted(n for s, n in self.claims if s == slot and n != nonce)
            if not rivals or nonce < rivals[0]:
                return slot
            token.undeclare()
            lost.add(slot)


def run_slot_agent(
    scenario: Scenario,
    slot: str,
    open_transport: Callable[[], Transport],
    *,
    world: str,
    connect_timeout: float = 30.0,
    observe: float = 1.0,
    should_stop: Callable[[], bool] = lambda: False,
    rng: random.Random | None = None,
    make_agent: AgentFactory | None = None,
) -> int:
    """Claim a slot of ``scenario`` (``auto``, an index or an id) and drive that agent until it
    is done; returns its exit status (reason on stderr when not arrived).

    ``open_transport()`` opens a fresh transport for each attempt (an agent closes its own);
    ``observe`` [s, wall] is how long each claim step watches the others; ``make_agent`` builds
    the agent of the claimed slot (default: the slot's id, start, goal, radius and max speed,
    the world's controller). It may raise
    :class:`~swarm.transport.zenoh.RouterUnreachable` from ``open_transport``."""
    from swarm.agent.process import AgentConfig, AgentProcess, run_agent

    def default_agent(spec: AgentSpec, transport: Transport, timeout: float) -> AgentProcess:
        config = AgentConfig.from_spec(spec, world=world, pid=os.getpid(), connect_timeout=timeout)
        return AgentProcess(config, transport)

    build = make_agent or default_agent
    rng = rng or random.Random(os.getpid() ^ time.time_ns())
    nonce = f"{rng.getrandbits(64):016x}"
    pinned = None if slot == "auto" else pick_slot(scenario, slot)
    refused: set[str] = set()
    started = time.monotonic()
    while True:
        transport = open_transport()
        if pinned is not None:
            spec = pinned
        else:
            observer = _Observer(transport, world)
            observer.bodies |= refused
            got = observer.claim(scenario, nonce, rng, observe)
            if not got:
                transport.close()
                log.warning(
                    "swarm agent: no free slot in %s (all %d agents taken or claimed)",
                    scenario.source,
                    len(scenario.agents),
                )
                return EXIT_NOT_ARRIVED
            spec = scenario.agent(got)
        remaining = max(1.0, connect_timeout - (time.monotonic() - started))
        log.info("swarm agent: slot %s (start %s, goal %s)", spec.id, spec.start, spec.goal)
        agent = build(spec, transport, remaining)
        code = run_agent(agent, should_stop)  # closes the transport; reason on stderr
        if code != EXIT_OK and pinned is None and _is_taken(agent.reason, agent.config.id):
            refused.add(spec.id)  # the world has that id (an agent started by hand?)
            log.warning(
                "swarm agent: slot %s refused (%s); claiming another", spec.id, agent.reason
            )
            continue
        if code == EXIT_OK:
            print(f"swarm agent {agent.config.id}: arrived", flush=True)
        return code
