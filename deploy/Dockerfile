# syntax=docker/dockerfile:1
# latentpick images. From the repository root:
#
#   docker build -f deploy/Dockerfile -t latentpick:server .                  # the server (default target)
#   docker build -f deploy/Dockerfile --target cell -t latentpick:cell .      # the cell daemon (hardware: no simulator)
#   docker build -f deploy/Dockerfile --target cell-sim -t latentpick:cell-sim .  # the same with the simulated cell (compose's demo cells)
#
# Three stages build, three stages run. The runtime images are Debian slim with
# no Rust toolchain and no Python: the server holds its binary, the pinned
# ONNX Runtime library (from PyPI's onnxruntime wheel) and the models; the
# cell holds only its binary and an example configuration. Both run as a
# non-root user and are configured by environment (LATENTPICK_*; see README).
# Where no registry can be pulled from, deploy/base-images.sh makes local
# stand-ins for the two base images and deploy/check-image.sh builds with them.

ARG RUST_IMAGE=docker.io/library/rust:1.95-slim-bookworm
ARG DEBIAN_IMAGE=docker.io/library/debian:bookworm-slim

# --- the ONNX Runtime library, unpacked from PyPI's wheel (no Python package is installed)
FROM ${DEBIAN_IMAGE} AS onnxruntime
RUN apt-get update \
 && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends python3-pip \
 && rm -rf /var/lib/apt/lists/*
COPY deploy/install-onnxruntime.sh /tmp/install-onnxruntime.sh
RUN bash /tmp/install-onnxruntime.sh /out

# --- the binaries
FROM ${RUST_IMAGE} AS build
WORKDIR /src
COPY Cargo.toml Cargo.lock rustfmt.toml ./
COPY api api
COPY src src
COPY tests tests
# Symbols stay (function names in backtraces); debug line tables go.
ENV CARGO_PROFILE_RELEASE_DEBUG=false CARGO_PROFILE_RELEASE_STRIP=debuginfo
RUN --mount=type=cache,target=/usr/local/cargo/registry \
    --mount=type=cache,target=/src/target \
    cargo build --release --locked -p server \
 && cargo build --release --locked -p cell --no-default-features \
 && mkdir -p /out/hardware /out/sim \
 && cp target/release/latentpick-server /out/ \
 && cp target/release/latentpick-cell /out/hardware/ \
 && cargo build --release --locked -p cell \
 && cp target/release/latentpick-cell /out/sim/

# --- the cell daemon: camera, arm, pick loop; no models, no ONNX Runtime, no simulator
FROM ${DEBIAN_IMAGE} AS cell
# dialout: the arm's serial port; video: the camera.
# Records go to /var/lib/latentpick/records: mount a volume there (a fresh
# named volume takes the folder's owner from the image).
RUN groupadd --system --gid 10002 latentpick-cell \
 && useradd --system --uid 10002 --gid 10002 --groups dialout,video \
      --home-dir /var/lib/latentpick --create-home --shell /usr/sbin/nologin latentpick-cell \
 && install -d -o latentpick-cell -g latentpick-cell /var/lib/latentpick/records
COPY --from=build /out/hardware/latentpick-cell /usr/local/bin/latentpick-cell
COPY deploy/cell.toml /etc/latentpick/cell.toml
ENV LATENTPICK_CELL_CONFIG=/etc/latentpick/cell.toml
WORKDIR /var/lib/latentpick
USER latentpick-cell
EXPOSE 9090
ENTRYPOINT ["/usr/local/bin/latentpick-cell"]
CMD ["run", "--log-format", "json"]

# --- the cell daemon with the simulated cell (camera.source = "sim"), for
# demonstrations and load tests without hardware
FROM cell AS cell-sim
COPY --from=build /out/sim/latentpick-cell /usr/local/bin/latentpick-cell

# --- the server (the default target)
FROM ${DEBIAN_IMAGE} AS server
RUN groupadd --system --gid 10001 latentpick \
 && useradd --system --uid 10001 --gid 10001 --no-create-home --shell /usr/sbin/nologin latentpick
# The runtime finds the library in ../lib beside its executable.
COPY --from=onnxruntime /out/libonnxruntime.so.1.32.0 /opt/latentpick/lib/libonnxruntime.so.1.32.0
COPY models/manifest.json models/detector.onnx models/encoder.onnx models/decoder.onnx models/templates.npy \
     /opt/latentpick/models/
# latentpick-server: the engine and the two fronts; no simulator, eval or plots.
COPY --from=build /out/latentpick-server /opt/latentpick/bin/latentpick-server
# MALLOC_ARENA_MAX: see server::MALLOC_ARENAS (RSS under load, the soak run).
ENV LATENTPICK_MODELS=/opt/latentpick/models \
    MALLOC_ARENA_MAX=2 \
    LATENTPICK_HTTP_ADDR=0.0.0.0:8080 \
    LATENTPICK_GRPC_ADDR=0.0.0.0:50051 \
    LATENTPICK_LOG_FORMAT=json
USER latentpick
EXPOSE 8080 50051
HEALTHCHECK --interval=10s --timeout=3s --start-period=30s --retries=3 \
  CMD ["/opt/latentpick/bin/latentpick-server", "healthcheck"]
ENTRYPOINT ["/opt/latentpick/bin/latentpick-server"]
CMD ["serve"]
