# One machine, embedded SQLite (no variables needed; docker/.env selects the single profile):
#   docker compose -f docker/compose.yaml up --build
# Many workers sharing PostgreSQL (only PostgreSQL, the API and the workers start):
#   docker compose -f docker/compose.yaml --profile cluster up --build --scale worker=4
# Tokens: put PEGQ_API_TOKEN=... (and PEGQ_READ_TOKEN=...) in docker/pegq.env (see
# pegq.env.example). Without that file no token is passed and the API is open, so it is
# published on loopback only. PEGQ_DB_PASSWORD sets PostgreSQL's password (default pegq).
name: pegq
services:
  pegq:
    profiles: [single]
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      - "127.0.0.1:8080:8080"
    env_file:
      - path: pegq.env
        required: false
    environment:
      RUST_LOG: ${RUST_LOG:-info}
    volumes:
      - pegq-data:/data
    healthcheck:
      test: ["CMD", "pegq", "healthcheck", "--url", "http://127.0.0.1:8080"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s
    # Graceful shutdown checkpoints running jobs; give it time.
    stop_grace_period: 60s
    restart: unless-stopped

  postgres:
    profiles: [cluster]
    image: postgres:15
    environment:
      POSTGRES_USER: pegq
      POSTGRES_PASSWORD: ${PEGQ_DB_PASSWORD:-pegq}
      POSTGRES_DB: pegq
    volumes:
      - pegq-postgres:/var/lib/postgresql/data
    healthcheck:
      test: ["CMD-SHELL", "pg_isready -U pegq -d pegq"]
      interval: 2s
      retries: 30
    restart: unless-stopped

  api:
    profiles: [cluster]
    build:
      context: ..
      dockerfile: docker/Dockerfile
    command: ["serve", "--addr", "0.0.0.0:8080", "--api-only"]
    ports:
      - "127.0.0.1:8081:8080"
    env_file:
      - path: pegq.env
        required: false
    environment:
      DATABASE_URL: postgres://pegq:${PEGQ_DB_PASSWORD:-pegq}@postgres:5432/pegq
      RUST_LOG: ${RUST_LOG:-info}
    depends_on:
      postgres: { condition: service_healthy }
    healthcheck:
      test: ["CMD", "pegq", "healthcheck", "--url", "http://127.0.0.1:8080"]
      interval: 10s
      timeout: 5s
      retries: 3
      start_period: 10s
    restart: unless-stopped

  worker:
    profiles: [cluster]
    build:
      context: ..
      dockerfile: docker/Dockerfile
    # Each replica registers under its container's host name; SIGTERM checkpoints its jobs and
    # hands them back to the others.
    command: ["worker"]
    environment:
      DATABASE_URL: postgres://pegq:${PEGQ_DB_PASSWORD:-pegq}@postgres:5432/pegq
      RUST_LOG: ${RUST_LOG:-info}
    depends_on:
      postgres: { condition: service_healthy }
    # A worker has no HTTP port: healthy while it reaches the database it works from.
    healthcheck:
      test: ["CMD", "pegq", "healthcheck", "--database"]
      interval: 10s
      timeout: 5s
      retries: 3
    stop_grace_period: 60s
    restart: unless-stopped

volumes:
  pegq-data: {}
  pegq-postgres: {}
