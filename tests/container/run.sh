#!/usr/bin/env bash
# Containerized integration test: build the image of docker/Dockerfile, bring the stack of
# docker/compose.yaml up (API + Dask scheduler + 2 workers + volume), drive a full plan through
# the REST API from outside the containers (tests/container/drive.py), restart the API and
# check that the job store survived in its volume, then tear it all down.
#
# Meant for CI machines as root: a Docker client but maybe no engine, and no image pulls.
#  * No engine answering: install Debian's docker.io and docker-compose (if missing) and start
#    dockerd for the run (stopped at the end).
#  * No `python:3.11-slim` image: build a local stand-in (tests/container/standin_base.sh). The
#    test never pulls; on a normal machine the same Dockerfile uses the official image.
# Everything is removed on exit, failed or not (containers, network, volume); images are kept
# as a build cache.
#
# Usage: tests/container/run.sh   (from anywhere; needs .venv with the project installed)
# Environment: CT_LOG_DIR (logs, default /tmp/cycletime-container-test), CT_KEEP_UP=1 (leave
# the stack running; you tear it down), CT_BUILD_TIMEOUT_S (default 1800).
set -euo pipefail

ROOT="$(cd "$(dirname "$0")/../.." && pwd)"
cd "$ROOT"
LOG_DIR="${CT_LOG_DIR:-/tmp/cycletime-container-test}"
IMAGE="${CT_IMAGE:-cycletime:container-test}"
PROJECT="cycletime-ct-$$"
PY="$ROOT/.venv/bin/python"
BUILD_TIMEOUT_S="${CT_BUILD_TIMEOUT_S:-1800}"
mkdir -p "$LOG_DIR"
T0=$SECONDS

log() { printf '[container-test %(%H:%M:%S)T +%4ds] %s\n' -1 "$((SECONDS - T0))" "$*"; }
die() { log "FAILED: $*"; exit 1; }

# Debian's client speaks to Debian's engine with its classic builder (no buildx plugin needed).
if [[ -x /usr/bin/docker ]]; then DOCKER=/usr/bin/docker; else DOCKER=docker; fi
export DOCKER DOCKER_BUILDKIT=0 COMPOSE_DOCKER_CLI_BUILD=0 DEBIAN_FRONTEND=noninteractive

DOCKERD_PID=""
COMPOSE=()
UP=""

cleanup() {
    local rc=$?
    set +e
    if [[ -n "$UP" ]]; then
        if ((rc != 0)); then
            log "stack state and logs (last 60 lines per service):"
            "${COMPOSE[@]}" ps
            "${COMPOSE[@]}" logs --no-color --tail 60
        fi
        "${COMPOSE[@]}" logs --no-color >"$LOG_DIR/compose.log" 2>&1
        if [[ "${CT_KEEP_UP:-0}" == 1 ]]; then
            log "CT_KEEP_UP=1: the stack is still up (project $PROJECT)"
        else
            log "tearing the stack down"
            timeout 120 "${COMPOSE[@]}" down --volumes --remove-orphans --timeout 10 >/dev/null 2>&1
        fi
    fi
    if [[ -n "$DOCKERD_PID" && "${CT_KEEP_UP:-0}" != 1 ]]; then
        log "stopping the dockerd this test started (pid $DOCKERD_PID)"
        kill "$DOCKERD_PID" 2>/dev/null
        for _ in $(seq 50); do kill -0 "$DOCKERD_PID" 2>/dev/null || break; sleep 0.2; done
        kill -9 "$DOCKERD_PID" 2>/dev/null
    fi
    if ((rc == 0)); then log "PASSED in $((SECONDS - T0)) s"; else log "FAILED (status $rc); logs in $LOG_DIR"; fi
    exit "$rc"
}
trap cleanup EXIT
trap 'exit 130' INT TERM

# ---------------------------------------------------------------------------------- the engine
engine_up() { timeout 20 "$DOCKER" info >/dev/null 2>&1; }

if ! engine_up; then
    missing=()
    command -v dockerd >/dev/null || missing+=(docker.io)
    command -v docker-compose >/dev/null || "$DOCKER" compose version >/dev/null 2>&1 \
        || missing+=(docker-compose)
    command -v debootstrap >/dev/null || missing+=(debootstrap)
    if ((${#missing[@]})); then
        log "installing ${missing[*]} (Debian packages)"
        timeout 600 apt-get update -qq >"$LOG_DIR/apt.log" 2>&1 || die "apt-get update (see $LOG_DIR/apt.log)"
        timeout 900 apt-get install -y -qq --no-install-recommends "${missing[@]}" iptables \
            >>"$LOG_DIR/apt.log" 2>&1 || die "apt-get install (see $LOG_DIR/apt.log)"
        [[ -x /usr/bin/docker ]] && DOCKER=/usr/bin/docker
    fi
fi
if ! engine_up; then
    # A dockerd that died leaves its pid file behind, and a new one refuses to start.
    if [[ -f /var/run/docker.pid ]] && ! kill -0 "$(cat /var/run/docker.pid)" 2>/dev/null; then
        rm -f /var/run/docker.pid
    fi
    log "starting dockerd (log: $LOG_DIR/dockerd.log)"
    dockerd >"$LOG_DIR/dockerd.log" 2>&1 &
    DOCKERD_PID=$!
    for _ in $(seq 120); do
        engine_up && break
        kill -0 "$DOCKERD_PID" 2>/dev/null || { tail -n 30 "$LOG_DIR/dockerd.log"; die "dockerd exited"; }
        sleep 0.5
    done
    engine_up || { tail -n 30 "$LOG_DIR/dockerd.log"; die "dockerd did not answer within 60 s"; }
fi
log "engine: $("$DOCKER" version --format 'server {{.Server.Version}}, client {{.Client.Version}}')"

if command -v docker-compose >/dev/null; then
    COMPOSE=(docker-compose)
elif "$DOCKER" compose version >/dev/null 2>&1; then
    COMPOSE=("$DOCKER" compose)
else
    die "neither docker-compose nor the docker compose plugin is available"
fi
COMPOSE+=(-f "$ROOT/docker/compose.yaml" -p "$PROJECT")
log "compose: $("${COMPOSE[0]}" version 2>/dev/null | head -n 1)"

# ---------------------------------------------------------------------------------- the image
if ! "$DOCKER" image inspect python:3.11-slim >/dev/null 2>&1; then
    log "no python:3.11-slim image: building the local stand-in"
    command -v debootstrap >/dev/null || timeout 600 apt-get install -y -qq debootstrap >>"$LOG_DIR/apt.log" 2>&1
    timeout 900 "$ROOT/tests/container/standin_base.sh" python:3.11-slim \
        >"$LOG_DIR/standin.log" 2>&1 || { tail -n 40 "$LOG_DIR/standin.log"; die "stand-in base image"; }
    log "stand-in built"
fi

log "docker build -f docker/Dockerfile -t $IMAGE . (log: $LOG_DIR/build.log)"
timeout "$BUILD_TIMEOUT_S" "$DOCKER" build -f docker/Dockerfile -t "$IMAGE" . >"$LOG_DIR/build.log" 2>&1 \
    || { tail -n 40 "$LOG_DIR/build.log"; die "image build"; }
log "image: $("$DOCKER" image inspect --format '{{.Id}} {{.Size}} bytes, user {{.Config.User}}' "$IMAGE")"
[[ "$("$DOCKER" image inspect --format '{{.Config.User}}' "$IMAGE")" != "" ]] || die "the image runs as root"

# ---------------------------------------------------------------------------------- the stack
PORT="$("$PY" -c 'import socket; s = socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])')"
export CYCLETIME_IMAGE="$IMAGE" CYCLETIME_PORT="127.0.0.1:$PORT"
log "compose up (project $PROJECT, API on 127.0.0.1:$PORT)"
UP=1
timeout 300 "${COMPOSE[@]}" up -d --no-build >"$LOG_DIR/up.log" 2>&1 || { cat "$LOG_DIR/up.log"; die "compose up"; }
"${COMPOSE[@]}" ps

api="$("${COMPOSE[@]}" ps -q api)"
[[ "$("$DOCKER" exec "$api" id -u)" != 0 ]] || die "the API container runs as root"

log "driving a full plan through the REST API"
timeout 900 "$PY" tests/container/drive.py --url "http://127.0.0.1:$PORT" --workers 2 \
    --state "$LOG_DIR/jobs.json" || die "the plan through the API"

log "restarting the API container: the job store is in the volume"
timeout 120 "${COMPOSE[@]}" restart -t 20 api >/dev/null 2>&1 || die "restart"
timeout 300 "$PY" tests/container/drive.py --url "http://127.0.0.1:$PORT" \
    --check-job "$LOG_DIR/jobs.json" || die "the jobs after the restart"

for _ in $(seq 60); do
    health="$("$DOCKER" inspect --format '{{.State.Health.Status}}' "$api")"
    [[ "$health" == healthy ]] && break
    sleep 1
done
log "API container health: $health"
[[ "$health" == healthy ]] || die "the API container is $health"
