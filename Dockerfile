# syntax=docker/dockerfile:1
# crusher-cycle container: cargo-chef caches the dependency build in its own layer, the
# release binary runs on distroless (glibc, no shell) as a numeric non-root user.
# Build: docker build -t crusher-cycle:0.1.0 .      Run: docker run -p 8080:8080 crusher-cycle:0.1.0
# The only network the build uses is the crate registry (crates.io).

# Same toolchain as development and CI (rust-toolchain of this machine: 1.95).
ARG RUST_VERSION=1.95
FROM rust:${RUST_VERSION}-slim-bookworm AS chef
RUN cargo install cargo-chef --locked --version 0.1.78
WORKDIR /app

FROM chef AS planner
COPY . .
RUN cargo chef prepare --recipe-path recipe.json

FROM chef AS builder
COPY --from=planner /app/recipe.json recipe.json
# Dependencies only: this layer is reused until Cargo.toml / Cargo.lock change.
RUN cargo chef cook --release --locked --recipe-path recipe.json
COPY . .
RUN cargo build --release --locked --bin crusher-cycle \
    && install -m 0555 target/release/crusher-cycle /crusher-cycle

FROM gcr.io/distroless/cc-debian12:nonroot AS runtime
COPY --from=builder /crusher-cycle /usr/local/bin/crusher-cycle
# 65532 = distroless "nonroot"; numeric so Kubernetes can verify runAsNonRoot.
USER 65532:65532
ENV CRUSHER_ADDR=0.0.0.0:8080 \
    CRUSHER_LOG_FORMAT=json
EXPOSE 8080
ENTRYPOINT ["/usr/local/bin/crusher-cycle"]
CMD ["serve"]
