"""The container files agree with the code: every command, option, environment variable,
config file, scenario and port they use is one the project really has.

There is no container engine on the test machines, so the compose files are parsed (PyYAML)
and each service's command line is parsed by the real ``swarm`` parser. The helpers here
(:func:`compose`, :func:`service_argv`, :func:`service_env`) are also what the network
namespace test uses to build its command lines, so both run the same commands.
"""

from __future__ import annotations

import json
import re
import shlex
from pathlib import Path
from typing import Any

import pytest
import yaml
import zenoh

from swarm.agent import slots
from swarm.cli import build_parser
from swarm.cli.options import ENV_VARS
from swarm.scenario.loader import load_scenario
from swarm.transport.zenoh import ZENOH_PORT

ROOT = Path(__file__).resolve().parents[1]
COMPOSE_FILES = ("docker-compose.yml", "docker-compose.multihost.yml", "docker-compose.tls.yml")
APP = "/app"  # WORKDIR of the Dockerfile: the repository root inside the image
SUPPORTED_ENV = set(ENV_VARS) | set(slots.ENV_VARS)
HOST_VARIABLES = {"ROUTER_HOST"}  # interpolated by compose on the host, documented in the file
_INTERP = re.compile(r"\$\{([A-Z_][A-Z0-9_]*)(?:[:?\-][^}]*)?\}")


def compose(name: str = "docker-compose.yml") -> dict[str, Any]:
    """The parsed compose file ``name`` (YAML anchors and merge keys resolved by PyYAML)."""
    data: dict[str, Any] = yaml.safe_load((ROOT / name).read_text())
    return data


def merged_services(*names: str) -> dict[str, dict[str, Any]]:
    """Services of the compose files ``names`` merged in order, as ``compose -f a -f b`` does
    for the keys used here (mappings merge, lists and scalars are replaced)."""
    out: dict[str, dict[str, Any]] = {}
    for name in names:
        for svc, spec in compose(name)["services"].items():
            cur = out.setdefault(svc, {})
            for key, value in spec.items():
                if isinstance(value, dict) and isinstance(cur.get(key), dict):
                    cur[key] = {**cur[key], **value}
                else:
                    cur[key] = value
    return out


def dockerfile_entrypoint() -> list[str]:
    """The ``ENTRYPOINT`` of the Dockerfile (exec form)."""
    for line in (ROOT / "Dockerfile").read_text().splitlines():
        if line.startswith("ENTRYPOINT"):
            value: list[str] = json.loads(line.split(None, 1)[1])
            return value
    raise AssertionError("Dockerfile has no ENTRYPOINT")


def _as_list(value: Any) -> list[str]:
    if value is None:
        return []
    if isinstance(value, str):
        return shlex.split(value)
    return [str(v) for v in value]


def service_argv(service: dict[str, Any]) -> list[str]:
    """The full argv a container of ``service`` runs (entrypoint + command)."""
    entry = _as_list(service["entrypoint"]) if "entrypoint" in service else dockerfile_entrypoint()
    return entry + _as_list(service.get("command"))


def service_env(service: dict[str, Any]) -> dict[str, str]:
    """The ``environment`` of ``service`` as a dict of strings."""
    env = service.get("environment") or {}
    if isinstance(env, list):
        env = dict(item.split("=", 1) for item in env)
    return {str(k): str(v) for k, v in env.items()}


def parse_argv(argv: list[str]) -> Any:
    """Parse ``argv`` (``swarm ...``, the image's one entry point) with the real parser; fails
    the test naming the bad command line."""
    if argv[:1] != ["swarm"]:
        pytest.fail(f"unknown entry point in {argv}: the image runs `swarm`")
    try:
        return build_parser().parse_args(argv[1:])
    except SystemExit:
        pytest.fail(f"the swarm parser rejects {shlex.join(argv)}")


def _port(endpoint: str) -> int:
    return int(endpoint.rsplit(":", 1)[1])


ALL = [(f, s) for f in COMPOSE_FILES[:2] for s in compose(f)["services"]]


def test_dockerfile() -> None:
    text = (ROOT / "Dockerfile").read_text()
    assert re.search(r"^FROM python:3\.11-slim\b", text, re.M)
    assert dockerfile_entrypoint() == ["swarm"]
    for line in text.splitlines():
        if line.startswith("COPY "):
            for src in line.split()[1:-1]:
                assert (ROOT / src).exists(), f"Dockerfile copies {src}, which does not exist"
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert ".venv" in ignored and "swarm" not in ignored and "scenarios" not in ignored


@pytest.mark.parametrize(("name", "svc"), ALL)
def test_commands_parse_with_the_real_cli(name: str, svc: str) -> None:
    spec = compose(name)["services"][svc]
    argv = service_argv(spec)
    args = parse_argv(argv)
    if getattr(args, "scenario", None):  # the scenario is in the image, below /app
        assert load_scenario(ROOT / args.scenario).agents is not None
    if getattr(args, "zenoh_config", None):
        _check_config(args.zenoh_config)


def test_tls_override_parses() -> None:
    services = merged_services("docker-compose.yml", "docker-compose.tls.yml")
    for svc, spec in services.items():
        args = parse_argv(service_argv(spec))
        env = service_env(spec)
        if svc == "router":
            assert args.listen and args.listen[0].startswith("tls/")
            assert args.tls_cert and args.tls_key
        else:
            assert env["SWARM_CONNECT"].startswith("tls/") and env["SWARM_TLS_CA"]
        mounts = [v.split(":")[1] for v in spec.get("volumes", [])]
        used = [p for p in (args.tls_cert, args.tls_key, env.get("SWARM_TLS_CA")) if p]
        assert all(any(p.startswith(m + "/") for m in mounts) for p in used), (svc, used)


@pytest.mark.parametrize("name", COMPOSE_FILES)
def test_environment_is_what_the_code_reads(name: str) -> None:
    for svc, spec in compose(name)["services"].items():
        env = service_env(spec)
        unknown = set(env) - SUPPORTED_ENV
        assert not unknown, f"{name}: {svc} sets {unknown}, which no code reads"
        for value in env.values():
            for var in _INTERP.findall(value):
                assert var in HOST_VARIABLES, f"{name}: {svc} interpolates unknown ${{{var}}}"
        if env.get("SWARM_MODE"):
            assert env["SWARM_MODE"] == "client", f"{svc}: behind a router, use client mode"


def _check_config(path: str) -> None:
    local = ROOT / path[len(APP) + 1 :] if path.startswith(APP + "/") else ROOT / path
    assert local.is_file(), f"config file {path} does not exist in the repository"
    zenoh.Config.from_file(str(local))


def test_config_files_load() -> None:
    files = sorted((ROOT / "config").glob("*.json5"))
    assert files
    for f in files:
        conf = zenoh.Config.from_file(str(f))
        assert json.loads(conf.get_json("scouting/multicast/enabled")) is False, f
        assert json.loads(conf.get_json("transport/link/tx/lease")) == 2000, f


@pytest.mark.parametrize("name", COMPOSE_FILES[:2])
def test_ports_match_the_endpoints(name: str) -> None:
    services = compose(name)["services"]
    router = parse_argv(service_argv(services["router"]))
    port = _port(router.listen[0])
    assert port == ZENOH_PORT
    published = [str(p) for p in services["router"].get("ports", [])]
    assert f"{port}:{port}" in published, published
    for svc, spec in services.items():
        connect = service_env(spec).get("SWARM_CONNECT")
        if connect is None:
            continue
        assert _port(connect) == port, (svc, connect)
        host = connect.split("/", 1)[1].rsplit(":", 1)[0]
        assert host in services or _INTERP.fullmatch(host), f"{svc}: unknown host {host}"


def test_scaled_agents_share_one_command() -> None:
    """Replicas are identical: the agent service picks its slot itself."""
    spec = compose()["services"]["agent"]
    argv = service_argv(spec)
    args = parse_argv(argv)
    assert argv[:2] == ["swarm", "agent"] and args.slot == "auto"
    assert args.start is None and args.goal is None and args.id is None
    world = parse_argv(service_argv(compose()["services"]["world"]))
    assert args.scenario == world.scenario
    assert (
        service_env(spec)["SWARM_NAME"] == service_env(compose()["services"]["world"])["SWARM_NAME"]
    )
