# NacreLab on one lab server: `docker compose up -d --scale worker=4`.
# First user:  docker compose run --rm api nacrelab user add NAME --admin   (prints the token)
# Dashboard:   http://<host>:8000/
name: nacrelab

x-env: &env
  NACRELAB_DATA_DIR: /data
  REDIS_URL: redis://redis:6379/0
  DATABASE_URL: postgresql+psycopg://nacrelab:nacrelab@postgres:5432/nacrelab
  NACRELAB_MAX_JOB_WALL_S: "86400"
  NACRELAB_MAX_WALL_TIME_S: "86400"

services:
  redis:
    image: redis:7.4-alpine
    # AOF persistence (fsync every second) and no eviction: a queued task must never be dropped
    command: ["redis-server", "--appendonly", "yes", "--appendfsync", "everysec",
              "--maxmemory-policy", "noeviction", "--save", "60", "1"]
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD", "redis-cli", "ping"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: nacrelab
      POSTGRES_PASSWORD: nacrelab
      POSTGRES_DB: nacrelab
    volumes:
      - postgres-data:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U nacrelab -d nacrelab"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  api:
    build: .
    image: nacrelab:latest
    command: ["uvicorn", "backend.main:app", "--host", "0.0.0.0", "--port", "8000"]
    environment:
      <<: *env
    volumes:
      - data:/data
    ports:
      - "8000:8000"
    depends_on:
      redis:
        condition: service_healthy
      postgres:
        condition: service_healthy
    healthcheck:
      test: ["CMD", "python", "-c",
             "import urllib.request; urllib.request.urlopen('http://127.0.0.1:8000/api/v1/healthz', timeout=3)"]
      interval: 10s
      timeout: 5s
      retries: 5
      start_period: 20s
    restart: unless-stopped

  worker:
    # any number: `docker compose up --scale worker=N` (no container_name, no ports: replicas are alike)
    image: nacrelab:latest
    command: ["nacrelab", "worker"]
    environment:
      <<: *env
      NUMBA_NUM_THREADS: "${NACRELAB_WORKER_THREADS:-2}"
    volumes:
      - data:/data
    depends_on:
      redis:
        condition: service_healthy
      api:
        condition: service_healthy
    healthcheck:
      # this container's own Celery node answers a ping through the broker
      test: ["CMD", "python", "-c",
             "import socket, sys; from worker.celery_app import app; r = app.control.inspect(timeout=5).ping() or {}; sys.exit(0 if any(k.endswith('@' + socket.gethostname()) for k in r) else 1)"]
      interval: 30s
      timeout: 15s
      retries: 3
      start_period: 60s
    stop_grace_period: 30s
    restart: unless-stopped

volumes:
  data:
  redis-data:
  postgres-data:
