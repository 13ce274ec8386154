#!/usr/bin/env bash
# Installs the Debian 12 packages of one or more profiles (idempotent; docs/install-profiles.md):
#   serve  building and running the server and the C++ client (what CMakeLists.txt finds)
#   train  the PyTorch trainer (training/train.py); its datasets come from build_dataset (serve)
#   sim    SUMO and the simulation scripts (scripts/simulate.sh, scripts/calibrate.sh)
#   test   everything the whole suite (scripts/test.sh) needs: every profile above, the test
#          frameworks, clang (fuzzing), Chromium with Node.js/npm (the browser test), curl (the
#          HTTP API's curl test)
# usage: scripts/install-deps.sh [--simulate] [serve|train|sim|test]...   (no argument: test)
#   --simulate: apt-get's dry run (lists the "Inst" lines, installs nothing)
set -euo pipefail

serve_pkgs=(build-essential cmake pkg-config
  libeigen3-dev libabsl-dev nlohmann-json3-dev libopenblas-dev libssl-dev
  libgrpc++-dev libprotobuf-dev protobuf-compiler protobuf-compiler-grpc libspdlog-dev
  libcpp-httplib-dev)
train_pkgs=(python3 python3-numpy python3-torch)
sim_pkgs=(sumo sumo-tools python3 python3-numpy python3-matplotlib)
test_pkgs=("${serve_pkgs[@]}" "${train_pkgs[@]}" "${sim_pkgs[@]}"
  git ca-certificates libgtest-dev libgmock-dev openssl clang libclang-rt-14-dev
  python3-pytest python3-grpcio python3-protobuf python3-yaml python3-pip python3-setuptools python3-wheel
  chromium curl)
# Debian's npm conflicts with a Node.js that bundles its own npm (NodeSource's nodejs, as on some
# CI machines): the Debian pair is added only where no npm command exists yet.
command -v npm >/dev/null 2>&1 || test_pkgs+=(nodejs npm)

simulate=()
if [ "${1:-}" = --simulate ]; then simulate=(--simulate); shift; fi
[ $# -gt 0 ] || set -- test
pkgs=()
for profile in "$@"; do
  case "$profile" in
    serve) pkgs+=("${serve_pkgs[@]}") ;;
    train) pkgs+=("${train_pkgs[@]}") ;;
    sim)   pkgs+=("${sim_pkgs[@]}") ;;
    test)  pkgs+=("${test_pkgs[@]}") ;;
    -h|--help) sed -n '2,9p' "$0" | sed 's/^# \{0,1\}//'; exit 0 ;;
    *) echo "install-deps.sh: unknown profile '$profile' (serve, train, sim or test)" >&2; exit 2 ;;
  esac
done
# Each package once, in the order first named.
declare -A seen=()
unique=()
for p in "${pkgs[@]}"; do
  [ -n "${seen[$p]:-}" ] || { seen[$p]=1; unique+=("$p"); }
done
pkgs=("${unique[@]}")

SUDO=""
[ "$(id -u)" -eq 0 ] || SUDO=sudo
$SUDO apt-get update -qq
if [ ${#simulate[@]} -gt 0 ]; then
  apt-get install --simulate --no-install-recommends "${pkgs[@]}"
else
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${pkgs[@]}"
fi
