#!/usr/bin/env bash
# The test command: a Release build with the full suite (C++ tests, the PyTorch twin's tests, the
# training-at-scale tests, the parity-fixture regeneration, the Python clients, the docs' links),
# then an ASan + UBSan build running the C++ suite again (the pure-Python tests are not rerun
# there), then a ThreadSanitizer build of the tests whose synchronisation it can see
# (docs/testing.md#threadsanitizer), then a short libFuzzer run of each input parser under ASan +
# UBSan (clang).
set -euo pipefail
cd "$(dirname "$0")/.."
jobs=$(nproc)
cmake -S . -B build -DCMAKE_BUILD_TYPE=Release
cmake --build build -j"$jobs"
ctest --test-dir build --output-on-failure
cmake -S . -B build-asan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DEQUIDIFF_SANITIZE=ON -DEQUIDIFF_BUILD_BENCH=OFF
cmake --build build-asan -j"$jobs"
ASAN_OPTIONS=detect_leaks=1:abort_on_error=1 UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1 \
  ctest --test-dir build-asan --output-on-failure \
  -E "pytorch_twin_tests|parity_fixture_regenerate|parity_test_fresh_fixture|training_scale_tests|sumo_pipeline_test|docs_links_test"
# ThreadSanitizer: the scheduler (every absl::Mutex call in the process annotated for TSan by
# tests/support/tsan_absl_mutex.cc), the completion thread, the step threads' worker pool, the
# lifecycle states and the signal inbox. Not the server and client tests: gRPC's lock-free code is
# compiled without TSan in Debian, invisible to it (docs/testing.md#threadsanitizer).
tsan_tests=(completion_executor_test batching_test scheduler_test admission_test lifecycle_test signal_inbox_test)
cmake -S . -B build-tsan -DCMAKE_BUILD_TYPE=RelWithDebInfo -DEQUIDIFF_TSAN=ON -DEQUIDIFF_BUILD_BENCH=OFF
cmake --build build-tsan -j"$jobs" --target "${tsan_tests[@]}"
TSAN_OPTIONS=halt_on_error=1:second_deadlock_stack=1 \
  ctest --test-dir build-tsan --output-on-failure -R "^($(IFS='|'; echo "${tsan_tests[*]}"))\$"
# Fuzzing: 5 s per harness from its seed corpus (longer runs: bash bench/fuzz.sh SECONDS).
JOBS=$jobs bash bench/fuzz.sh 5
