#!/usr/bin/env bash
# Set-up command 1: install what is missing, build, and start the server on the shipped
# weights (gRPC on :50051, Prometheus metrics on :9090). Extra arguments go to the server.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$(nproc)" --target equidiff_server equidiff_client
exec ./build/server/equidiff_server --weights model/weights/equidiff-us101.safetensors "$@"
