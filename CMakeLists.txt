cmake_minimum_required(VERSION 3.25)
project(equidiff_serve VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE AND NOT CMAKE_CONFIGURATION_TYPES)
  set(CMAKE_BUILD_TYPE Release CACHE STRING "Build type" FORCE)
endif()

option(EQUIDIFF_NATIVE "Tune for this machine's CPU (-march=native); binaries then only run on it" OFF)
option(EQUIDIFF_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(EQUIDIFF_TSAN "Build with ThreadSanitizer (scripts/test.sh runs the tests whose locks it can see: docs/testing.md)" OFF)
option(EQUIDIFF_BUILD_TESTS "Build the test suite" ON)
option(EQUIDIFF_BUILD_BENCH "Build the benchmarks" ON)
option(EQUIDIFF_FUZZ "Build the libFuzzer harnesses in tests/fuzz (clang with -fsanitize=fuzzer)" OFF)

# ccache, where installed, makes rebuilds in several build folders (Release, sanitizers) cheap.
find_program(EQUIDIFF_CCACHE ccache)
if(EQUIDIFF_CCACHE AND NOT CMAKE_CXX_COMPILER_LAUNCHER)
  set(CMAKE_CXX_COMPILER_LAUNCHER ${EQUIDIFF_CCACHE})
endif()

if(EQUIDIFF_NATIVE)
  add_compile_options(-march=native)
endif()
if(EQUIDIFF_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer -fno-sanitize-recover=all)
  add_link_options(-fsanitize=address,undefined)
endif()
if(EQUIDIFF_TSAN)
  add_compile_options(-fsanitize=thread -fno-omit-frame-pointer)
  add_link_options(-fsanitize=thread)
  # Debian's abseil and gRPC are built without TSan: every absl::Mutex and CondVar call in the
  # process (the project's, gRPC's, abseil's own) goes through tests/support/tsan_absl_mutex.cc,
  # which tells TSan about each lock. Its definitions interpose on abseil's: the executable
  # exports them, and the dynamic linker looks in the executable first.
  set(tsan_interposed _ZN4absl7debian35Mutex4LockEv _ZN4absl7debian35Mutex6UnlockEv _ZN4absl7debian35Mutex7TryLockEv
      _ZN4absl7debian35MutexD1Ev _ZN4absl7debian37CondVar4WaitEPNS0_5MutexE
      _ZN4absl7debian37CondVar15WaitWithTimeoutEPNS0_5MutexENS0_8DurationE
      _ZN4absl7debian37CondVar16WaitWithDeadlineEPNS0_5MutexENS0_4TimeE)
  foreach(symbol ${tsan_interposed})
    add_link_options(-Wl,--export-dynamic-symbol=${symbol})
  endforeach()
  find_package(absl REQUIRED)
  # An object library, so that the definitions are in every executable, also in one whose own
  # code takes no Mutex (gRPC's calls reach them all the same).
  add_library(equidiff_tsan_absl OBJECT tests/support/tsan_absl_mutex.cc)
  target_link_libraries(equidiff_tsan_absl PUBLIC absl::synchronization)
  link_libraries(equidiff_tsan_absl)
endif()

if(EQUIDIFF_FUZZ)
  # Coverage instrumentation in every library, so the fuzzer sees inside the code it drives.
  include(CheckCXXSourceCompiles)
  set(CMAKE_REQUIRED_LINK_OPTIONS -fsanitize=fuzzer)
  check_cxx_source_compiles("extern \"C\" int LLVMFuzzerTestOneInput(const char*, unsigned long) { return 0; }"
                            EQUIDIFF_HAVE_LIBFUZZER)
  unset(CMAKE_REQUIRED_LINK_OPTIONS)
  if(NOT EQUIDIFF_HAVE_LIBFUZZER)
    message(FATAL_ERROR "EQUIDIFF_FUZZ needs clang with libFuzzer (Debian: clang libclang-rt-14-dev; CXX=clang++)")
  endif()
  add_compile_options(-fsanitize=fuzzer-no-link)
endif()

find_package(Eigen3 3.4 REQUIRED NO_MODULE)
find_package(absl REQUIRED)
find_package(nlohmann_json 3 REQUIRED)
set(BLA_VENDOR OpenBLAS)
find_package(BLAS REQUIRED)

find_package(OpenSSL REQUIRED)
find_package(Protobuf REQUIRED)  # module mode: Debian's protobuf ships no CMake config
find_package(gRPC CONFIG REQUIRED)
find_package(spdlog REQUIRED)

add_subdirectory(model)
add_subdirectory(data)
add_subdirectory(eval)
add_subdirectory(proto)
add_subdirectory(server)
add_subdirectory(client)
if(EQUIDIFF_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()
if(EQUIDIFF_BUILD_BENCH)
  add_subdirectory(bench)
endif()
