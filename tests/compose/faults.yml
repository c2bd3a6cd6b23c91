# Test override (tests/test_compose_up.py): the world and the agents of docker-compose.yml run
# the test's own scenario, mounted from FAULTS_DIR, and the world writes its run folder there.
services:
  world:
    command: ["world", "--scenario", "/scenario/faults.toml", "--out", "/runs/faults",
              "--overload-grace", "0"]  # detection times are measured: no grace
    volumes:
      - ${FAULTS_DIR:?}:/scenario:ro
      - ${FAULTS_DIR:?}/runs:/runs
  agent:
    command: ["agent", "--scenario", "/scenario/faults.toml", "--slot", "auto"]
    volumes:
      - ${FAULTS_DIR:?}:/scenario:ro
