# Multi-stage build of the pegq server. Build from the repository root:
#   docker build -f docker/Dockerfile -t pegq .
FROM rust:1.95-bookworm AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock build.rs ./
COPY engine engine
# A workspace member (the Python package's binding crate): cargo resolves the workspace whole,
# though the image builds only the server.
COPY python python
COPY src src
COPY migrations migrations
COPY benches benches
RUN cargo build --release --locked --bin pegq

FROM debian:bookworm-slim
RUN useradd --system --uid 10001 --user-group --home-dir /data pegq \
    && mkdir -p /data && chown pegq:pegq /data
COPY --from=build /src/target/release/pegq /usr/local/bin/pegq
USER pegq
WORKDIR /data
# The database (and its WAL files) live on this volume.
VOLUME ["/data"]
ENV DATABASE_URL=sqlite:///data/pegq.db
EXPOSE 8080
STOPSIGNAL SIGTERM
ENTRYPOINT ["pegq"]
CMD ["serve", "--addr", "0.0.0.0:8080"]
