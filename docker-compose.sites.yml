# Two sites, one router each, the routers linked: over docker-compose.yml (site A: its router,
# the world and its agents), site B gets a network of its own, its own router and its own agents.
#
#   docker compose -f docker-compose.yml -f docker-compose.sites.yml up --scale agent=4 \
#       --scale agent-b=4
#
# Site B's agents reach only router-b (network site-b); router-b reaches site A's router over the
# link (network wan), and zenoh routes between the two routers. Cut the link
# (`docker network disconnect <project>_wan <router-b container>`) and site A's world declares
# site B's agents lost after one lease (2 s) while site A's agents go on. On real sites, router-b
# runs at site B with `--connect tcp/<site A's router>:7447` and the wan is the network between.
# Host-side variables: SUBNET (site A, 198.19.7.0/24), SUBNET_B (198.19.9.0/24), SUBNET_WAN
# (198.19.10.0/24). Works with Compose v2 and v1.

services:
  router:
    networks: [default, wan]

  router-b:
    image: dipole-swarm:latest
    command: ["router", "--listen", "tcp/0.0.0.0:7447", "--connect", "tcp/router:7447"]
    networks: [site-b, wan]
    depends_on:
      - router

  agent-b:
    image: dipole-swarm:latest
    environment:
      SWARM_MODE: client
      SWARM_CONNECT: tcp/router-b:7447
      SWARM_NAME: compose
      SWARM_CONNECT_TIMEOUT: "60"
    command: ["agent", "--scenario", "scenarios/circle8.toml", "--slot", "auto"]
    restart: "no"
    networks: [site-b]
    depends_on:
      - router-b
      - world

networks:
  site-b:
    ipam:
      config:
        - subnet: "${SUBNET_B:-198.19.9.0/24}"
  wan:
    ipam:
      config:
        - subnet: "${SUBNET_WAN:-198.19.10.0/24}"
