#!/usr/bin/env bash
# Set-up command 1: install what is missing (the serve profile only, docs/install-profiles.md),
# build, and start the server on the shipped weights (gRPC on :50051, Prometheus metrics on :9090).
# Extra arguments go to the server.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/install-deps.sh serve
# The test suite needs GoogleTest, which the serve profile does not install: configure it only
# where it is present (a machine with the test profile), so both kinds of machine configure.
if dpkg-query -W -f='${Status}' libgtest-dev 2>/dev/null | grep -q "ok installed"; then
  tests=ON
else
  tests=OFF
fi
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release -DEQUIDIFF_BUILD_TESTS=$tests
cmake --build build -j"$(nproc)" --target equidiff_server equidiff_client
exec ./build/server/equidiff_server --weights model/weights/equidiff-us101.safetensors "$@"
