# Access control at the router, over docker-compose.yml (docs/deploy.md, "Access control"):
#
#   printf 'world:%s\nrobot:%s\n' "$WORLD_PASSWORD" "$ROBOT_PASSWORD" > users.txt
#   chmod 644 users.txt      # read by the router's unprivileged user in the container
#   docker compose -f docker-compose.yml -f docker-compose.acl.yml up --scale agent=8
#
# The router (config/router-acl.json5) accepts only the users of ./users.txt and lets the
# `robot` user (every agent) put only commands and plans, query the world, subscribe and declare
# its presence: no agent can impersonate the world. Host-side variables: WORLD_PASSWORD and
# ROBOT_PASSWORD (required). Combine with docker-compose.tls.yml across untrusted networks: the
# passwords travel in the zenoh handshake.

services:
  router:
    command: ["router", "--listen", "tcp/0.0.0.0:7447", "--zenoh-config",
              "config/router-acl.json5", "--auth-dictionary", "/secrets/users.txt"]
    volumes:
      - ./users.txt:/secrets/users.txt:ro

  world:
    environment:
      SWARM_USER: world
      SWARM_PASSWORD: ${WORLD_PASSWORD:?set WORLD_PASSWORD}

  agent:
    environment:
      SWARM_USER: robot
      SWARM_PASSWORD: ${ROBOT_PASSWORD:?set ROBOT_PASSWORD}
