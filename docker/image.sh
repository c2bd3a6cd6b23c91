#!/usr/bin/env bash
# `make image`: build the project's image (dipole-swarm:latest) without a registry.
#
#   BASE=python:3.11-slim docker/image.sh   # a base from your registry instead of the local one
#
# Without BASE: a Debian bookworm base (minbase + python3, python3-venv) made with debootstrap
# from Debian's mirror and `docker import`ed as dipole-swarm-base:bookworm; its tarball is
# cached in $DSW_CACHE/base so later runs (and a fresh engine) reuse it. The Python packages
# come from a wheelhouse in docker/wheels/ made here with `pip wheel` (pip's own cache makes
# that quick after the first time); the build then runs with no network at all.
# Environment: PYTHON (the interpreter whose pip makes the wheels; python3), IMAGE (the tag),
# DEBIAN_MIRROR, DSW_CACHE (~/.cache/dipole-swarm).
set -euo pipefail
cd "$(dirname "$0")/.."

DSW_CACHE="${DSW_CACHE:-${XDG_CACHE_HOME:-${HOME:-/root}/.cache}/dipole-swarm}"
PYTHON="${PYTHON:-python3}"
IMAGE="${IMAGE:-dipole-swarm:latest}"
SUITE=bookworm
BASE_TAG="dipole-swarm-base:$SUITE"
MIRROR="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"
INCLUDE="python3,python3-venv,ca-certificates"

log() { echo "image: $*" >&2; }

if ! timeout 10 docker info >/dev/null 2>&1; then
    log "no Docker engine answers; as root, docker/engine.sh start starts one"
    exit 1
fi

local_base() {
    if docker image inspect "$BASE_TAG" >/dev/null 2>&1; then
        return 0
    fi
    local tar="$DSW_CACHE/base/$SUITE-minbase.tar"
    if [ ! -s "$tar" ]; then
        command -v debootstrap >/dev/null || { log "needs debootstrap (apt-get install debootstrap)"; exit 1; }
        [ "$(id -u)" = 0 ] || { log "debootstrap needs root"; exit 1; }
        mkdir -p "$DSW_CACHE/base"
        local root
        root="$(mktemp -d "$DSW_CACHE/base/root.XXXXXX")"
        trap 'rm -rf "$root"' EXIT
        log "debootstrap $SUITE (minbase + $INCLUDE) from $MIRROR"
        local t0=$SECONDS
        debootstrap --variant=minbase --include="$INCLUDE" "$SUITE" "$root" "$MIRROR" \
            >"$DSW_CACHE/base/debootstrap.log" 2>&1 \
            || { log "debootstrap failed; see $DSW_CACHE/base/debootstrap.log"; exit 1; }
        rm -rf "$root"/var/cache/apt/archives/*.deb "$root"/var/lib/apt/lists/*
        tar -C "$root" -cf "$tar.part" . && mv "$tar.part" "$tar"
        rm -rf "$root"
        trap - EXIT
        log "base made in $((SECONDS - t0)) s ($(du -h "$tar" | cut -f1))"
    fi
    log "docker import $tar as $BASE_TAG"
    docker import --change 'CMD ["/bin/bash"]' "$tar" "$BASE_TAG" >/dev/null
}

wheelhouse() {
    # Every dependency (and the orca extra) and the build tools of the project, as wheels.
    local req
    req="$(mktemp)"
    "$PYTHON" - > "$req" <<'PY'
import tomllib
p = tomllib.load(open("pyproject.toml", "rb"))
print("\n".join(p["project"]["dependencies"] + p["project"]["optional-dependencies"]["orca"]
                + p["build-system"]["requires"]))
PY
    log "wheelhouse docker/wheels ($(wc -l < "$req") requirements)"
    # (pip's notes about this machine's own index locations are not ours to print)
    "$PYTHON" -m pip wheel --quiet --wheel-dir docker/wheels --find-links docker/wheels -r "$req" \
        2> >(grep -v "is ignored: it is neither a file nor a directory" >&2)
    rm -f "$req"
}

if [ -z "${BASE:-}" ]; then
    local_base
    BASE="$BASE_TAG"
fi
wheelhouse
log "docker build $IMAGE from $BASE (no network)"
# The classic builder where the buildx plugin is missing (Debian's docker.io has none). It
# keeps the install stage of every earlier build as an untagged image (about 1 GB each): the
# newest one is tagged (the next build's cache) and the untagged ones of ours are removed.
if docker buildx version >/dev/null 2>&1; then
    docker build --quiet --network none --build-arg "BASE=$BASE" -t "$IMAGE" . >/dev/null
else
    export DOCKER_BUILDKIT=0
    docker build --quiet --network none --build-arg "BASE=$BASE" --target install \
        -t "${IMAGE%%:*}-install:latest" . >/dev/null
    docker build --quiet --network none --build-arg "BASE=$BASE" -t "$IMAGE" . >/dev/null
fi
docker image prune --force --filter label=org.dipole-swarm.stage >/dev/null
log "built $IMAGE ($(docker image inspect --format '{{.Size}}' "$IMAGE" | awk '{printf "%.0f MB", $1/1e6}'))"
