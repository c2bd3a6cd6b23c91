"""``swarm router`` and client mode: world and agents as zenoh clients of a Python router on
loopback, the shared options and their environment variables, waiting for a late router."""

from __future__ import annotations

import json
import os
import signal
import socket
import threading
from pathlib import Path

import pytest
from conftest import OPEN_MAP, THREE, Procs, wait_for, write_scenario

from swarm.agent import slots
from swarm.cli import build_parser
from swarm.cli.options import ENV_VARS, zenoh_options
from swarm.core.errors import InputError
from swarm.transport.zenoh import (
    DEFAULT_ENDPOINT,
    DEFAULT_ROUTER_ENDPOINT,
    LEASE_MS,
    ZenohOptions,
    zenoh_config,
)

TIMEOUT = 120
ROOT = Path(__file__).resolve().parents[1]


def _get(conf: object, key: str) -> object:
    return json.loads(conf.get_json(key))  # type: ignore[attr-defined]


def _err(p: object) -> str:
    stderr = getattr(p, "stderr", None)
    return stderr.read() if stderr else ""


def _client(*args: str, ep: str) -> list[str]:
    return [*args, "--mode", "client", "--connect", ep]


def test_router_relays_between_client_world_and_agents(
    tmp_path: Path, procs: Procs, port: int
) -> None:
    ep = f"tcp/127.0.0.1:{port}"
    router = procs.swarm("router", "--listen", ep)
    assert router.stdout is not None
    assert router.stdout.readline().strip() == f"swarm router: listening on {ep}"
    assert router.stdout.readline().startswith("swarm router: ready")
    out = tmp_path / "run"
    world = procs.swarm(*_client("world", "--map", str(OPEN_MAP), "--resolution", "0.1",
                                 "--name", "viarouter", "--out", str(out), ep=ep))  # fmt: skip
    agents = {
        aid: procs.swarm(*_client("agent", "--id", aid, "--start", start, "--goal", goal,
                                  "--controller", "flow", "--name", "viarouter", ep=ep))
        for aid, start, goal in (("c1", "3,3", "6,3"), ("c2", "3,6", "6,6"))
    }  # fmt: skip
    for aid, p in agents.items():
        assert p.wait(TIMEOUT) == 0, (aid, _err(p))
    os.kill(world.pid, signal.SIGTERM)
    assert world.wait(TIMEOUT) == 0, _err(world)
    rep = json.loads((out / "report.json").read_text())
    status = {a["id"]: a["status"] for a in rep["agents"]}
    assert status == {"c1": "arrived", "c2": "arrived"}
    os.kill(router.pid, signal.SIGTERM)
    assert router.wait(TIMEOUT) == 0


def test_clients_wait_for_a_router_started_after_them(
    tmp_path: Path, procs: Procs, port: int
) -> None:
    """World and agent start first; a plain TCP listener on the router's port proves both are
    already knocking; then it closes and the router starts there."""
    ep = f"tcp/127.0.0.1:{port}"
    knocks: list[socket.socket] = []
    listener = socket.create_server(("127.0.0.1", port))
    listener.settimeout(0.2)

    def accept() -> None:
        while len(knocks) < 2:
            try:
                conn, _ = listener.accept()
            except TimeoutError:
                continue
            except OSError:
                return
            knocks.append(conn)

    th = threading.Thread(target=accept, daemon=True)
    th.start()
    try:
        world = procs.swarm(*_client("world", "--map", str(OPEN_MAP), "--resolution", "0.1",
                                     "--name", "late", ep=ep))  # fmt: skip
        agent = procs.swarm(*_client("agent", "--id", "early", "--start", "3,3", "--goal", "6,3",
                                     "--controller", "flow", "--name", "late", ep=ep))  # fmt: skip
        wait_for(lambda: len(knocks) >= 2, 30, "world and agent trying to reach the router")
    finally:
        listener.close()
        th.join(5)
        for conn in knocks:
            conn.close()
    assert world.poll() is None and agent.poll() is None  # still waiting, not failed
    procs.swarm("router", "--listen", ep)
    assert agent.wait(TIMEOUT) == 0, _err(agent)
    os.kill(world.pid, signal.SIGTERM)
    assert world.wait(TIMEOUT) == 0, _err(world)


def test_agent_gives_up_on_a_missing_router_with_exit_3(procs: Procs, port: int) -> None:
    p = procs.swarm(*_client("agent", "--start", "1,1", "--goal", "2,2", "--connect-timeout", "1",
                             ep=f"tcp/127.0.0.1:{port}"))  # fmt: skip
    assert p.wait(TIMEOUT) == 3
    err = _err(p)
    assert "router not reachable" in err and str(port) in err


def test_world_without_router_is_a_clear_error(procs: Procs, port: int) -> None:
    os.environ["SWARM_CONNECT_TIMEOUT"] = "1"
    try:
        p = procs.swarm(*_client("world", "--map", str(OPEN_MAP), "--resolution", "0.1",
                                 ep=f"tcp/127.0.0.1:{port}"))  # fmt: skip
    finally:
        del os.environ["SWARM_CONNECT_TIMEOUT"]
    assert p.wait(TIMEOUT) == 2
    assert "router not reachable" in _err(p)


# ---------------------------------------------------------------------- configuration


def test_client_config_waits_for_its_router_up_to_the_give_up_time() -> None:
    conf = zenoh_config(ZenohOptions(mode="client", give_up=12.5), "world")
    assert _get(conf, "mode") == "client"
    assert _get(conf, "connect/endpoints") == [DEFAULT_ENDPOINT]
    assert _get(conf, "listen/endpoints") == []
    assert _get(conf, "connect/timeout_ms") == 12500
    assert _get(conf, "connect/exit_on_failure") is True
    assert _get(conf, "scouting/multicast/enabled") is False
    assert _get(conf, "scouting/gossip/enabled") is False
    assert _get(conf, "transport/link/tx/lease") == LEASE_MS
    assert _get(conf, "transport/shared_memory/enabled") is False


def test_role_defaults() -> None:
    router = zenoh_config(ZenohOptions(), "router")
    assert _get(router, "mode") == "router"
    assert _get(router, "listen/endpoints") == [DEFAULT_ROUTER_ENDPOINT]
    world = zenoh_config(ZenohOptions(), "world")
    assert _get(world, "mode") == "peer"
    assert _get(world, "listen/endpoints") == [DEFAULT_ENDPOINT]
    agent = zenoh_config(ZenohOptions(), "agent")
    assert _get(agent, "connect/endpoints") == [DEFAULT_ENDPOINT]


def test_config_file_is_the_base(tmp_path: Path) -> None:
    conf = zenoh_config(ZenohOptions(config_file=str(ROOT / "config" / "client.json5")), "agent")
    assert _get(conf, "mode") == "client"
    assert _get(conf, "transport/shared_memory/enabled") is False
    assert _get(conf, "connect/endpoints") == ["tcp/router:7447"]
    over = ZenohOptions(config_file=str(ROOT / "config" / "client.json5"),
                        connect=("tcp/10.0.0.1:7447",))  # fmt: skip
    assert _get(zenoh_config(over, "agent"), "connect/endpoints") == ["tcp/10.0.0.1:7447"]
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(InputError, match=r"bad\.json5"):
        zenoh_config(ZenohOptions(config_file=str(bad)), "agent")


def test_environment_fills_the_shared_options(monkeypatch: pytest.MonkeyPatch) -> None:
    for var in ENV_VARS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setenv("SWARM_MODE", "client")
    monkeypatch.setenv("SWARM_CONNECT", "tcp/a:7447, tcp/b:7447")
    monkeypatch.setenv("SWARM_NAME", "fromenv")
    monkeypatch.setenv("SWARM_CONNECT_TIMEOUT", "7")
    monkeypatch.setenv("SWARM_USER", "robot")
    monkeypatch.setenv("SWARM_PASSWORD", "pw")
    args = build_parser().parse_args(["world", "--map", str(OPEN_MAP)])
    assert args.name == "fromenv"
    opts = zenoh_options(args)
    assert opts.mode == "client" and opts.connect == ("tcp/a:7447", "tcp/b:7447")
    assert opts.give_up == 7.0 and (opts.user, opts.password) == ("robot", "pw")
    conf = zenoh_config(opts, "world")
    assert _get(conf, "transport/auth/usrpwd/user") == "robot"
    # An option on the command line wins over the environment.
    argv = ["agent", "--start", "1,1", "--goal", "2,2", "--name", "x",
            "--connect", "tcp/c:1", "--connect-timeout", "3"]  # fmt: skip
    args = build_parser().parse_args(argv)
    assert args.name == "x"
    opts = zenoh_options(args)
    assert opts.connect == ("tcp/c:1",) and opts.give_up == 3.0
    monkeypatch.setenv("SWARM_MODE", "hub")
    with pytest.raises(InputError, match="SWARM_MODE"):
        zenoh_options(args)
    monkeypatch.setenv("SWARM_MODE", "client")
    monkeypatch.delenv("SWARM_PASSWORD")
    with pytest.raises(InputError, match="SWARM_PASSWORD"):
        zenoh_options(args)


def test_every_env_var_is_documented() -> None:
    text = (ROOT / "docs" / "deploy.md").read_text()
    missing = [v for v in (*ENV_VARS, *slots.ENV_VARS) if v not in text]
    assert not missing, f"docs/deploy.md does not mention {missing}"


# ---------------------------------------------------------------------- scenario slots


def test_identical_replicas_claim_distinct_slots(tmp_path: Path, procs: Procs, port: int) -> None:
    """Three processes with the same command line and environment (a scaled compose service)
    each claim their own agent of the scenario; a lockstep world runs them all to arrival."""
    sc = write_scenario(tmp_path / "three.toml", THREE)
    ep = f"tcp/127.0.0.1:{port}"
    out = tmp_path / "run"
    procs.swarm("router", "--listen", ep)
    world = procs.swarm(*_client("world", "--scenario", str(sc), "--name", "slots",
                                 "--out", str(out), ep=ep))  # fmt: skip
    argv = _client("agent", "--scenario", str(sc), "--slot", "auto", "--name", "slots", ep=ep)
    replicas = [procs.swarm(*argv) for _ in range(3)]
    for p in replicas:
        assert p.wait(TIMEOUT) == 0, _err(p)
    assert world.wait(TIMEOUT) == 0, _err(world)
    rep = json.loads((out / "report.json").read_text())
    assert {a["id"]: a["status"] for a in rep["agents"]} == dict.fromkeys(
        ("a1", "a2", "a3"), "arrived"
    )
    assert sorted(a["pid"] for a in rep["agents"]) == sorted(p.pid for p in replicas)


def test_slot_errors(tmp_path: Path) -> None:
    from swarm.agent.slots import free_slots, pick_slot
    from swarm.scenario.loader import load_scenario

    sc = load_scenario(write_scenario(tmp_path / "three.toml", THREE))
    assert pick_slot(sc, "2").id == "a2" and pick_slot(sc, "a3").id == "a3"
    assert [a.id for a in free_slots(sc, {"a1", "a3"})] == ["a2"]
    with pytest.raises(InputError, match=r"--slot.*1\.\.3"):
        pick_slot(sc, "4")
    with pytest.raises(InputError, match=r"three\.toml"):
        pick_slot(sc, "zz")
