# hierctl on a Dask cluster: PostgreSQL, a Dask scheduler, two Dask workers and the API.
#
#   docker compose up --build -d      # http://127.0.0.1:8000/ (dashboard), /docs (OpenAPI)
#   docker compose logs -f api worker
#   docker compose down               # the database stays in the `pgdata` volume (down -v drops it)
#   docker compose --profile metrics up -d   # also Prometheus on http://127.0.0.1:9090/,
#                                            # scraping the API's /metrics every 15 s
#
# Every service but postgres runs one image, hierctl:latest, built from ./Dockerfile (hierctl
# with the `postgres` extra, hence psycopg, and distributed's `dask` command). The API upgrades
# the schema when it starts (`hierctl serve` runs the migrations, as `hierctl db upgrade` would)
# and only then accepts runs, so a worker never gets a run before the schema exists. The
# workers reach the database themselves: the API is not in the data path, and runs go on
# while it is down. Set POSTGRES_PASSWORD (in the environment or an .env file) to use
# another password than the default.

x-database-url: &database-url
  HIERCTL_DATABASE_URL: postgresql+psycopg://hierctl:${POSTGRES_PASSWORD:-hierctl}@postgres:5432/hierctl

# one image for the scheduler, the workers and the API (built once, then taken from the cache)
x-hierctl: &hierctl
  build: .
  image: hierctl:latest

services:
  postgres:
    image: postgres:17
    environment:
      POSTGRES_USER: hierctl
      POSTGRES_PASSWORD: ${POSTGRES_PASSWORD:-hierctl}
      POSTGRES_DB: hierctl
    volumes:
      - pgdata:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U hierctl -d hierctl"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s
    restart: unless-stopped

  scheduler:
    <<: *hierctl
    # the image's entry point is `hierctl serve`; this service runs `dask scheduler`
    entrypoint: ["dask"]
    command: ["scheduler", "--host", "0.0.0.0", "--port", "8786"]
    healthcheck:
      # the image has no curl: a TCP connect to the scheduler's port
      test: ["CMD", "python", "-c", "import socket; socket.create_connection(('127.0.0.1', 8786), 3).close()"]
      interval: 5s
      timeout: 5s
      retries: 12
      start_period: 10s
    restart: unless-stopped

  worker:
    <<: *hierctl
    # one process with one thread per container: the engine is CPU-bound Python; the
    # nanny of each worker is what the API's day timeout restarts. No --death-timeout: a
    # worker restarted while the scheduler is away waits for it (the option only bounds
    # that wait, it never makes a worker outlive its scheduler)
    entrypoint: ["dask"]
    command: ["worker", "tcp://scheduler:8786", "--nthreads", "1", "--nworkers", "1"]
    environment:
      # no database URL: each run's task brings the API's (postgres resolves on both)
      # Dask's statistical profiler samples the running task every 10 ms: 13-25 % of a run
      # (hierctl also stops it on the workers it connects to; this never starts it)
      DASK_DISTRIBUTED__WORKER__PROFILE__ENABLED: "False"
    deploy:
      replicas: 2
    depends_on:
      postgres:
        condition: service_healthy
      scheduler:
        condition: service_healthy
    # a worker whose scheduler went away closes with its nanny and exits with status 0
    # (distributed has no worker reconnection), so `on-failure` would leave it down: it is
    # started again, waits for the scheduler and rejoins; the API's supervisor then resumes
    # the runs the scheduler's loss interrupted (docs/service.md, Failures)
    restart: unless-stopped

  api:
    <<: *hierctl
    entrypoint: ["hierctl"]
    command: ["serve", "--host", "0.0.0.0", "--port", "8000", "--scheduler", "tcp://scheduler:8786"]
    environment:
      <<: *database-url
    ports:
      - "127.0.0.1:8000:8000"
    depends_on:
      # `serve` upgrades the database and checks the scheduler before it starts: both up
      postgres:
        condition: service_healthy
      scheduler:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c", "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/healthz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 6
      start_period: 30s
    restart: unless-stopped

  prometheus:
    # optional (`--profile metrics`): the API's GET /metrics (docs/service.md, Metrics)
    image: prom/prometheus:v3.1.0
    profiles: ["metrics"]
    configs:
      - source: prometheus
        target: /etc/prometheus/prometheus.yml
    ports:
      - "127.0.0.1:9090:9090"
    depends_on:
      - api
    restart: unless-stopped

configs:
  prometheus:
    content: |
      scrape_configs:
        - job_name: hierctl
          scrape_interval: 15s
          static_configs:
            - targets: ["api:8000"]

volumes:
  pgdata:
