"""Slot claiming (``swarm agent --slot auto``) off the happy path, deterministically: a seeded
``rng``, the in-process transport, ``observe = 0`` (one look, no wall-clock waiting), a rival
that claims the same slot at the same moment (declared together with our own token), and a
``make_agent`` factory standing in for the world's refusal. The happy path over real Zenoh is
``tests/test_agent_cli.py``."""

from __future__ import annotations

import random
from pathlib import Path
from typing import Any, cast

import numpy as np
import pytest
from conftest import write_scenario

from swarm.agent.process import AgentProcess
from swarm.agent.slots import _Observer, claim_prefix, run_slot_agent
from swarm.core.errors import EXIT_NOT_ARRIVED, EXIT_OK
from swarm.scenario.loader import load_scenario
from swarm.scenario.spec import AgentSpec, Scenario
from swarm.transport.base import Token, Transport
from swarm.transport.inproc import InProcBus, InProcTransport
from swarm.wire import keys
from swarm.wire import messages as m

W = "slots"
AGENTS = "".join(
    f'[[agents]]\nid = "s{k}"\nstart = [2.0, {2.0 + 3 * k}]\ngoal = [8.0, {2.0 + 3 * k}]\n'
    for k in range(1, 4)
)


@pytest.fixture
def three(tmp_path: Path) -> Scenario:
    return load_scenario(write_scenario(tmp_path / "three.toml", AGENTS))


class Rivalled(InProcTransport):
    """An endpoint whose every claim meets a rival claim of the same slot, declared by another
    endpoint at the same moment (neither saw the other's before claiming), with nonce
    ``rival``."""

    def __init__(self, bus: InProcBus, rival: str) -> None:
        super().__init__(bus)
        self.rival = rival
        self.other = bus.endpoint()
        self.claimed: list[str] = []

    def declare_token(self, key: str) -> Token:
        token = super().declare_token(key)
        prefix = claim_prefix(W)
        if key.startswith(prefix):
            slot = key[len(prefix) :].split("/")[0]
            self.claimed.append(slot)
            self.other.declare_token(f"{prefix}{slot}/{self.rival}")
        return token


def _claims(bus: InProcBus) -> set[str]:
    return {key for key, _owner in bus.tokens.values() if key.startswith(claim_prefix(W))}


@pytest.mark.parametrize("rival", ["0" * 16, "f" * 16], ids=["rival-smaller", "rival-larger"])
def test_a_tie_goes_to_the_smaller_nonce_and_the_loser_claims_another(
    three: Scenario, rival: str
) -> None:
    bus = InProcBus()
    tr = Rivalled(bus, rival)
    ours = "8" * 16
    got = _Observer(tr, W).claim(three, ours, random.Random(1), 0.0)
    if rival < ours:  # we lose every tie: each slot we claim, we withdraw; none is left
        assert got == ""
        assert sorted(tr.claimed) == ["s1", "s2", "s3"]  # each slot tried once, no repeat
        assert _claims(bus) == {f"{claim_prefix(W)}{s}/{rival}" for s in ("s1", "s2", "s3")}
    else:  # we win the first tie and keep that slot; our token stays declared
        assert got == tr.claimed[0] and len(tr.claimed) == 1
        assert f"{claim_prefix(W)}{got}/{ours}" in _claims(bus)


def test_the_loser_of_a_tie_gets_the_next_free_slot(three: Scenario) -> None:
    """Only the first claim is contested: the loser withdraws and gets another slot, not the
    contested one and not one already claimed before it looked."""
    bus = InProcBus()
    bus.endpoint().declare_token(f"{claim_prefix(W)}s3/{'1' * 16}")  # claimed earlier

    class Once(Rivalled):
        def declare_token(self, key: str) -> Token:
            if self.claimed:
                self.claimed.append(key[len(claim_prefix(W)) :].split("/")[0])
                return InProcTransport.declare_token(self, key)
            return super().declare_token(key)

    tr = Once(bus, "0" * 16)
    got = _Observer(tr, W).claim(three, "8" * 16, random.Random(3), 0.0)
    first = tr.claimed[0]
    assert first in ("s1", "s2")
    assert got == ({"s1", "s2"} - {first}).pop()
    assert f"{claim_prefix(W)}{first}/{'8' * 16}" not in _claims(bus)  # withdrawn


def test_no_free_slot_when_every_agent_has_a_body_or_a_claim(three: Scenario) -> None:
    bus = InProcBus()
    world = bus.endpoint()
    bus.endpoint().declare_token(f"{claim_prefix(W)}s2/{'1' * 16}")
    obs = _Observer(bus.endpoint(), W)
    n = 2
    world.publish(
        keys.state_key(W),
        m.encode(
            m.State(
                tick=1, time=0.01, ids=("s1", "s3"), positions=np.zeros((n, 2)),
                velocities=np.zeros((n, 2)), radii=np.full(n, 0.2), flags=np.ones(n, np.uint8),
            )
        ),
    )  # fmt: skip
    assert obs.claim(three, "8" * 16, random.Random(1), 0.0) == ""
    assert not any(k.endswith("8" * 16) for k in _claims(bus))  # nothing claimed


class _Refused:
    """Stands in for an agent the world refuses (or lets arrive): what ``run_agent`` reads."""

    def __init__(self, spec: AgentSpec, transport: Transport, code: int, reason: str) -> None:
        self.config = type("C", (), {"id": spec.id})()
        self.transport = transport
        self.code, self.reason = code, reason
        self.drops = type("D", (), {"total": 0, "counts": {}})()
        self.ages: list[float] = []

    def poll(self) -> int:
        return self.code

    def next_wakeup(self) -> float:
        return 0.0

    def close(self) -> None:
        self.transport.close()


def test_refused_by_the_world_then_claims_another_slot(
    three: Scenario, capsys: pytest.CaptureFixture[str]
) -> None:
    """The world refuses the first claimed id (a body with that id, started by hand): the
    agent claims another slot, never the refused one again, and runs that."""
    bus = InProcBus()
    built: list[str] = []

    def make(spec: AgentSpec, transport: Transport, _timeout: float) -> AgentProcess:
        built.append(spec.id)
        if built.count(spec.id) > 1:
            pytest.fail(f"claimed a refused slot again: {built}")
        if len(built) == 1:
            why = f"spawn refused: agent id {spec.id!r} is already in the world"
            return cast(AgentProcess, _Refused(spec, transport, EXIT_NOT_ARRIVED, why))
        return cast(AgentProcess, _Refused(spec, transport, EXIT_OK, ""))

    code = run_slot_agent(
        three, "auto", bus.endpoint, world=W, observe=0.0, rng=random.Random(5), make_agent=make
    )
    assert code == EXIT_OK
    assert len(built) == 2 and built[0] != built[1], built
    assert f"swarm agent {built[1]}: arrived" in capsys.readouterr().out


def test_another_failure_is_not_retried(three: Scenario) -> None:
    """Only the 'already in the world' refusal makes it claim again; any other failure of the
    slot's agent is its exit status."""
    bus = InProcBus()
    built: list[Any] = []

    def make(spec: AgentSpec, transport: Transport, _timeout: float) -> AgentProcess:
        built.append(spec.id)
        return cast(AgentProcess, _Refused(spec, transport, 3, "no path to the goal"))

    code = run_slot_agent(
        three, "auto", bus.endpoint, world=W, observe=0.0, rng=random.Random(5), make_agent=make
    )
    assert code == 3 and len(built) == 1


def test_every_slot_refused_ends_with_no_free_slot(three: Scenario) -> None:
    bus = InProcBus()
    built: list[str] = []

    def make(spec: AgentSpec, transport: Transport, _timeout: float) -> AgentProcess:
        built.append(spec.id)
        if len(built) > 3:
            pytest.fail(f"claimed again after every slot was refused: {built}")
        why = f"spawn refused: agent id {spec.id!r} was already used in this run"
        return cast(AgentProcess, _Refused(spec, transport, EXIT_NOT_ARRIVED, why))

    code = run_slot_agent(
        three, "auto", bus.endpoint, world=W, observe=0.0, rng=random.Random(2), make_agent=make
    )
    assert code == EXIT_NOT_ARRIVED
    assert sorted(built) == ["s1", "s2", "s3"]  # each tried once
