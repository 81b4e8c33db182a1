# NacreLab on one lab server (docs/operations.md, "Lab server"):
#   make secrets                                   (secrets/postgres_password, secrets/redis_password)
#   cp .env.example .env                           (NACRELAB_SITE, NACRELAB_TLS; optional)
#   docker compose up -d --scale worker=4
# First user:  docker compose exec api nacrelab user add NAME --admin   (prints the token)
# Dashboard:   https://<NACRELAB_SITE>/   (the proxy publishes 443, and 80 only to redirect there;
#              the API, Redis and PostgreSQL publish nothing)
name: nacrelab

x-env: &env
  NACRELAB_DATA_DIR: /data
  # no password in a URL: contract.config inserts the one of *_PASSWORD_FILE (a compose secret)
  REDIS_URL: redis://redis:6379/0
  REDIS_PASSWORD_FILE: /run/secrets/redis_password
  NACRELAB_MAX_JOB_WALL_S: "86400"
  NACRELAB_MAX_WALL_TIME_S: "86400"

secrets:
  # files next to this one (ignored by git; `make secrets` writes random ones); the path is relative
  # to this file, NACRELAB_SECRETS_DIR moves the folder
  postgres_password:
    file: ${NACRELAB_SECRETS_DIR:-./secrets}/postgres_password
  redis_password:
    file: ${NACRELAB_SECRETS_DIR:-./secrets}/redis_password

services:
  proxy:
    # TLS in front of the API (deploy/Caddyfile): Caddy's internal CA for a LAN host, or ACME for a
    # real domain; port 80 only redirects to https (and answers ACME's HTTP challenge)
    image: caddy:2.10.2-alpine
    environment:
      NACRELAB_SITE: ${NACRELAB_SITE:-localhost}
      NACRELAB_TLS: ${NACRELAB_TLS:-internal}
    ports:
      - "443:443"
      - "80:80"
    volumes:
      - ./deploy/Caddyfile:/etc/caddy/Caddyfile:ro
      - caddy-data:/data      # certificates and the internal CA's root (keep it: clients trust it)
      - caddy-config:/config
    depends_on:
      api:
        condition: service_healthy
    healthcheck:
      # Caddy's admin endpoint, inside the container only
      test: ["CMD", "wget", "-q", "-O", "/dev/null", "http://127.0.0.1:2019/config/"]
      interval: 10s
      timeout: 3s
      retries: 5
    restart: unless-stopped

  redis:
    image: redis:7.4-alpine
    # requirepass from the secret, through a config file only redis can read (not on the command line);
    # the image's entrypoint then drops to the redis user. AOF persistence (fsync every second) and no
    # eviction: a queued task must never be dropped.
    command:
      - sh
      - -c
      - >-
        umask 077 &&
        printf 'requirepass "%s"\n' "$$(cat /run/secrets/redis_password)" > /tmp/redis-auth.conf &&
        chown redis:redis /tmp/redis-auth.conf &&
        exec docker-entrypoint.sh redis-server /tmp/redis-auth.conf
        --appendonly yes --appendfsync everysec --maxmemory-policy noeviction --save 60 1
    secrets:
      - redis_password
    volumes:
      - redis-data:/data
    healthcheck:
      test: ["CMD-SHELL", "REDISCLI_AUTH=\"$$(cat /run/secrets/redis_password)\" redis-cli ping | grep -q PONG"]
      interval: 5s
      timeout: 3s
      retries: 10
    restart: unless-stopped

  postgres:
    image: postgres:16-alpine
    environment:
      POSTGRES_USER: nacrelab
      # read once, when the volume is first initialized (changing it later: docs/operations.md)
      POSTGRES_PASSWORD_FILE: /run/secrets/postgres_password
      POSTGRES_DB: nacrelab
    secrets:
      - postgres_password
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
    # behind the proxy: X-Forwarded-For/-Proto are trusted from the compose network (nothing else
    # reaches this port: it is not published)
    command: ["uvicorn", "backend.main:app", "--host", "0.0.0.0", "--port", "8000",
              "--proxy-headers", "--forwarded-allow-ips", "*"]
    environment:
      <<: *env
      DATABASE_URL: postgresql+psycopg://nacrelab@postgres:5432/nacrelab
      DATABASE_PASSWORD_FILE: /run/secrets/postgres_password
    secrets:
      - postgres_password
      - redis_password
    volumes:
      - data:/data
    expose:
      - "8000"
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
    # any number: `docker compose up --scale worker=N` (no container_name, no ports: replicas are alike);
    # the workers use Redis and the data volume, not the database
    image: nacrelab:latest
    command: ["nacrelab", "worker"]
    environment:
      <<: *env
      NUMBA_NUM_THREADS: "${NACRELAB_WORKER_THREADS:-2}"
    secrets:
      - redis_password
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
  caddy-data:
  caddy-config:
