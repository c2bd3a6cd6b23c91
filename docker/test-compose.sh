#!/usr/bin/env bash
# `make test-compose`: the container tests (tests/test_compose_up.py) on a real Docker engine.
#
# 1. installs Debian's docker.io, docker-compose (v1) and debootstrap when missing (root);
# 2. uses the running engine, or starts one of its own (docker/engine.sh: addresses inside
#    198.19.0.0/16, the host's firewall untouched);
# 3. makes Compose v2 available if it is not (docker/engine.sh compose-v2; v1 alone otherwise);
# 4. builds the image (docker/image.sh, no registry needed);
# 5. runs the tests, and always tears down: every container and network of its test projects,
#    and the engine if it started it, also on failure or Ctrl-C.
# Prints how long each step took. Environment: PYTHON (the venv's interpreter).
set -euo pipefail
cd "$(dirname "$0")/.."

PYTHON="${PYTHON:-.venv/bin/python}"
export DSW_PROJECT_PREFIX="dsw$$"   # every compose project of this run starts with it
started=""
t_all=$SECONDS
t_step=$SECONDS

step() {
    echo "test-compose: $1 ($((SECONDS - t_step)) s)" >&2
    t_step=$SECONDS
}

cleanup() {
    local rc=$?
    trap - EXIT INT TERM
    if timeout 10 docker info >/dev/null 2>&1; then
        local ids nets
        ids="$(docker ps -a --filter "label=com.docker.compose.project" \
            --format '{{.ID}} {{.Label "com.docker.compose.project"}}' \
            | awk -v p="$DSW_PROJECT_PREFIX-" 'index($2, p) == 1 {print $1}')"
        if [ -n "$ids" ]; then
            echo "test-compose: removing leftover containers" >&2
            docker rm -f -v $ids >/dev/null 2>&1 || true
        fi
        nets="$(docker network ls --format '{{.ID}} {{.Name}}' \
            | awk -v p="$DSW_PROJECT_PREFIX-" 'index($2, p) == 1 {print $1}')"
        if [ -n "$nets" ]; then
            docker network rm $nets >/dev/null 2>&1 || true
        fi
    fi
    if [ -n "$started" ]; then
        docker/engine.sh stop || true
    fi
    echo "test-compose: done in $((SECONDS - t_all)) s (exit $rc)" >&2
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT
trap 'exit 143' TERM

docker/engine.sh install
step "packages"
case "$(docker/engine.sh start)" in
    started) started=1 ;;
    running) ;;
    *) echo "test-compose: no Docker engine" >&2; exit 1 ;;
esac
step "engine"
if config="$(docker/engine.sh compose-v2)"; then
    [ -n "$config" ] && export DOCKER_CONFIG="$config"
else
    echo "test-compose: Compose v2 not available; testing with v1 only" >&2
fi
step "compose"
PYTHON="$PYTHON" docker/image.sh
step "image"
"$PYTHON" -m pytest -m compose -q -rs -s tests/test_compose_up.py
step "tests"
