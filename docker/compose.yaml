# docker compose -f docker/compose.yaml up --build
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
volumes:
  pegq-data: {}
