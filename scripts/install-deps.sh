#!/usr/bin/env bash
# Installs the Debian 12 packages the project builds and tests with (idempotent).
set -euo pipefail
SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
$SUDO apt-get update -qq
DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends \
  build-essential cmake git ca-certificates \
  libeigen3-dev libabsl-dev nlohmann-json3-dev libopenblas-dev libssl-dev \
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc libspdlog-dev \
  libcpp-httplib-dev pkg-config \
  libgtest-dev libgmock-dev openssl clang libclang-rt-14-dev \
  python3 python3-numpy python3-torch python3-pytest python3-grpcio python3-protobuf \
  sumo sumo-tools python3-matplotlib
