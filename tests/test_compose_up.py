"""``docker compose up`` for real: the image, the compose files and docs/deploy.md's command
blocks on a real Docker engine, and faults made with real container operations.

Run by ``make test-compose`` (``docker/test-compose.sh``: installs the engine when missing,
starts it, builds the image, runs this file, tears everything down), and skipped with the
reason where no engine or image is there. Every block of docs/deploy.md marked
``<!-- test: NAME -->`` runs exactly as written (``bash -e``), with Compose v2 where it is
available (v1 otherwise: the same commands spelled ``docker-compose``); the fault runs use
Compose v1, so that both versions start real runs. Each project has its own name, published
port and subnets in 198.19.0.0/16 and is removed by its labels at the end of its test.
"""

from __future__ import annotations

import json
import os
import secrets
import shutil
import stat
import time
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from compose_lab import (
    ROOT,
    Project,
    Subnets,
    Watcher,
    compose_clis,
    doc_blocks,
    docker,
    engine_reason,
    free_port,
    gateway,
    wait_until,
)

from swarm.transport.zenoh import ZenohOptions, open_transport
from swarm.wire import keys
from swarm.wire import messages as m

pytestmark = pytest.mark.compose

RUN_TIMEOUT = 300  # [s] a whole compose run on a loaded 2-core machine
WORLD = "compose"  # SWARM_NAME of the compose files
LANES = [3.0, 6.0, 9.0, 12.0, 15.0, 18.0]


@pytest.fixture(scope="module")
def clis() -> dict[str, list[str]]:
    reason = engine_reason()
    if reason:
        pytest.skip(reason)
    found = compose_clis()
    if not found:
        pytest.skip("neither `docker compose` nor `docker-compose` is installed")
    return found


@pytest.fixture(scope="module")
def subnets() -> Subnets:
    return Subnets()


@pytest.fixture
def projects() -> Iterator[list[Project]]:
    """Projects made by a test; each is removed at its end, whatever happened."""
    made: list[Project] = []
    try:
        yield made
    finally:
        for p in made:
            p.down()


@pytest.fixture
def watchers() -> Iterator[list[Watcher]]:
    made: list[Watcher] = []
    try:
        yield made
    finally:
        for w in made:
            w.close()


def _docs_cli(clis: dict[str, list[str]]) -> list[str]:
    return clis.get("v2") or clis["v1"]


def _name(what: str) -> str:
    """A project name of this run (``make test-compose`` removes ``PREFIX-*`` at the end)."""
    return f"{os.environ.get('DSW_PROJECT_PREFIX') or f'dsw{os.getpid()}'}-{what}"


def _scratch(tmp_path: Path) -> Path:
    """A project directory with the compose files (the image has everything else), so that the
    blocks' certs/, users.txt and runs/ land here and not in the checkout; ``runs`` made as
    section 1 makes it (the newcomer has been there)."""
    d = tmp_path / "project"
    d.mkdir()
    for f in ROOT.glob("docker-compose*.yml"):
        shutil.copy(f, d / f.name)
    (d / "runs").mkdir(mode=0o777)
    (d / "runs").chmod(0o777)  # whatever the umask
    return d


def _hostname(container: str) -> str:
    return docker("inspect", "--format", "{{.Config.Hostname}}", container).strip()


def _report(path: Path) -> dict[str, Any]:
    data: dict[str, Any] = json.loads((path / "report.json").read_text())
    return data


def _all_arrived(
    project: Project, run: Path, n: int, agents: tuple[str, ...] = ("agent",)
) -> dict[str, Any]:
    """Wait for the world to end its run, then check: every one of ``n`` agents arrived
    without contact, and ``host`` names the world's and each agent's container."""
    (world,) = project.wait_for_containers("world", 1, RUN_TIMEOUT)
    assert project.wait_exit(world, RUN_TIMEOUT) == 0, project.logs(world)
    rep = _report(run)
    assert rep["arrived"] == rep["total"] == n, rep["statuses"]
    assert rep["collisions"] == {"agent_agent": 0, "agent_obstacle": 0}
    assert rep["host"] == _hostname(world)
    hosts = {_hostname(c) for svc in agents for c in project.containers(svc)}
    assert {a["host"] for a in rep["agents"]} == hosts and len(hosts) == n
    return rep


# ------------------------------------------------------------------ docs/deploy.md, as written
def test_one_host_block(clis: dict[str, list[str]], subnets: Subnets,
                        projects: list[Project]) -> None:  # fmt: skip
    """Section 1 in the checkout: `make image`, then 8 agents arrive; runs/compose/ stays."""
    run = ROOT / "runs" / "compose"
    shutil.rmtree(run, ignore_errors=True)
    p = Project(_name("one"), _docs_cli(clis), ROOT,
                {"ROUTER_PORT": str(free_port()), "SUBNET": subnets.take()})  # fmt: skip
    projects.append(p)
    p.run_block(doc_blocks()["one-host"])
    _all_arrived(p, run, 8)


def test_two_hosts_blocks(clis: dict[str, list[str]], subnets: Subnets, projects: list[Project],
                          tmp_path: Path) -> None:  # fmt: skip
    """Section 2: host A (router + world) and host B (8 agents) as two projects on two
    networks; host B's agents reach host A's published port through the host."""
    d = _scratch(tmp_path)
    port = str(free_port())
    a = Project(_name("host-a"), _docs_cli(clis), d,
                {"ROUTER_PORT": port, "SUBNET": subnets.take()})  # fmt: skip
    sub_b = subnets.take()
    b = Project(_name("host-b"), _docs_cli(clis), d,
                {"ROUTER_PORT": port, "SUBNET": sub_b, "ROUTER_HOST": gateway(sub_b)})  # fmt: skip
    projects += [a, b]
    blocks = doc_blocks()
    a.run_block(blocks["host-a"])
    b.run_block(blocks["host-b"])
    b.wait_for_containers("agent", 8, RUN_TIMEOUT)
    (world,) = a.wait_for_containers("world", 1, RUN_TIMEOUT)
    assert a.wait_exit(world, RUN_TIMEOUT) == 0, a.logs(world)
    rep = _report(d / "runs" / "compose")
    assert rep["arrived"] == rep["total"] == 8, rep["statuses"]
    assert {x["host"] for x in rep["agents"]} == {_hostname(c) for c in b.containers("agent")}
    assert not a.containers("agent"), "host A runs no agent"


def test_two_sites_block(clis: dict[str, list[str]], subnets: Subnets, projects: list[Project],
                         tmp_path: Path) -> None:  # fmt: skip
    """Section 3: 4 agents on site A, 4 on site B behind their own router; all arrive."""
    d = _scratch(tmp_path)
    p = Project(_name("sites"), _docs_cli(clis), d,
                {"ROUTER_PORT": str(free_port()), "SUBNET": subnets.take(),
                 "SUBNET_B": subnets.take(), "SUBNET_WAN": subnets.take()})  # fmt: skip
    projects.append(p)
    p.run_block(doc_blocks()["two-sites"])
    rep = _all_arrived(p, d / "runs" / "compose", 8, ("agent", "agent-b"))
    site_b = {_hostname(c) for c in p.containers("agent-b")}
    assert len([x for x in rep["agents"] if x["host"] in site_b]) == 4


def test_tls_block(clis: dict[str, list[str]], subnets: Subnets, projects: list[Project],
                   tmp_path: Path) -> None:  # fmt: skip
    """Section 4: the certificates as the docs make them, then 8 agents over TLS arrive."""
    d = _scratch(tmp_path)
    p = Project(_name("tls"), _docs_cli(clis), d,
                {"ROUTER_PORT": str(free_port()), "SUBNET": subnets.take()})  # fmt: skip
    projects.append(p)
    p.run_block(doc_blocks()["tls"])
    _all_arrived(p, d / "runs" / "compose", 8)
    (router,) = p.containers("router")
    assert "tls/0.0.0.0:7447" in p.logs(router)


def test_acl_block(clis: dict[str, list[str]], subnets: Subnets, projects: list[Project],
                   tmp_path: Path) -> None:  # fmt: skip
    """Section 5: with access control, 8 agents arrive while a session with the robot's
    credentials keeps telling the world to end the run and the agents that it ended: nothing
    of it gets through."""
    d = _scratch(tmp_path)
    port = free_port()
    pw = {"WORLD_PASSWORD": secrets.token_hex(8), "ROBOT_PASSWORD": secrets.token_hex(8)}
    p = Project(_name("acl"), _docs_cli(clis), d,
                {"ROUTER_PORT": str(port), "SUBNET": subnets.take(), **pw})  # fmt: skip
    projects.append(p)
    block = p.run_block(doc_blocks()["acl"])
    (world,) = p.wait_for_containers("world", 1, RUN_TIMEOUT)
    spoofer = open_transport(ZenohOptions(mode="client", connect=(f"tcp/127.0.0.1:{port}",),
                                          user="robot", password=pw["ROBOT_PASSWORD"],
                                          give_up=60.0), "agent")  # fmt: skip
    try:
        while docker("inspect", "--format", "{{.State.Status}}", world).strip() != "exited":
            spoofer.publish(keys.control_key(WORLD), m.encode(m.Control("end", "SPOOF")))
            spoofer.publish(keys.events_key(WORLD), m.encode(m.Event("ended", 0.0, 0, "", "SPOOF")))
            assert block.proc.poll() in (None, 0), block.output
            time.sleep(0.1)  # the spoofer's period
    finally:
        spoofer.close()
    rep = _all_arrived(p, d / "runs" / "compose", 8)
    assert rep["extra"]["end_reason"] == "every agent done"


def test_docs_blocks_are_all_tested() -> None:
    """Every command block marked in docs/deploy.md is run by a test of this file."""
    names = set(doc_blocks())
    assert names == {"one-host", "host-a", "host-b", "two-sites", "tls", "acl"}, names


# ------------------------------------------------------------------ faults, real container ops
def _lanes_scenario(folder: Path) -> None:
    """Six agents on parallel lanes 20 m long at 0.5 m/s, realtime: slow enough to do things
    to them while they drive, and a parked body blocks no one else's lane."""
    agents = "".join(
        f'[[agents]]\nid = "a{k + 1}"\nstart = [2.0, {y}]\ngoal = [22.0, {y}]\nmax_speed = 0.5\n'
        for k, y in enumerate(LANES)
    )
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "faults.toml").write_text(
        'name = "compose-faults"\n[map]\nfile = "/app/maps/open.png"\nresolution = 0.1\n'
        '[world]\ntime_limit = 150\nmode = "realtime"\n' + agents
    )
    (folder / "runs").mkdir(exist_ok=True)
    folder.chmod(0o755)  # read by the containers' unprivileged user
    (folder / "runs").chmod(0o777)
    (folder / "faults.toml").chmod(stat.S_IRUSR | stat.S_IWUSR | stat.S_IRGRP | stat.S_IROTH)


def _slots(project: Project, service: str, n: int) -> dict[str, str]:
    """``{agent id: container}`` of ``service``, from the slot each replica claimed."""
    out: dict[str, str] = {}

    def claimed() -> bool:
        for c in project.containers(service):
            for line in project.logs(c).splitlines():
                # a log line: "HH:MM:SS.mmm INFO swarm.agent.slots: swarm agent: slot ID (...)"
                _, found, rest = line.partition("swarm agent: slot ")
                if found and " refused " not in rest:
                    out[rest.split()[0]] = c
        return len(out) >= n

    wait_until(claimed, RUN_TIMEOUT, f"{n} {service} replicas to claim their slots")
    return out


def _moving(w: Watcher, ids: list[str], by: float = 0.5) -> Callable[[], bool]:
    starts = {f"a{k + 1}": (2.0, y) for k, y in enumerate(LANES)}

    def cond() -> bool:
        pos = w.positions()
        return all(i in pos and abs(pos[i][0] - starts[i][0]) > by for i in ids)

    return cond


def _timed(op: Callable[[], object]) -> tuple[float, float]:
    """Do ``op``; when it was issued and when it returned [s, monotonic]."""
    t_start = time.monotonic()
    op()
    return t_start, time.monotonic()


def _lost_after(w: Watcher, agent: str, when: tuple[float, float], limit: float,
                what: str) -> float:  # fmt: skip
    """How long after the operation ``when`` returned the world declared ``agent`` lost (0
    when the event came before the command returned); fail beyond ``limit`` [s]."""
    t_start, t_done = when
    wait_until(lambda: w.first("lost", agent, t_start) is not None, limit + 10.0,
               f"{agent} to be declared lost after {what}")  # fmt: skip
    t = w.first("lost", agent, t_start)
    assert t is not None
    took = max(0.0, t - t_done)
    print(f"{what}: {agent} lost {took:.2f} s after the command returned "
          f"({t - t_start:.2f} s after it was issued)")  # fmt: skip
    assert took <= limit, f"{what}: {agent} lost {took:.2f} s after, more than {limit} s"
    return took


def test_faults_with_container_operations(clis: dict[str, list[str]], subnets: Subnets,
                                          projects: list[Project], watchers: list[Watcher],
                                          tmp_path: Path) -> None:  # fmt: skip
    """Six agents (Compose v1 where installed): `compose restart world` -> they re-spawn where
    they were; `docker kill` -> lost within 1 s; `docker pause` -> lost within 2.5 s, and
    after `docker unpause` told so (exit 3); `docker network disconnect` -> lost; the other
    three arrive."""
    folder = tmp_path / "faults"
    _lanes_scenario(folder)
    port = free_port()
    p = Project(_name("faults"), clis.get("v1") or clis["v2"], ROOT,
                {"ROUTER_PORT": str(port), "SUBNET": subnets.take(), "FAULTS_DIR": str(folder)},
                ("docker-compose.yml", "tests/compose/faults.yml"))  # fmt: skip
    projects.append(p)
    p.compose("up", "-d", "--scale", "agent=6")
    w = Watcher(f"tcp/127.0.0.1:{port}", WORLD)
    watchers.append(w)
    slots = _slots(p, "agent", 6)
    ids = sorted(slots)
    wait_until(_moving(w, ids), RUN_TIMEOUT, "all six agents to drive")
    # 1. The world restarts: every agent waits and re-spawns where it was.
    before = w.positions()
    t_restart = time.monotonic()
    p.compose("restart", "world")
    wait_until(lambda: all(w.first("spawned", i, t_restart) for i in ids), RUN_TIMEOUT,
               "every agent to re-spawn in the restarted world")  # fmt: skip
    print(f"restart: all re-spawned {time.monotonic() - t_restart:.1f} s after `restart world`")
    kill, pause, cut, *others = ids
    # 2. docker kill: the socket closes, lost at once.
    _lost_after(w, kill, _timed(lambda: docker("kill", slots[kill])), 1.0, "docker kill")
    # 3. docker pause: silence, lost after one lease; told so after unpause.
    _lost_after(w, pause, _timed(lambda: docker("pause", slots[pause])), 2.5, "docker pause")
    docker("unpause", slots[pause])
    assert p.wait_exit(slots[pause], 60) == 3
    assert "declared lost" in p.logs(slots[pause]), p.logs(slots[pause])
    # 4. docker network disconnect: lost after one lease.
    (net,) = json.loads(docker("inspect", "--format", "{{json .NetworkSettings.Networks}}",
                               slots[cut]))  # fmt: skip
    cut_at = _timed(lambda: docker("network", "disconnect", net, slots[cut]))
    _lost_after(w, cut, cut_at, 2.5, "docker network disconnect")
    # The other three arrive, in the restarted world's run.
    (world,) = p.containers("world")
    assert p.wait_exit(world, RUN_TIMEOUT) == 0, p.logs(world)
    rep = _report(folder / "runs" / "faults")
    status = {a["id"]: a["status"] for a in rep["agents"]}
    assert status == {**{i: "arrived" for i in others}, kill: "lost", pause: "lost", cut: "lost"}
    assert rep["collisions"] == {"agent_agent": 0, "agent_obstacle": 0}
    for i in ids:  # re-spawned where they were at the restart, not at the scenario's start
        start = rep["extra"]["starts"][i]
        assert start[0] > 2.3 and abs(start[0] - before[i][0]) < 3.0, (i, start, before[i])
    for i in others:
        assert p.wait_exit(slots[i], 60) == 0


def test_two_sites_link_cut(clis: dict[str, list[str]], subnets: Subnets,
                            projects: list[Project], watchers: list[Watcher],
                            tmp_path: Path) -> None:  # fmt: skip
    """Three agents per site; cutting the link between the routers makes site B's agents lost
    within 2.5 s, and site A's still arrive."""
    folder = tmp_path / "sites"
    _lanes_scenario(folder)
    port = free_port()
    p = Project(_name("cut"), _docs_cli(clis), ROOT,
                {"ROUTER_PORT": str(port), "SUBNET": subnets.take(), "SUBNET_B": subnets.take(),
                 "SUBNET_WAN": subnets.take(), "FAULTS_DIR": str(folder)},
                ("docker-compose.yml", "docker-compose.sites.yml", "tests/compose/faults.yml",
                 "tests/compose/faults-sites.yml"))  # fmt: skip
    projects.append(p)
    p.compose("up", "-d", "--scale", "agent=3", "--scale", "agent-b=3")
    w = Watcher(f"tcp/127.0.0.1:{port}", WORLD)
    watchers.append(w)
    site_a, site_b = _slots(p, "agent", 3), _slots(p, "agent-b", 3)
    wait_until(_moving(w, sorted(site_a) + sorted(site_b)), RUN_TIMEOUT, "all six to drive")
    (router_b,) = p.containers("router-b")
    wan = next(n for n in json.loads(docker("inspect", "--format",
               "{{json .NetworkSettings.Networks}}", router_b)) if n.endswith("_wan"))  # fmt: skip
    cut_at = _timed(lambda: docker("network", "disconnect", wan, router_b))
    took = [_lost_after(w, i, cut_at, 2.5, "cutting the link") for i in sorted(site_b)]
    print(f"cutting the link: site B's {len(took)} agents lost within {max(took):.2f} s")
    (world,) = p.containers("world")
    assert p.wait_exit(world, RUN_TIMEOUT) == 0, p.logs(world)
    rep = _report(folder / "runs" / "faults")
    status = {a["id"]: a["status"] for a in rep["agents"]}
    assert status == {**{i: "arrived" for i in site_a}, **{i: "lost" for i in site_b}}
