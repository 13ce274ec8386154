set(EQUIDIFF_FIXTURE_DIR ${CMAKE_CURRENT_SOURCE_DIR}/fixtures)
add_library(equidiff_test_support STATIC support/test_scenes.cc)
target_include_directories(equidiff_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(equidiff_test_support PUBLIC equidiff_model GTest::gtest GTest::gmock nlohmann_json::nlohmann_json)
target_compile_definitions(equidiff_test_support PUBLIC EQUIDIFF_FIXTURE_DIR="${EQUIDIFF_FIXTURE_DIR}")

function(equidiff_test name)
  add_executable(${name} ${name}.cc)
  target_link_libraries(${name} PRIVATE equidiff_test_support GTest::gtest_main)
  add_test(NAME ${name} COMMAND ${name})
endfunction()

equidiff_test(safetensors_test)
equidiff_test(schedule_test)
equidiff_test(equivariance_test)
equidiff_test(parity_test)
equidiff_test(batching_test)
# Counts malloc calls made from our code (Eigen included) during the diffusion loop.
add_library(equidiff_malloc_counter STATIC support/malloc_counter.cc)
target_include_directories(equidiff_malloc_counter PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(batching_test PRIVATE equidiff_malloc_counter)
target_link_options(batching_test PRIVATE -Wl,--wrap=malloc)
# Every instruction-set version of the fp32 kernels (equidiff/kernel_isa.h), not only the one this
# CPU picks: parity with PyTorch, equivariance, bit-identical batching and the kernels against
# their references again under each lower
# level. On a CPU without a level the run uses the best it has (and batching_test's
# KernelIsa test says so by skipping).
# The vector kernels against double-precision references, at sizes with vector tails.
equidiff_test(kernels_test)
target_include_directories(kernels_test PRIVATE ${CMAKE_SOURCE_DIR}/model/src)
foreach(isa avx2 baseline)
  foreach(t parity_test equivariance_test batching_test kernels_test)
    add_test(NAME ${t}_${isa}_kernels COMMAND ${t})
    set_tests_properties(${t}_${isa}_kernels PROPERTIES ENVIRONMENT "EQUIDIFF_KERNELS=${isa}")
  endforeach()
endforeach()
# The bf16 path (docs/precision.md): kernel, batching within bf16, bf16 vs fp32, fallback, flags.
equidiff_test(precision_test)
target_link_libraries(precision_test PRIVATE spdlog::spdlog equidiff_malloc_counter)
target_link_options(precision_test PRIVATE -Wl,--wrap=malloc)
target_compile_definitions(precision_test PRIVATE
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors"
  EQUIDIFF_SERVER_BIN="$<TARGET_FILE:equidiff_server>" EQUIDIFF_EVAL_BIN="$<TARGET_FILE:equidiff_eval_tool>")
add_dependencies(precision_test equidiff_server equidiff_eval_tool)
# The int8 path (docs/precision.md): kernel, batching within int8, int8 vs fp32, fallback.
equidiff_test(int8_test)
target_link_libraries(int8_test PRIVATE spdlog::spdlog equidiff_malloc_counter)
target_link_options(int8_test PRIVATE -Wl,--wrap=malloc)
target_compile_definitions(int8_test PRIVATE
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors")

# When PyTorch is installed, regenerate the parity fixture from the twin's current code and
# check (a) it equals the committed one and (b) the C++ engine matches the fresh one too, so
# the fixture cannot drift from the code.
find_program(DEBIAN_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(DEBIAN_PYTHON)
  execute_process(COMMAND ${DEBIAN_PYTHON} -c "import torch" RESULT_VARIABLE torch_missing OUTPUT_QUIET ERROR_QUIET)
  if(torch_missing EQUAL 0)
    set(fresh ${CMAKE_CURRENT_BINARY_DIR}/fresh_fixture)
    add_test(NAME parity_fixture_regenerate
      COMMAND ${DEBIAN_PYTHON} ${CMAKE_SOURCE_DIR}/training/tools/check_parity_fixture.py
              ${EQUIDIFF_FIXTURE_DIR} ${fresh})
    set_tests_properties(parity_fixture_regenerate PROPERTIES FIXTURES_SETUP fresh_fixture)
    add_test(NAME parity_test_fresh_fixture COMMAND parity_test)
    set_tests_properties(parity_test_fresh_fixture PROPERTIES
      FIXTURES_REQUIRED fresh_fixture ENVIRONMENT "EQUIDIFF_FIXTURE_DIR=${fresh}")
    add_test(NAME pytorch_twin_tests
      COMMAND ${DEBIAN_PYTHON} -m pytest -q ${CMAKE_SOURCE_DIR}/training/tests
      WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}/training)
  else()
    message(STATUS "PyTorch not found for ${DEBIAN_PYTHON}: twin tests and fixture regeneration skipped")
  endif()
endif()

# Data pipeline tests on the real NGSIM subset shipped in the shared data folder (or
# EQUIDIFF_NGSIM_SUBSET given to cmake).
set(EQUIDIFF_NGSIM_SUBSET "${CMAKE_SOURCE_DIR}/../shared/data/ngsim/us101-trajectories-0750am-0805am-subset.txt"
    CACHE FILEPATH "the real NGSIM US-101 subset")
# The evaluator's protocol statistics (intervals over vehicles, heading frame, averaging term).
add_executable(scene_errors_test scene_errors_test.cc)
target_link_libraries(scene_errors_test PRIVATE equidiff_eval GTest::gtest GTest::gtest_main)
add_test(NAME scene_errors_test COMMAND scene_errors_test)
# The evaluator end to end: per-scene output against its summary, calibration under rotation.
find_program(EVAL_TEST_PYTHON NAMES python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(EVAL_TEST_PYTHON)
  add_test(NAME eval_tool_test COMMAND ${EVAL_TEST_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/eval_tool_test.py)
  set_tests_properties(eval_tool_test PROPERTIES ENVIRONMENT
    "EQUIDIFF_BUILD_DATASET=$<TARGET_FILE:build_dataset>;EQUIDIFF_EVAL=$<TARGET_FILE:equidiff_eval_tool>;EQUIDIFF_WEIGHTS=${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors;EQUIDIFF_NGSIM_SUBSET=${EQUIDIFF_NGSIM_SUBSET}")
endif()

foreach(t ngsim_reader_test sample_builder_test)
  add_executable(${t} ${t}.cc)
  target_link_libraries(${t} PRIVATE equidiff_data GTest::gtest GTest::gmock GTest::gtest_main)
  target_compile_definitions(${t} PRIVATE EQUIDIFF_NGSIM_SUBSET="${EQUIDIFF_NGSIM_SUBSET}")
  add_test(NAME ${t} COMMAND ${t})
endforeach()

# Training at scale (docs/training-at-scale.md): two gloo processes against one, resume under DDP,
# memory-mapped datasets, and the full-NGSIM recipe end to end on a small export-layout CSV made
# from the real subset (this build's build_dataset, evaluator, server and client).
if(DEBIAN_PYTHON AND torch_missing EQUAL 0)
  add_test(NAME training_scale_tests
    COMMAND ${DEBIAN_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_SOURCE_DIR}/training/scale_tests
    WORKING_DIRECTORY ${CMAKE_SOURCE_DIR}/training)
  set_tests_properties(training_scale_tests PROPERTIES TIMEOUT 1200
    ENVIRONMENT "EQUIDIFF_BUILD_DIR=${CMAKE_BINARY_DIR};EQUIDIFF_NGSIM_SUBSET=${EQUIDIFF_NGSIM_SUBSET}")
endif()

# The SUMO side of the data pipeline: converter cases and a short real SUMO run of both sites
# through the converter and build_dataset (Debian's sumo, numpy).
find_program(SUMO_BIN sumo)
if(DEBIAN_PYTHON AND SUMO_BIN)
  add_test(NAME sumo_pipeline_test
    COMMAND ${DEBIAN_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_SOURCE_DIR}/data/sumo/tests)
  set_tests_properties(sumo_pipeline_test PROPERTIES ENVIRONMENT "EQUIDIFF_BUILD_DATASET=$<TARGET_FILE:build_dataset>")
else()
  message(STATUS "sumo not found: the SUMO pipeline test is skipped")
endif()

# The real gRPC server on loopback.
add_executable(server_test server_test.cc)
target_link_libraries(server_test PRIVATE equidiff_server_lib equidiff_test_support GTest::gmock GTest::gtest_main)
target_compile_definitions(server_test PRIVATE
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors")
add_test(NAME server_test COMMAND server_test)

add_executable(server_hardening_test server_hardening_test.cc)
target_link_libraries(server_hardening_test PRIVATE equidiff_server_lib equidiff_test_support GTest::gmock GTest::gtest_main)
target_compile_definitions(server_hardening_test PRIVATE
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors")
add_test(NAME server_hardening_test COMMAND server_hardening_test)

# A test `name`.cc that runs the equidiff_server binary as a child process
# (support/server_process.h). server_process.cc is compiled into each such test because the
# binary's path, EQUIDIFF_SERVER_BIN, is the test's own compile definition; the server is built
# before the test.
function(equidiff_server_process_test name)
  add_executable(${name} ${name}.cc support/server_process.cc)
  target_include_directories(${name} PRIVATE ${CMAKE_CURRENT_SOURCE_DIR})
  target_compile_definitions(${name} PRIVATE EQUIDIFF_SERVER_BIN="$<TARGET_FILE:equidiff_server>")
  add_dependencies(${name} equidiff_server)
  add_test(NAME ${name} COMMAND ${name})
endfunction()

# equidiff_server as a child process (exit codes, descriptor exhaustion under a low RLIMIT_NOFILE).
equidiff_server_process_test(server_process_test)
target_link_libraries(server_process_test PRIVATE equidiff_proto gRPC::grpc++ GTest::gmock GTest::gtest_main)
target_compile_definitions(server_process_test PRIVATE
  EQUIDIFF_FIXTURE_WEIGHTS="${EQUIDIFF_FIXTURE_DIR}/parity_weights.safetensors")

# TLS and mutual TLS with certificates openssl makes at test time.
find_program(OPENSSL_BIN openssl)
if(OPENSSL_BIN)
  add_executable(tls_test tls_test.cc)
  target_link_libraries(tls_test PRIVATE equidiff_server_lib equidiff_client_lib equidiff_test_support GTest::gmock
                        GTest::gtest_main)
  target_compile_definitions(tls_test PRIVATE EQUIDIFF_MAKE_CERTS="${CMAKE_CURRENT_SOURCE_DIR}/tls/make_certs.sh"
                             EQUIDIFF_CLIENT_BIN="$<TARGET_FILE:equidiff_client>")
  add_dependencies(tls_test equidiff_client)
  add_test(NAME tls_test COMMAND tls_test)
else()
  message(STATUS "openssl not found: the TLS test is skipped")
endif()

# The scheduler alone on a manual clock (no gRPC, no sleeping on the wall clock).
# The server's default threads from the affinity mask and the cgroup CPU quota.
add_executable(cpu_budget_test cpu_budget_test.cc)
target_link_libraries(cpu_budget_test PRIVATE equidiff_server_lib GTest::gtest_main)
add_test(NAME cpu_budget_test COMMAND cpu_budget_test)
add_executable(completion_executor_test completion_executor_test.cc)
target_link_libraries(completion_executor_test PRIVATE equidiff_scheduler GTest::gtest_main)
add_test(NAME completion_executor_test COMMAND completion_executor_test)

add_executable(scheduler_test scheduler_test.cc)
target_link_libraries(scheduler_test PRIVATE equidiff_scheduler equidiff_test_support GTest::gmock GTest::gtest_main)
add_test(NAME scheduler_test COMMAND scheduler_test)

# Admission on the manual clock (its estimates, its one formula, idle gaps, stalls, bursts) and a
# seeded simulation of thousands of arrivals against the real policy.
add_executable(admission_test admission_test.cc admission_simulation_test.cc)
target_link_libraries(admission_test PRIVATE equidiff_scheduler equidiff_test_support GTest::gmock GTest::gtest_main)
add_test(NAME admission_test COMMAND admission_test)
# Every flag the server binary defines (read from its --help) has a description and is in docs/.
add_test(NAME server_flags_test COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server_flags_test.py
         $<TARGET_FILE:equidiff_server>)

# The server's folders keep to their dependency rules (server/CMakeLists.txt).
add_test(NAME server_layout_test COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/server_layout_test.py)

# The same through the real server process on the shipped weights: after idle, after kill -STOP.
equidiff_server_process_test(admission_process_test)
target_link_libraries(admission_process_test PRIVATE equidiff_client_lib equidiff_test_support equidiff_proto gRPC::grpc++
                      GTest::gtest_main)
target_compile_definitions(admission_process_test PRIVATE
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors"
  EQUIDIFF_SCENE="${CMAKE_SOURCE_DIR}/examples/scenes/us101-test-0.json")

# The same samples in any frame (rotated 37 degrees, shifted by state-plane-sized offsets), in
# fp32, bf16 and int8, through the real server on real US-101 targets.
equidiff_server_process_test(frame_invariance_test)
target_link_libraries(frame_invariance_test PRIVATE equidiff_client_lib equidiff_test_support equidiff_data equidiff_proto gRPC::grpc++
                      GTest::gtest_main)
target_compile_definitions(frame_invariance_test PRIVATE
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors"
  EQUIDIFF_NGSIM_SUBSET="${EQUIDIFF_NGSIM_SUBSET}")

add_executable(client_test client_test.cc)
target_link_libraries(client_test PRIVATE equidiff_client_lib equidiff_server_lib equidiff_test_support GTest::gmock GTest::gtest_main)
add_test(NAME client_test COMMAND client_test)

# The Python example client (Debian's python3-grpcio) against the real server.
if(DEBIAN_PYTHON)
  execute_process(COMMAND ${DEBIAN_PYTHON} -c "import grpc" RESULT_VARIABLE grpc_missing OUTPUT_QUIET ERROR_QUIET)
  find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
  if(grpc_missing EQUAL 0 AND GRPC_PYTHON_PLUGIN)
    set(py_stubs ${CMAKE_CURRENT_BINARY_DIR}/python_stubs)
    add_custom_command(
      OUTPUT ${py_stubs}/equidiff/v1/equidiff_pb2.py ${py_stubs}/equidiff/v1/equidiff_pb2_grpc.py
      COMMAND ${CMAKE_COMMAND} -E make_directory ${py_stubs}
      COMMAND ${Protobuf_PROTOC_EXECUTABLE} -I ${CMAKE_SOURCE_DIR}/proto --python_out=${py_stubs} --grpc_out=${py_stubs}
              --plugin=protoc-gen-grpc=${GRPC_PYTHON_PLUGIN} ${CMAKE_SOURCE_DIR}/proto/equidiff/v1/equidiff.proto
      DEPENDS ${CMAKE_SOURCE_DIR}/proto/equidiff/v1/equidiff.proto
      COMMENT "Generating Python stubs from equidiff.proto")
    add_custom_target(python_stubs ALL DEPENDS ${py_stubs}/equidiff/v1/equidiff_pb2.py)
    add_test(NAME python_example_client
      COMMAND ${DEBIAN_PYTHON} ${CMAKE_SOURCE_DIR}/client/python/test_example_client.py
              $<TARGET_FILE:equidiff_server> ${py_stubs} ${EQUIDIFF_FIXTURE_DIR}/parity_weights.safetensors
              ${CMAKE_SOURCE_DIR}/examples/scenes/us101-test-0.json)
  else()
    message(STATUS "python3-grpcio or grpc_python_plugin missing: Python example client test skipped")
  endif()
endif()

# The Python client library and the load test's HTML page against the real server with the
# shipped weights (client/python/tests).
if(DEBIAN_PYTHON AND EQUIDIFF_PYTHON_CLIENT_DIR)
  execute_process(COMMAND ${DEBIAN_PYTHON} -c "import grpc, numpy, pytest" RESULT_VARIABLE py_client_missing
                  OUTPUT_QUIET ERROR_QUIET)
  if(py_client_missing EQUAL 0)
    add_test(NAME python_client_library
      COMMAND ${DEBIAN_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_SOURCE_DIR}/client/python/tests)
    set_tests_properties(python_client_library PROPERTIES ENVIRONMENT
      "PYTHONPATH=${EQUIDIFF_PYTHON_CLIENT_DIR};EQUIDIFF_SERVER=$<TARGET_FILE:equidiff_server>;EQUIDIFF_CLIENT=$<TARGET_FILE:equidiff_client>;EQUIDIFF_WEIGHTS=${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors;EQUIDIFF_SCENES=${CMAKE_SOURCE_DIR}/examples/scenes")
  else()
    message(STATUS "python3-grpcio, python3-numpy or python3-pytest missing: Python client library test skipped")
  endif()
endif()

# Every command-line tool's --help lists its own flags with their meaning.
function(equidiff_help_test target flags)
  add_test(NAME ${target}_help
    COMMAND ${CMAKE_COMMAND} -DBINARY=$<TARGET_FILE:${target}> -DFLAGS=${flags} -P ${CMAKE_CURRENT_SOURCE_DIR}/help_test.cmake)
endfunction()
equidiff_help_test(equidiff_server
  "address,weights,metrics_address,max_batch_rows,max_queue_delay_ms,max_queue_size,compute_threads,step_threads,max_samples,max_agents,max_message_bytes,drain_seconds,log_level,ssl_cert,ssl_key,ssl_client_ca,precision,prefetch_contexts,admission_margin,http_address,http_threads,http_timeout_seconds,web_dir,request_log,enable_admin_rpc")
equidiff_help_test(equidiff_client
  "address,scene,ngsim,vehicle,frame,data,index,samples,seed,sampler,ddim_steps,svg,json,save_scene,every,deadline,concurrency,rate,duration,warmup,sweep,max_scenes,json_out,ca,cert,key")
equidiff_help_test(equidiff_eval_tool "weights,data,max_scenes,samples,sampler,ddim_steps,seed,rotate,threads,json,scenes_json,name,precision")
equidiff_help_test(build_dataset "out,skip_malformed,location,name,sample_stride")

# The docs are complete on their own: links and anchors in README.md and docs/, and the docs/
# pages code comments cite, resolve; nothing cites design notes outside the repository.
if(DEBIAN_PYTHON)
  add_test(NAME docs_links_test COMMAND ${DEBIAN_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/docs_links_test.py ${CMAKE_SOURCE_DIR})
endif()

# libFuzzer harnesses and their short runs (EQUIDIFF_FUZZ=ON, set up by bench/fuzz.sh).
if(EQUIDIFF_FUZZ)
  add_subdirectory(fuzz)
endif()

# ---- Issue 30: statistics that mean what they say (docs/calibration.md) ----
# The predictive ellipse / percentile factors against Monte-Carlo draws, and the spread
# calibration transform and its metadata round trip.
equidiff_test(calibration_test)
# The server reports and applies the weights' calibration; raw_samples gives the model's samples.
add_executable(calibration_server_test calibration_server_test.cc)
target_link_libraries(calibration_server_test PRIVATE equidiff_server_lib equidiff_test_support GTest::gtest_main)
add_test(NAME calibration_server_test COMMAND calibration_server_test)
add_test(NAME equidiff_eval_tool_calibration_help
  COMMAND ${CMAKE_COMMAND} -DBINARY=$<TARGET_FILE:equidiff_eval_tool> -DFLAGS=calibration,fit_dump -P ${CMAKE_CURRENT_SOURCE_DIR}/help_test.cmake)
# ---- end issue 30 ----

# ---- Issue 29: repository hygiene and the real data (docs/testing.md, docs/data.md) ----
# No git-tracked file over 5 MiB outside model/weights/ (skipped outside a git checkout).
if(DEBIAN_PYTHON)
  add_test(NAME repo_hygiene_test COMMAND ${DEBIAN_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/repo_hygiene_test.py ${CMAKE_SOURCE_DIR})
  set_tests_properties(repo_hygiene_test PROPERTIES SKIP_RETURN_CODE 77)
endif()
# scripts/get-data.sh --from the shared mirror into a temporary folder, and a corrupted mirror
# file refused with a checksum error (skipped where the mirror is absent).
add_test(NAME get_data_test COMMAND bash ${CMAKE_CURRENT_SOURCE_DIR}/get_data_test.sh ${CMAKE_SOURCE_DIR}/../shared/data/ngsim)
set_tests_properties(get_data_test PROPERTIES SKIP_RETURN_CODE 77)
# The real files are looked for in data/real/ (scripts/get-data.sh) first, then in
# ../shared/data/ngsim: while EQUIDIFF_NGSIM_SUBSET has its default and data/real/ holds the
# subset, the data tests above are pointed there (their compile definition and environment).
set(equidiff_shared_subset "${CMAKE_SOURCE_DIR}/../shared/data/ngsim/us101-trajectories-0750am-0805am-subset.txt")
set(equidiff_fetched_subset "${CMAKE_SOURCE_DIR}/data/real/us101-trajectories-0750am-0805am-subset.txt")
if(EQUIDIFF_NGSIM_SUBSET STREQUAL equidiff_shared_subset AND EXISTS "${equidiff_fetched_subset}")
  foreach(t ngsim_reader_test sample_builder_test)
    if(TARGET ${t})
      get_target_property(defs ${t} COMPILE_DEFINITIONS)
      string(REPLACE "${equidiff_shared_subset}" "${equidiff_fetched_subset}" defs "${defs}")
      set_target_properties(${t} PROPERTIES COMPILE_DEFINITIONS "${defs}")
    endif()
  endforeach()
  foreach(t eval_tool_test training_scale_tests)
    if(TEST ${t})
      get_test_property(${t} ENVIRONMENT env)
      string(REPLACE "${equidiff_shared_subset}" "${equidiff_fetched_subset}" env "${env}")
      set_tests_properties(${t} PROPERTIES ENVIRONMENT "${env}")
    endif()
  endforeach()
  message(STATUS "Real NGSIM files: ${CMAKE_SOURCE_DIR}/data/real (scripts/get-data.sh)")
endif()
# ---- end issue 29 ----

# --- readme_numbers_test (docs: issue 29) ---
# Every result number in README.md appears in the result file named by its
# <!-- source: FILE --> marker (tests/readme_numbers_test.py).
if(DEBIAN_PYTHON)
  add_test(NAME readme_numbers_test
    COMMAND ${DEBIAN_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/readme_numbers_test.py ${CMAKE_SOURCE_DIR})
endif()
# --- end readme_numbers_test ---

# --- HTTP/JSON API, request logs and traces (issue 28, points 1 and 4; docs/http-api.md) ---
# The real server on loopback with the shipped weights: HTTP equals gRPC bit for bit, streams,
# errors and limits, slow and departed clients, deadlines, static files, TLS and mutual TLS
# (certificates made by openssl at test time), the request log and the traceparent echo.
add_executable(http_api_test http_api_test.cc)
target_link_libraries(http_api_test PRIVATE equidiff_server_lib equidiff_test_support GTest::gmock GTest::gtest_main)
target_compile_definitions(http_api_test PRIVATE
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors"
  EQUIDIFF_MAKE_CERTS="${CMAKE_CURRENT_SOURCE_DIR}/tls/make_certs.sh")
add_test(NAME http_api_test COMMAND http_api_test)
# The same API through curl and through Python's urllib, against the equidiff_server binary.
if(DEBIAN_PYTHON)
  foreach(client curl urllib)
    add_test(NAME http_api_${client}_test
      COMMAND ${DEBIAN_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/http_api_clients_test.py $<TARGET_FILE:equidiff_server>
              ${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors ${CMAKE_SOURCE_DIR} ${client})
    set_tests_properties(http_api_${client}_test PROPERTIES SKIP_RETURN_CODE 77)
  endforeach()
endif()
# --- end HTTP/JSON API ---

# --- Lame-duck shutdown, Kubernetes manifests, Python client package (issue 28, points 3, 5, 6) ---
# The lifecycle states alone, then real server processes on loopback with the shipped weights:
# SIGTERM's lame duck (NOT_SERVING, still serving), the drain and exit 0, and a rolling restart
# of three replicas behind round_robin channels under load with no failed call.
add_executable(lifecycle_test lifecycle_test.cc)
target_link_libraries(lifecycle_test PRIVATE equidiff_server_lib GTest::gtest_main)
add_test(NAME lifecycle_test COMMAND lifecycle_test)
# Signals reach main() whichever thread takes them (OpenBLAS's pool starts before main).
add_executable(signal_inbox_test signal_inbox_test.cc)
target_link_libraries(signal_inbox_test PRIVATE equidiff_server_lib GTest::gtest_main)
add_test(NAME signal_inbox_test COMMAND signal_inbox_test)
equidiff_server_process_test(lifecycle_process_test)
target_link_libraries(lifecycle_process_test PRIVATE equidiff_client_lib equidiff_proto gRPC::grpc++ GTest::gtest_main)
target_compile_definitions(lifecycle_process_test PRIVATE
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors"
  EQUIDIFF_SCENE="${CMAKE_SOURCE_DIR}/examples/scenes/us101-test-0.json")
set_tests_properties(lifecycle_process_test PROPERTIES TIMEOUT 600)
add_test(NAME equidiff_server_lifecycle_help
  COMMAND ${CMAKE_COMMAND} -DBINARY=$<TARGET_FILE:equidiff_server> -DFLAGS=lame_duck_seconds,drain_seconds
          -P ${CMAKE_CURRENT_SOURCE_DIR}/help_test.cmake)
# Every manifest under docker/k8s parses and agrees with the server's flags (python3-yaml; 77: skipped).
add_test(NAME k8s_manifests_test COMMAND /usr/bin/python3 ${CMAKE_CURRENT_SOURCE_DIR}/k8s_manifests_test.py ${CMAKE_SOURCE_DIR})
set_tests_properties(k8s_manifests_test PROPERTIES SKIP_RETURN_CODE 77)
# client/python as pip installs it, offline (Debian's pip, setuptools, wheel), then its tests
# against the real server on that installed copy.
if(DEBIAN_PYTHON)
  execute_process(COMMAND ${DEBIAN_PYTHON} -c "import setuptools, wheel, pip, grpc, numpy, pytest"
                  RESULT_VARIABLE py_pkg_missing OUTPUT_QUIET ERROR_QUIET)
  if(py_pkg_missing EQUAL 0)
    set(py_pip_target ${CMAKE_CURRENT_BINARY_DIR}/python_client_pip)
    add_test(NAME python_client_pip_install
      COMMAND ${DEBIAN_PYTHON} -m pip install --no-index --no-build-isolation --no-cache-dir --quiet --upgrade
              --target ${py_pip_target} ${CMAKE_SOURCE_DIR}/client/python)
    set_tests_properties(python_client_pip_install PROPERTIES FIXTURES_SETUP python_client_pip
      ENVIRONMENT "PIP_ROOT_USER_ACTION=ignore")
    add_test(NAME python_client_package
      COMMAND ${DEBIAN_PYTHON} -m pytest -q -p no:cacheprovider ${CMAKE_SOURCE_DIR}/client/python/tests/test_package.py)
    set_tests_properties(python_client_package PROPERTIES FIXTURES_REQUIRED python_client_pip ENVIRONMENT
      "PYTHONPATH=${py_pip_target};EQUIDIFF_PIP_TARGET=${py_pip_target};EQUIDIFF_SERVER=$<TARGET_FILE:equidiff_server>;EQUIDIFF_CLIENT=$<TARGET_FILE:equidiff_client>;EQUIDIFF_WEIGHTS=${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors;EQUIDIFF_SCENES=${CMAKE_SOURCE_DIR}/examples/scenes")
  else()
    message(STATUS "python3-pip, -setuptools, -wheel, -grpcio, -numpy or -pytest missing: Python client package test skipped")
  endif()
endif()
# --- end issue 28, points 3, 5, 6 ---

# ---- Issue 31: the web page in a real browser (docs/web-page.md) ----
# web/scenes/ holds the example scenes byte for byte (the page's scene picker).
add_test(NAME web_scenes_test
  COMMAND ${CMAKE_COMMAND} -DREPO=${CMAKE_SOURCE_DIR} -P ${CMAKE_CURRENT_SOURCE_DIR}/browser/web_scenes_test.cmake)
# Debian's Chromium, driven by playwright-core (tests/browser/package-lock.json; the test runs
# npm ci there when node_modules is missing), against the real server's HTTP listener: drawing,
# numbers against the JSON API, stream frames, a malformed scene, layout, contrast, keyboard,
# metrics view; screenshots in web_page_test/. Skipped (77) where Chromium is absent or cannot start.
find_program(EQUIDIFF_NODE NAMES node nodejs)
if(EQUIDIFF_NODE)
  add_test(NAME web_page_browser_test
    COMMAND ${EQUIDIFF_NODE} ${CMAKE_CURRENT_SOURCE_DIR}/browser/web_page_test.mjs
            --server $<TARGET_FILE:equidiff_server> --out ${CMAKE_CURRENT_BINARY_DIR}/web_page_test)
else()
  add_test(NAME web_page_browser_test
    COMMAND sh -c "echo 'SKIP: node not found (scripts/install-deps.sh test installs nodejs, npm and chromium)'; exit 77")
endif()
set_tests_properties(web_page_browser_test PROPERTIES SKIP_RETURN_CODE 77 TIMEOUT 600
  ENVIRONMENT "PLAYWRIGHT_SKIP_BROWSER_DOWNLOAD=1;PUPPETEER_SKIP_DOWNLOAD=1")
# ---- end issue 31 ----

# ---- Issue 28, point 2: weights reload without restart (docs/serving.md#reloading-weights) ----
add_executable(reload_test reload_test.cc)
target_link_libraries(reload_test PRIVATE equidiff_server_lib equidiff_test_support GTest::gmock GTest::gtest_main)
target_compile_definitions(reload_test PRIVATE EQUIDIFF_SERVER_BIN="$<TARGET_FILE:equidiff_server>"
  EQUIDIFF_SHIPPED_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors")
add_dependencies(reload_test equidiff_server)
add_test(NAME reload_test COMMAND reload_test)
set_tests_properties(reload_test PROPERTIES TIMEOUT 300)
# ---- end issue 28, point 2 ----
