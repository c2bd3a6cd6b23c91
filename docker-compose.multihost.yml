# dipole-swarm on two (or more) hosts: host A runs the router and the world of
# docker-compose.yml and publishes the router's port; every other host runs agents that connect
# to host A's address.
#
#   host A:  docker compose up router world
#   host B:  ROUTER_HOST=<host A's address> \
#            docker compose -f docker-compose.multihost.yml up --scale agent=8
#
# Open TCP 7447 (ROUTER_PORT) on host A, only that. Agents on several hosts share the
# scenario's slots: start as many replicas in total as the scenario has agents. More sites, one
# router each: docker-compose.sites.yml. Host-side variables: ROUTER_HOST (required),
# ROUTER_PORT (7447), SUBNET (this host's container network, 198.19.8.0/24).
# Works with Compose v2 (`docker compose`) and Debian's v1 (`docker-compose` 1.29).

services:
  agent:
    image: dipole-swarm:latest
    environment:
      SWARM_MODE: client
      SWARM_CONNECT: tcp/${ROUTER_HOST:?set ROUTER_HOST to host A's address}:${ROUTER_PORT:-7447}
      SWARM_NAME: compose
      SWARM_CONNECT_TIMEOUT: "120"
    command: ["agent", "--scenario", "scenarios/circle8.toml", "--slot", "auto"]
    restart: "no"

networks:
  default:
    ipam:
      config:
        - subnet: "${SUBNET:-198.19.8.0/24}"
