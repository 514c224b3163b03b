#!/usr/bin/env bash
# Docker engine + the local base image that tests/test_container.py builds the project image on.
#
# Idempotent and cached: a warm run (engine installed, daemon up, base image present) takes a
# second or two. What it does, each step skipped when already done:
#   1. apt-get install docker.io (engine), docker-compose (compose, for compose.yaml) and
#      debootstrap (to make a base image: no image registry is reachable here, so
#      `FROM python:3.11-slim-bookworm` cannot be pulled);
#   2. start dockerd in the background (as root) unless a daemon already answers;
#   3. build the local base image `roughcharge-testbase:<hash>` (also tagged `:latest`):
#      a Debian bookworm minbase root file system with python3 + venv, imported into docker,
#      plus -- in a derived image, never in the project's Dockerfile -- the host's CA bundle and
#      PIP_CERT, because package downloads from inside a build go through a TLS-intercepting
#      proxy on these machines. <hash> is a hash of this script and of the host CA bundle, so a
#      change to either rebuilds it.
# The project image is then built with
#   DOCKER_BUILDKIT=0 docker build --network host --build-arg PYTHON_IMAGE=roughcharge-testbase:latest .
set -euo pipefail
cd "$(dirname "$0")/.."

SUITE=bookworm
BASE_REPO=roughcharge-testbase
CA_BUNDLE=${ROUGHCHARGE_CA_BUNDLE:-/etc/ssl/certs/ca-certificates.crt}
DOCKERD_LOG=${ROUGHCHARGE_DOCKERD_LOG:-/var/log/roughcharge-dockerd.log}

log() { echo "[install-docker] $*"; }

# --- 1. packages ------------------------------------------------------------------------------
need=()
command -v dockerd >/dev/null 2>&1 || need+=(docker.io)
command -v docker-compose >/dev/null 2>&1 || need+=(docker-compose)
command -v debootstrap >/dev/null 2>&1 || need+=(debootstrap)
if [ ${#need[@]} -gt 0 ]; then
    log "apt-get install ${need[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${need[@]}" >/dev/null
fi

# --- 2. daemon --------------------------------------------------------------------------------
if ! docker info >/dev/null 2>&1; then
    log "starting dockerd (log: $DOCKERD_LOG)"
    mkdir -p "$(dirname "$DOCKERD_LOG")"
    nohup dockerd >"$DOCKERD_LOG" 2>&1 </dev/null &
    for _ in $(seq 1 60); do
        docker info >/dev/null 2>&1 && break
        sleep 0.5
    done
    docker info >/dev/null 2>&1 || { log "dockerd did not come up:"; tail -20 "$DOCKERD_LOG"; exit 1; }
fi

# --- 3. local base image ----------------------------------------------------------------------
hash=$( { cat "$0"; echo "$SUITE"; cat "$CA_BUNDLE"; } | sha256sum | cut -c1-16)
image="$BASE_REPO:$hash"
if docker image inspect "$image" >/dev/null 2>&1; then
    docker tag "$image" "$BASE_REPO:latest"
    log "base image $image present (cached)"
    exit 0
fi

work=$(mktemp -d "${TMPDIR:-/tmp}/roughcharge-base.XXXXXX")
trap 'rm -rf "$work"' EXIT
log "debootstrap $SUITE minbase (about a minute)"
debootstrap --variant=minbase \
    --include=python3,python3-venv,python-is-python3,ca-certificates \
    "$SUITE" "$work/rootfs" http://deb.debian.org/debian >"$work/debootstrap.log" 2>&1 \
    || { tail -20 "$work/debootstrap.log"; exit 1; }
# What a container never needs: package caches and lists, docs, man pages, locales.
rm -rf "$work/rootfs"/var/cache/apt/archives/*.deb "$work/rootfs"/var/lib/apt/lists/* \
    "$work/rootfs"/usr/share/doc/* "$work/rootfs"/usr/share/man/* "$work/rootfs"/usr/share/info/* \
    "$work/rootfs"/usr/share/locale/* "$work/rootfs"/var/log/*.log
tar -C "$work/rootfs" -c . | docker import \
    --change 'ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'CMD ["python3"]' - "$BASE_REPO-raw:$hash" >/dev/null

# The derived image: the host's CA bundle (TLS-intercepting proxy) and PIP_CERT pointing at it.
mkdir -p "$work/ctx"
cp "$CA_BUNDLE" "$work/ctx/host-ca-bundle.crt"
cat >"$work/ctx/Dockerfile" <<EOF
FROM $BASE_REPO-raw:$hash
COPY host-ca-bundle.crt /usr/local/share/roughcharge/host-ca-bundle.crt
ENV PIP_CERT=/usr/local/share/roughcharge/host-ca-bundle.crt \\
    SSL_CERT_FILE=/usr/local/share/roughcharge/host-ca-bundle.crt
LABEL org.roughcharge.testbase.hash=$hash
EOF
DOCKER_BUILDKIT=0 docker build -q --network host -t "$image" "$work/ctx" >/dev/null
docker tag "$image" "$BASE_REPO:latest"
docker image rm "$BASE_REPO-raw:$hash" >/dev/null 2>&1 || true
log "base image $image built"
