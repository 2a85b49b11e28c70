# One machine, embedded SQLite:
#   docker compose -f docker/compose.yaml up --build pegq
# Many workers sharing PostgreSQL (an API process and N worker processes):
#   docker compose -f docker/compose.yaml --profile cluster up --build --scale worker=4
services:
  pegq:
    build:
      context: ..
      dockerfile: docker/Dockerfile
    ports:
      # Published on loopback only; set PEGQ_API_TOKEN before publishing it wider.
      - "127.0.0.1:8080:8080"
    environment:
      PEGQ_API_TOKEN: ${PEGQ_API_TOKEN:-}
      RUST_LOG: ${RUST_LOG:-info}
    volumes:
      - pegq-data:/data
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
    environment:
      DATABASE_URL: postgres://pegq:${PEGQ_DB_PASSWORD:-pegq}@postgres:5432/pegq
      PEGQ_API_TOKEN: ${PEGQ_API_TOKEN:-}
      RUST_LOG: ${RUST_LOG:-info}
    depends_on:
      postgres: { condition: service_healthy }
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
    stop_grace_period: 60s
    restart: unless-stopped

volumes:
  pegq-data: {}
  pegq-postgres: {}
