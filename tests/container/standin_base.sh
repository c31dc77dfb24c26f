#!/usr/bin/env bash
# Build a local stand-in for the official `python:3.11-slim` image, for machines that have a
# container engine but cannot pull images (the CI machines). A test detail only: on any normal
# machine docker/Dockerfile builds on the official image.
#
# Debian bookworm (minbase) with Python 3.11, a venv at /usr/local so that `python` and `pip` sit
# in /usr/local/bin like the official image, the host's apt sources and extra CA certificates
# (apt and pip then work where HTTPS passes an intercepting proxy the host trusts), and a
# pip.conf whose `cert` is the system bundle.
#
# Usage: standin_base.sh [TAG]  (default python:3.11-slim; needs root, debootstrap, docker)
set -euo pipefail

TAG="${1:-python:3.11-slim}"
DOCKER="${DOCKER:-docker}"
SUITE=bookworm
MIRROR="${DEBIAN_MIRROR:-http://deb.debian.org/debian}"

log() { printf '[standin %(%H:%M:%S)T] %s\n' -1 "$*"; }

ROOT="$(mktemp -d /tmp/cycletime-standin.XXXXXX)"
cleanup() { rm -rf --one-file-system "$ROOT"; }
trap cleanup EXIT

log "debootstrap $SUITE into $ROOT"
debootstrap --variant=minbase \
    --include=python3,python3-venv,ca-certificates,debian-archive-keyring \
    "$SUITE" "$ROOT" "$MIRROR" >"$ROOT.debootstrap.log" 2>&1 || {
    tail -n 40 "$ROOT.debootstrap.log"
    exit 1
}
rm -f "$ROOT.debootstrap.log"

# The host's apt sources (only enabled ones), replacing debootstrap's one-line list.
shopt -s nullglob
sources=(/etc/apt/sources.list.d/*.sources /etc/apt/sources.list.d/*.list)
if ((${#sources[@]})); then
    rm -f "$ROOT/etc/apt/sources.list"
    cp "${sources[@]}" "$ROOT/etc/apt/sources.list.d/"
fi
[[ -f /etc/apt/sources.list ]] && cp /etc/apt/sources.list "$ROOT/etc/apt/sources.list"
# Keyrings the copied sources may name (Signed-By) and the stand-in lacks.
for f in /usr/share/keyrings/*.gpg; do
    [[ -e "$ROOT$f" ]] || cp "$f" "$ROOT$f"
done

# Extra CA certificates the host trusts, and pip pointed at the system bundle.
certs=(/usr/local/share/ca-certificates/*.crt)
if ((${#certs[@]})); then
    mkdir -p "$ROOT/usr/local/share/ca-certificates"
    cp "${certs[@]}" "$ROOT/usr/local/share/ca-certificates/"
fi
chroot "$ROOT" update-ca-certificates >/dev/null
printf '[global]\ncert = /etc/ssl/certs/ca-certificates.crt\n' >"$ROOT/etc/pip.conf"

log "venv at /usr/local"
chroot "$ROOT" /usr/bin/python3 -m venv /usr/local
chroot "$ROOT" /usr/local/bin/python --version

# Leaner image: no package caches or lists (the Dockerfile runs apt-get update if it needs apt).
rm -rf "$ROOT"/var/cache/apt/archives/*.deb "$ROOT"/var/lib/apt/lists/* "$ROOT"/tmp/*

log "import as $TAG"
tar --numeric-owner -C "$ROOT" -c . | "$DOCKER" import \
    --change 'ENV PATH=/usr/local/bin:/usr/local/sbin:/usr/sbin:/usr/bin:/sbin:/bin' \
    --change 'ENV LANG=C.UTF-8' \
    --change 'CMD ["python3"]' \
    - "$TAG" >/dev/null
log "done: $("$DOCKER" image inspect --format '{{.Id}} {{.Size}}' "$TAG")"
