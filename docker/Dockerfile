# Multi-stage build: a Debian 12 builder with the -dev packages, then a slim runtime image with
# only the runtime libraries, the server, the client and the shipped weights.
#   docker build -f docker/Dockerfile -t equidiff-serve .
#   docker run -p 50051:50051 -p 9090:9090 equidiff-serve
ARG BASE_IMAGE=debian:bookworm

FROM ${BASE_IMAGE} AS builder
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      build-essential cmake pkg-config ca-certificates \
      libeigen3-dev libabsl-dev nlohmann-json3-dev libopenblas-dev libssl-dev \
      libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc libspdlog-dev libcpp-httplib-dev \
    && rm -rf /var/lib/apt/lists/*
WORKDIR /src
COPY CMakeLists.txt ./
COPY model model
COPY data data
COPY eval eval
COPY proto proto
COPY server server
COPY client client
COPY bench bench
RUN cmake -S . -B /build -DCMAKE_BUILD_TYPE=Release -DEQUIDIFF_BUILD_TESTS=OFF -DEQUIDIFF_BUILD_BENCH=OFF \
    && cmake --build /build -j"$(nproc)" --target equidiff_server equidiff_client

FROM ${BASE_IMAGE}
RUN apt-get update && DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends \
      libgrpc++1.51 libprotobuf32 libopenblas0-pthread libspdlog1.10 libcpp-httplib0.11 libssl3 \
      libabsl20220623 \
    && rm -rf /var/lib/apt/lists/*
RUN useradd --system --uid 10001 --no-create-home equidiff
COPY --from=builder /build/server/equidiff_server /build/client/equidiff_client /usr/local/bin/
COPY model/weights /opt/equidiff/weights
USER equidiff
EXPOSE 50051 9090
HEALTHCHECK --interval=10s --timeout=4s --start-period=10s --retries=3 \
  CMD ["/usr/local/bin/equidiff_client", "health", "--address", "127.0.0.1:50051"]
ENTRYPOINT ["/usr/local/bin/equidiff_server", "--weights", "/opt/equidiff/weights/equidiff-us101.safetensors", \
            "--address", "0.0.0.0:50051", "--metrics_address", "0.0.0.0:9090"]
