# cycletime with its pairs on a Dask cluster: the REST API, a Dask scheduler and two Dask
# workers, all from the image of docker/Dockerfile, and a named volume for the job store.
#
#   docker compose -f docker/compose.yaml up --build        (or, in docker/: docker compose up)
#
# The API answers on http://localhost:8000 (interactive docs at /docs). Settings come from the
# environment (or an .env file beside this one): CYCLETIME_API_KEY, CYCLETIME_PORT (host side
# of the API, 127.0.0.1:8000 by default; 0.0.0.0:8000 serves the network), CYCLETIME_IMAGE.
# More workers: `docker compose -f docker/compose.yaml up -d --scale worker=4`, or a
# `dask worker tcp://<this host>:8786` anywhere that runs the same image (publish 8786 first).

x-cycletime: &cycletime
  image: ${CYCLETIME_IMAGE:-cycletime:latest}
  build:
    context: ..
    dockerfile: docker/Dockerfile
  init: true
  restart: unless-stopped

services:
  scheduler:
    <<: *cycletime
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786",
              "--dashboard-address", ":8787"]
    environment:
      CYCLETIME_HEALTHCHECK_URL: http://127.0.0.1:8787/health

  worker:
    <<: *cycletime
    # One single-threaded worker process per container: a pair is CPU-bound Python + numba.
    command: ["dask", "worker", "tcp://scheduler:8786", "--nworkers", "1", "--nthreads", "1",
              "--dashboard-address", ":8789"]
    environment:
      CYCLETIME_HEALTHCHECK_URL: http://127.0.0.1:8789/health
    deploy:
      replicas: 2
    depends_on:
      scheduler:
        condition: service_healthy

  api:
    <<: *cycletime
    command: ["cycletime", "serve", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      CYCLETIME_EXECUTOR: tcp://scheduler:8786
      CYCLETIME_DATA_DIR: /data
      CYCLETIME_API_KEY: ${CYCLETIME_API_KEY:-}
      CYCLETIME_LOG_LEVEL: ${CYCLETIME_LOG_LEVEL:-INFO}
    ports:
      - "${CYCLETIME_PORT:-127.0.0.1:8000}:8000"
    volumes:
      - cycletime-data:/data
    depends_on:
      scheduler:
        condition: service_healthy

volumes:
  cycletime-data:
