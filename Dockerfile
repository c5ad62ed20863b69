# syntax=docker/dockerfile:1
#
# The study server in a container: what the README's `cargo run --release --
# serve` does, with the data on a volume.
#
#   docker build -t exemplar .
#   docker run -d --name exemplar -p 127.0.0.1:3000:3000 -v exemplar-data:/data \
#       -e EXEMPLAR_ADMIN_TOKEN=... exemplar
#
# The first start precomputes the domain into /data/cache (about 45 s on two
# cores; the health check allows 5 minutes), later starts load it in a
# second. Put an HTTPS reverse proxy in front (deploy/Caddyfile) and set
# EXEMPLAR_TRUST_FORWARDED_FOR=1 so that the per-address arrival limit sees
# the participants' addresses, not the proxy's. The study's configuration and
# texts live on the volume too (relative paths are from /data): put
# study.toml and consent.md there, start with -e EXEMPLAR_CONFIG=/data/study.toml,
# and check it with `docker exec exemplar exemplar preflight`.

FROM rust:1.95-slim-trixie AS build
WORKDIR /src
# No debug info in the image's binary (the repository's release profile
# keeps line tables for profiling).
ENV CARGO_PROFILE_RELEASE_DEBUG=0 \
    CARGO_TERM_COLOR=never \
    EXEMPLAR_SKIP_BROWSER=1
COPY . .
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked --bin exemplar \
    && install -m 0755 target/release/exemplar /usr/local/bin/exemplar

FROM debian:trixie-slim
# A system user without a shell or a home of its own; it owns only /data.
RUN groupadd --system --gid 10001 exemplar \
    && useradd --system --uid 10001 --gid exemplar --home-dir /data \
        --no-create-home --shell /usr/sbin/nologin exemplar \
    && mkdir -p /data \
    && chown exemplar:exemplar /data
COPY --from=build /usr/local/bin/exemplar /usr/local/bin/exemplar
COPY docs/study.example.toml /usr/local/share/exemplar/study.example.toml
COPY docs/go-live.example.toml /usr/local/share/exemplar/go-live.example.toml
ENV EXEMPLAR_BIND=0.0.0.0:3000 \
    EXEMPLAR_DB=/data/exemplar.db \
    EXEMPLAR_CACHE_DIR=/data/cache \
    EXEMPLAR_LOG_JSON=1
USER exemplar:exemplar
WORKDIR /data
VOLUME ["/data"]
EXPOSE 3000
# Slim images have no curl: the binary asks its own /readyz.
HEALTHCHECK --interval=15s --timeout=10s --start-period=300s --retries=3 \
    CMD ["exemplar", "healthcheck", "--url", "http://127.0.0.1:3000", "--timeout-secs", "5"]
STOPSIGNAL SIGTERM
ENTRYPOINT ["exemplar"]
CMD ["serve"]
