# vapo-synth: the service (`serve`) and the batch worker (`batch`) in one image.
#
#   docker build -f docker/Dockerfile -t vapo-synth .
#   docker run -p 8080:8080 -v $PWD/data:/data -v $PWD/models:/models -e VAPO_TOKENS=secret vapo-synth
#
# The runtime runs as the unprivileged user `vapo` (uid/gid 10001): bind-mounted folders must be writable
# by that uid (e.g. `chown -R 10001:10001 data`), or pass `--user $(id -u):$(id -g)`. /models (the default
# `--models-root`) may be mounted read-only (`-v $PWD/models:/models:ro`). `.dockerignore` at the
# repository root keeps target/, .venv/, .git/ and other generated folders out of the build context.
#
# Build stage: the same release build the README gives (`cargo build --release --locked`).
FROM rust:1.89-bookworm AS build
# cmake builds libjpeg-turbo (the turbojpeg crate's bundled source); nasm gives it its x86 SIMD code.
RUN apt-get update \
 && apt-get install -y --no-install-recommends cmake nasm \
 && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY . .
RUN cargo build --release --locked

# Runtime: the Vulkan loader and Mesa (lavapipe) for GPU-less nodes. On GPU nodes the NVIDIA container
# toolkit mounts the driver's Vulkan ICD when the graphics capability is requested (below); vapo-synth then
# picks the GPU before the software rasteriser (WGPU_ADAPTER_NAME / WGPU_BACKEND override the choice).
# curl is only for the HEALTHCHECK.
FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1 libegl1 ca-certificates curl \
 && rm -rf /var/lib/apt/lists/*
# A fixed uid/gid so volume ownership is predictable across hosts. The folders are created and chowned
# before VOLUME declares them, so fresh named volumes start out owned by `vapo`.
RUN groupadd --system --gid 10001 vapo \
 && useradd --system --uid 10001 --gid vapo --create-home --home-dir /home/vapo \
        --shell /usr/sbin/nologin vapo \
 && mkdir -p /data /models \
 && chown vapo:vapo /data /models
ENV NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility
COPY --from=build /src/target/release/vapo-synth /usr/local/bin/vapo-synth
EXPOSE 8080
VOLUME ["/data", "/models"]
# vapo:vapo, given numerically so that Kubernetes' `runAsNonRoot` can verify it without /etc/passwd.
USER 10001:10001
# /healthz answers 200 while the job worker runs and 503 once it has stopped; `curl -f` fails on the 503.
# It checks `serve` only: a one-off `batch` container reports unhealthy (run those with --no-healthcheck).
HEALTHCHECK --interval=30s --timeout=5s --start-period=20s --retries=3 \
    CMD curl -fsS --max-time 4 -o /dev/null http://127.0.0.1:8080/healthz || exit 1
ENTRYPOINT ["vapo-synth"]
CMD ["serve", "--data", "/data", "--addr", "0.0.0.0:8080", "--models-root", "/models"]
