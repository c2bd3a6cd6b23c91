# Test override over docker-compose.sites.yml: site B's agents run the test's scenario too.
services:
  agent-b:
    command: ["agent", "--scenario", "/scenario/faults.toml", "--slot", "auto"]
    volumes:
      - ${FAULTS_DIR:?}:/scenario:ro
