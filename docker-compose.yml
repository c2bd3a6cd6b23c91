# dipole-swarm on one Docker host: a zenoh router, the world, and N agent replicas.
#
#   docker compose build
#   docker compose up --scale agent=8        # circle8 has 8 agents: one replica per agent
#
# Every agent replica has the same environment; each claims a free agent of the scenario
# ("slot") itself: `swarm agent --scenario S.toml --slot auto` (swarm/agent/slots.py). World and agents are zenoh *clients* of the router: a
# router does not relay between peers that are not directly connected (zenoh >= 1.9).
# No multicast (Docker networks do not carry it): explicit endpoints only.
# The run folder lands in ./runs/circle8 on the host. Multi-host: docker-compose.multihost.yml;
# TLS: docker-compose.tls.yml; the official eclipse/zenoh router instead: docs/deploy.md.
name: dipole-swarm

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
      - "7447:7447"

  world:
    <<: *client
    command: ["world", "--scenario", "scenarios/circle8.toml", "--out", "/runs/circle8"]
    volumes:
      - ./runs:/runs
    depends_on:
      - router

  agent:
    <<: *client
    command: ["agent", "--scenario", "scenarios/circle8.toml", "--slot", "auto"]
    depends_on:
      - world
