# vapo-synth: the service (`serve`) and the batch worker (`batch`) in one image.
#
#   docker build -f docker/Dockerfile -t vapo-synth .
#   docker run -p 8080:8080 -v $PWD/data:/data -e VAPO_TOKENS=secret vapo-synth
#
# Build stage: the same release build the README gives (`cargo build --release --locked`).
FROM rust:1.89-bookworm AS build
WORKDIR /src
COPY . .
RUN cargo build --release --locked

# Runtime: the Vulkan loader and Mesa (lavapipe) for GPU-less nodes. On GPU nodes the NVIDIA container
# toolkit mounts the driver's Vulkan ICD when the graphics capability is requested (below); vapo-synth then
# picks the GPU before the software rasteriser (WGPU_ADAPTER_NAME / WGPU_BACKEND override the choice).
FROM debian:bookworm-slim
RUN apt-get update \
 && apt-get install -y --no-install-recommends mesa-vulkan-drivers libvulkan1 libegl1 ca-certificates \
 && rm -rf /var/lib/apt/lists/*
ENV NVIDIA_VISIBLE_DEVICES=all \
    NVIDIA_DRIVER_CAPABILITIES=graphics,compute,utility
COPY --from=build /src/target/release/vapo-synth /usr/local/bin/vapo-synth
EXPOSE 8080
VOLUME ["/data"]
ENTRYPOINT ["vapo-synth"]
CMD ["serve", "--data", "/data", "--addr", "0.0.0.0:8080", "--models-root", "/models"]
