# dipole-swarm in a container; the entry point is `swarm` (`docker run dipole-swarm
# router|world|agent ...`; docker-compose*.yml, docs/deploy.md).
#
#   make image                               # no registry needed: a local Debian base made with
#                                            # debootstrap, packages from a local wheelhouse
#   docker build -t dipole-swarm:latest .    # with a registry: FROM python:3.11-slim, packages
#                                            # from the package index
#
# One file for both: BASE is the base image, and docker/wheels/ is the wheelhouse. With wheels
# in it (`make image` puts them there), pip installs from it alone (--no-index: the build needs
# no network); empty, pip uses the package index.
ARG BASE=python:3.11-slim

FROM ${BASE} AS install
LABEL org.dipole-swarm.stage=install
ENV PIP_NO_CACHE_DIR=1 PIP_DISABLE_PIP_VERSION_CHECK=1
COPY docker/wheels/ /wheels/
COPY pyproject.toml README.md LICENSE /src/
WORKDIR /src
# Dependencies first (a layer that survives code edits), then the project itself.
RUN set -eu; \
    python3 -m venv /opt/swarm; \
    if ls /wheels/*.whl >/dev/null 2>&1; then echo "--no-index --find-links /wheels" > /pip-src; \
    else : > /pip-src; fi; \
    python3 -c 'import tomllib; p = tomllib.load(open("pyproject.toml", "rb"))["project"]; \
print("\n".join(p["dependencies"] + p["optional-dependencies"]["orca"]))' > /requirements.txt; \
    /opt/swarm/bin/pip install $(cat /pip-src) -r /requirements.txt
COPY swarm ./swarm
COPY world ./world
RUN /opt/swarm/bin/pip install $(cat /pip-src) --no-deps .

FROM ${BASE}
LABEL org.dipole-swarm.stage=image
ENV PYTHONUNBUFFERED=1 \
    PATH=/opt/swarm/bin:$PATH \
    NUMBA_CACHE_DIR=/opt/numba-cache \
    MPLBACKEND=Agg
COPY --from=install /opt/swarm /opt/swarm
WORKDIR /app
COPY maps ./maps
COPY scenarios ./scenarios
COPY config ./config
RUN useradd --create-home --uid 10001 swarm \
    && mkdir -p /runs /opt/numba-cache && chown swarm /runs /opt/numba-cache
USER swarm
# Compile the numba kernels once, here, instead of in every container that starts.
RUN python -m swarm.runtime.warmup

# zenoh: a router listens here (tcp, or tls with config/router-tls.json5).
EXPOSE 7447
ENTRYPOINT ["swarm"]
CMD ["--help"]
