# The cycletime image: the REST API (`cycletime serve`) and, from the same image, the Dask
# scheduler and workers that run its T_ij pairs (`dask scheduler`, `dask worker`); see
# docker/compose.yaml. Build from the repository root:
#
#   docker build -f docker/Dockerfile -t cycletime .
#
# Dependencies are installed at the versions pinned in docker/requirements.lock (docker/lock.sh).

FROM python:3.11-slim AS build

ENV PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    PYTHONDONTWRITEBYTECODE=1

# Build tools of the project's wheel (this stage only).
RUN python -m pip install --no-cache-dir setuptools==80.9.0 wheel==0.45.1

# The runtime environment: every dependency pinned, binary wheels only.
COPY docker/requirements.lock /tmp/requirements.lock
RUN python -m venv /opt/cycletime \
    && /opt/cycletime/bin/pip install --no-cache-dir --no-deps --only-binary=:all: \
        -r /tmp/requirements.lock

# cycletime itself (its dependencies are all in the lock).
COPY pyproject.toml README.md /src/
COPY planner /src/planner
COPY app /src/app
RUN python -m pip wheel --no-cache-dir --no-deps --no-build-isolation -w /tmp/wheels /src \
    && /opt/cycletime/bin/pip install --no-cache-dir --no-deps /tmp/wheels/cycletime-*.whl \
    && /opt/cycletime/bin/pip check

# What the service never runs leaves the venv: pip, headers, static libraries, test suites,
# symbol tables (docker/slim_venv.sh says what and how much). binutils' strip is needed here
# only; this stage is not shipped.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends binutils \
    && rm -rf /var/lib/apt/lists/*
COPY docker/slim_venv.sh /tmp/slim_venv.sh
RUN sh /tmp/slim_venv.sh /opt/cycletime

FROM python:3.11-slim

# The OpenMP runtime that pinocchio's wheels link against (not in the slim image). Not pinned:
# Debian replaces a package version on each (security) update, and this follows the base image.
# hadolint ignore=DL3008
RUN apt-get update \
    && apt-get install -y --no-install-recommends libgomp1 \
    && apt-get clean \
    && rm -rf /var/lib/apt/lists/* /var/cache/apt/*.bin

# An unprivileged user; /data is the job store (CYCLETIME_DATA_DIR), a volume in compose.
RUN groupadd --system --gid 10001 cycletime \
    && useradd --system --uid 10001 --gid 10001 --create-home --home-dir /home/cycletime \
        --shell /usr/sbin/nologin cycletime \
    && mkdir -p /data \
    && chown cycletime:cycletime /data

COPY --from=build /opt/cycletime /opt/cycletime

ENV PATH=/opt/cycletime/bin:$PATH \
    PYTHONUNBUFFERED=1 \
    PYTHONDONTWRITEBYTECODE=1 \
    CYCLETIME_DATA_DIR=/data \
    NUMBA_CACHE_DIR=/home/cycletime/.cache/numba \
    MPLCONFIGDIR=/home/cycletime/.cache/matplotlib \
    CYCLETIME_HEALTHCHECK_URL=http://127.0.0.1:8000/healthz

USER 10001:10001
WORKDIR /home/cycletime

# Check that the native libraries load (they were stripped in the build stage), and compile
# the numba kernels once into the image's cache (a pair, and a lazy matrix's estimates): a
# container's first pair is then as fast as the others (on a CPU unlike the build machine's, numba compiles them again on first use).
RUN python -c "import numpy as np, planner, matplotlib.pyplot as plt, io, uvloop, httptools, \
pydantic_core, distributed, msgpack, yaml, scipy.optimize, PIL.Image; \
plt.plot([0, 1]); plt.savefig(io.BytesIO(), format='png'); \
r = planner.load_builtin_robot('arm3'); \
o = planner.compute_pair(r, np.array([-0.5, 0.3, -1.0]), np.array([0.4, 0.5, -0.8]), \
    planner.TransferParams.from_dict({'max_evaluations': 8})); \
assert o.ok, o; \
from planner.matrix.lazy import LazyMatrix, MatrixParams; \
lm = LazyMatrix(r, np.linspace(-0.5, 0.5, 18).reshape(6, 3), planner.TransferParams(), \
    MatrixParams(), ~np.eye(6, dtype=bool)); lm.estimate()"

VOLUME ["/data"]
# 8000: the REST API. 8786: the Dask scheduler, 8787: its HTTP endpoints (/health), when the
# container runs the scheduler.
EXPOSE 8000 8786 8787

# The API's liveness by default; compose points it at the scheduler's and workers' /health.
HEALTHCHECK --interval=10s --timeout=5s --start-period=30s --retries=3 \
    CMD ["python", "-c", "import os, urllib.request; urllib.request.urlopen(os.environ['CYCLETIME_HEALTHCHECK_URL'], timeout=4)"]

CMD ["cycletime", "serve", "--host", "0.0.0.0", "--port", "8000"]
