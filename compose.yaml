# roughcharge next to a simulation cluster: 2 service replicas sharing one table
# store, and a Dask scheduler with workers that build the tables.
#
#   printf 'COMPOSE_PROJECT_NAME=roughcharge\nROUGHCHARGE_API_KEY=%s\n' \
#       "$(python3 -c 'import secrets; print(secrets.token_urlsafe(32))')" > .env
#   docker compose up -d --build                # or docker-compose (1.29: Debian's package)
#   docker compose up -d --scale worker=8       # more build workers (same image)
#
# Kept to what docker-compose 1.29 also accepts (tests/test_container.py runs it with that):
# hence no top-level `name:` (COMPOSE_PROJECT_NAME in .env instead) and no `env_file:` (.env
# feeds the ${...} interpolation below; settings go under `environment:`).
#
# Both replicas publish on the host ports 8000-8001 (one each); put your load balancer in
# front of them. Replicas share the volume `store`: table files are written atomically and
# each build holds a per-table flock, so they never serve a partial table and never build
# the same table twice at once (see README, "Deploying").
x-image: &image
  image: roughcharge:${ROUGHCHARGE_TAG:-latest}
  build:
    context: .
    dockerfile: Dockerfile
  restart: unless-stopped

services:
  api:
    <<: *image
    deploy:
      replicas: 2
    environment:
      # Required: the service refuses to start on 0.0.0.0 without it (401 on writes otherwise).
      ROUGHCHARGE_API_KEY: ${ROUGHCHARGE_API_KEY:?set ROUGHCHARGE_API_KEY in the environment or in .env}
      ROUGHCHARGE_HOST: 0.0.0.0
      ROUGHCHARGE_PORT: "8000"
      ROUGHCHARGE_STORE: /var/lib/roughcharge/store
      ROUGHCHARGE_DASK_SCHEDULER: tcp://scheduler:8786
      # connection limits (docs/deployment.md): idle and half-open connections are closed
      # after the head deadline, so they cannot use up the open-file limit below
      ROUGHCHARGE_HEADER_TIMEOUT_S: "10"
      ROUGHCHARGE_BODY_TIMEOUT_S: "60"
      ROUGHCHARGE_KEEP_ALIVE_S: "5"
      ROUGHCHARGE_LIMIT_CONCURRENCY: "4096"
    # above LIMIT_CONCURRENCY, and within the Docker daemon's own hard limit (a container cannot
    # be given more than the daemon has: 16384 starts on hosts whose limit is 20000; raise both
    # where the host allows)
    ulimits:
      nofile:
        soft: 16384
        hard: 16384
    ports:
      - "${ROUGHCHARGE_PUBLISH:-8000-8001}:8000"
    volumes:
      - store:/var/lib/roughcharge
    depends_on:
      scheduler:
        condition: service_healthy

  scheduler:
    <<: *image
    command: ["dask", "scheduler", "--host", "0.0.0.0", "--port", "8786", "--no-dashboard"]
    expose:
      - "8786"
    healthcheck:
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 2).close()"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 10s

  worker:
    <<: *image
    command: ["dask", "worker", "tcp://scheduler:8786", "--nthreads", "1", "--nworkers", "${DASK_WORKER_PROCESSES:-2}",
              "--local-directory", "/tmp/dask-worker", "--no-dashboard"]
    deploy:
      replicas: 2
    healthcheck:
      disable: true
    depends_on:
      scheduler:
        condition: service_healthy

volumes:
  store: {}
