# dipole-swarm on one Docker host: a zenoh router, the world, and N agent replicas.
#
#   make image                          # the image, without a registry (or: docker compose build)
#   mkdir -m 777 -p runs                # the image runs as an unprivileged user
#   docker compose up --scale agent=8   # circle8 has 8 agents: one replica per agent
#                                       # (Compose v1: docker-compose up --scale agent=8)
#
# Every agent replica has the same environment; each claims a free agent of the scenario
# ("slot") itself: `swarm agent --scenario S.toml --slot auto` (swarm/agent/slots.py). World
# and agents are zenoh *clients* of the router: a router does not relay between peers that are
# not directly connected (zenoh >= 1.9). No multicast (Docker networks do not carry it):
# explicit endpoints only. The run folder lands in ./runs/compose on the host.
# Host-side variables: ROUTER_PORT (the router's published port, 7447), SUBNET (the network,
# 198.19.7.0/24: RFC 2544's benchmark range, never routed; change it if it clashes).
# Two hosts: docker-compose.multihost.yml; two sites: docker-compose.sites.yml; TLS:
# docker-compose.tls.yml; access control: docker-compose.acl.yml (docs/deploy.md).
# Works with Compose v2 (`docker compose`) and Debian's v1 (`docker-compose` 1.29).

x-client: &client
  image: dipole-swarm:latest
  environment:
    SWARM_MODE: client
    SWARM_CONNECT: tcp/router:7447
    SWARM_NAME: compose
    SWARM_CONNECT_TIMEOUT: "60"
  restart: "no"

services:
  router:
    build: .
    image: dipole-swarm:latest
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    ports:
      - "${ROUTER_PORT:-7447}:7447"

  world:
    <<: *client
    command: ["world", "--scenario", "scenarios/circle8.toml", "--out", "/runs/compose"]
    volumes:
      - ./runs:/runs
    depends_on:
      - router

  agent:
    <<: *client
    command: ["agent", "--scenario", "scenarios/circle8.toml", "--slot", "auto"]
    depends_on:
      - world

networks:
  default:
    ipam:
      config:
        - subnet: "${SUBNET:-198.19.7.0/24}"
