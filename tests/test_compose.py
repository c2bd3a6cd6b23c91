"""The container files agree with the code: every command, option, environment variable,
config file, scenario and port they use is one the project really has.

No container engine is needed here: the compose files are parsed (PyYAML) and each service's
command line is parsed by the real ``swarm`` parser (``make test-compose`` runs them for real:
tests/test_compose_up.py). The helpers here
(:func:`compose`, :func:`service_argv`, :func:`service_env`) are also what the network
namespace test uses to build its command lines, so both run the same commands.
"""

from __future__ import annotations

import fnmatch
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
COMPOSE_FILES = (
    "docker-compose.yml",
    "docker-compose.multihost.yml",
    "docker-compose.sites.yml",
    "docker-compose.tls.yml",
    "docker-compose.acl.yml",
)
OVERRIDES = ("docker-compose.sites.yml", "docker-compose.tls.yml", "docker-compose.acl.yml")
APP = "/app"  # WORKDIR of the Dockerfile: the repository root inside the image
SUPPORTED_ENV = set(ENV_VARS) | set(slots.ENV_VARS)
# Interpolated by compose on the host, documented in the files and in docs/deploy.md.
HOST_VARIABLES = {"ROUTER_HOST", "ROUTER_PORT", "SUBNET", "SUBNET_B", "SUBNET_WAN",
                  "WORLD_PASSWORD", "ROBOT_PASSWORD"}  # fmt: skip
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


def _services(name: str) -> dict[str, dict[str, Any]]:
    """The services of ``name`` as compose runs them: an override merged over the base file."""
    if name in OVERRIDES:
        return merged_services("docker-compose.yml", name)
    return compose(name)["services"]


ALL = [(f, s) for f in COMPOSE_FILES for s in _services(f)]


def test_dockerfile() -> None:
    """One Dockerfile for both: the base is ARG BASE (python:3.11-slim by default), the
    wheelhouse is docker/wheels/ (a folder in the repository, empty but for its README)."""
    text = (ROOT / "Dockerfile").read_text()
    assert re.search(r"^ARG BASE=python:3\.11-slim$", text, re.M)
    assert re.findall(r"^FROM (\S+)", text, re.M) == ["${BASE}", "${BASE}"]
    assert dockerfile_entrypoint() == ["swarm"]
    for line in text.splitlines():
        if line.startswith("COPY ") and "--from" not in line:
            for src in line.split()[1:-1]:
                assert (ROOT / src).exists(), f"Dockerfile copies {src}, which does not exist"
    assert (ROOT / "docker" / "wheels" / "README.md").is_file()
    lines = (ROOT / ".dockerignore").read_text().splitlines()
    ignored = [x.strip() for x in lines if x.strip() and not x.startswith("#")]
    assert ".venv" in ignored and "swarm" not in ignored and "scenarios" not in ignored
    wheel = "docker/wheels/numpy-2.0-cp311-cp311-linux_x86_64.whl"
    assert not any(fnmatch.fnmatch(wheel, i) or i.rstrip("/") in ("docker", "docker/wheels")
                   for i in ignored)  # fmt: skip


@pytest.mark.parametrize(("name", "svc"), ALL)
def test_commands_parse_with_the_real_cli(name: str, svc: str) -> None:
    spec = _services(name)[svc]
    argv = service_argv(spec)
    args = parse_argv(argv)
    if getattr(args, "scenario", None):  # the scenario is in the image, below /app
        assert load_scenario(ROOT / args.scenario).agents is not None
    if getattr(args, "zenoh_config", None):
        _check_config(args.zenoh_config)
    assert spec.get("image") == "dipole-swarm:latest", f"{name}: {svc} runs another image"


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


@pytest.mark.parametrize("name", ["docker-compose.yml", "docker-compose.sites.yml"])
def test_ports_match_the_endpoints(name: str) -> None:
    services = _services(name)
    router = parse_argv(service_argv(services["router"]))
    port = _port(router.listen[0])
    assert port == ZENOH_PORT
    published = [str(p) for p in services["router"].get("ports", [])]
    assert published == ["${ROUTER_PORT:-7447}:7447"], published
    for svc, spec in services.items():
        connect = service_env(spec).get("SWARM_CONNECT")
        if connect is None:
            continue
        assert _port(connect) == port, (svc, connect)
        host = connect.split("/", 1)[1].rsplit(":", 1)[0]
        assert host in services, f"{svc}: unknown host {host}"


def test_other_hosts_reach_host_a_at_its_published_port() -> None:
    (agent,) = compose("docker-compose.multihost.yml")["services"].values()
    assert service_env(agent)["SWARM_CONNECT"] == (
        "tcp/${ROUTER_HOST:?set ROUTER_HOST to host A's address}:${ROUTER_PORT:-7447}"
    )
    world = compose()["services"]["world"]
    assert service_env(agent)["SWARM_NAME"] == service_env(world)["SWARM_NAME"]
    assert parse_argv(service_argv(agent)).scenario == parse_argv(service_argv(world)).scenario


@pytest.mark.parametrize("name", COMPOSE_FILES)
def test_networks_stay_in_the_benchmark_range(name: str) -> None:
    """Every network a file defines has a subnet inside 198.18.0.0/15 (RFC 2544)."""
    import ipaddress

    bench = ipaddress.ip_network("198.18.0.0/15")
    for net, spec in (compose(name).get("networks") or {}).items():
        (conf,) = spec["ipam"]["config"]
        default = re.fullmatch(r"\$\{[A-Z_]+:-([0-9./]+)\}", conf["subnet"])
        assert default, f"{name}: network {net} has no subnet with a default"
        assert ipaddress.ip_network(default.group(1)).subnet_of(bench), (name, net)


def test_deploy_doc_shows_the_acl_file_and_commands_that_exist() -> None:
    """docs/deploy.md shows config/router-acl.json5 as it is, and its tested blocks name
    only compose files and services the repository has."""
    from compose_lab import DEPLOY, doc_blocks

    text = DEPLOY.read_text()
    shown = re.search(r"<!-- file: config/router-acl.json5 -->\n```json5\n(.*?)```", text, re.S)
    assert shown and shown.group(1) == (ROOT / "config" / "router-acl.json5").read_text()
    blocks = doc_blocks()
    assert {"one-host", "host-a", "host-b", "two-sites", "tls", "acl"} <= set(blocks)
    for name, block in blocks.items():
        for line in block.splitlines():
            if line.startswith("docker compose"):
                files = re.findall(r"-f (\S+)", line) or ["docker-compose.yml"]
                assert all((ROOT / f).is_file() for f in files), (name, files)
                services: dict[str, Any] = {}
                for f in files:
                    services.update(compose(f)["services"])
                for scale in re.findall(r"--scale (\S+)=", line):
                    assert scale in services, (name, scale)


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
