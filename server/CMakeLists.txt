# gRPC server: proto <-> model types, validation, scheduler, health, metrics, main.
# cpp-httplib serves the Prometheus endpoint; Debian builds it as a shared library (pkg-config).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
# The scheduler (queue, admission, batching, metrics) knows model types only: no protobuf, no gRPC.
add_library(equidiff_scheduler
  src/clock.cc src/metrics.cc src/step_times.cc src/estimate_margin.cc src/admission_policy.cc src/request_queue.cc src/work_encoding.cc src/batch_runner.cc
  src/scheduler.cc src/thread_priority.cc)
target_include_directories(equidiff_scheduler PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(equidiff_scheduler PUBLIC equidiff_model absl::synchronization spdlog::spdlog)
target_compile_options(equidiff_scheduler PRIVATE -Wall -Wextra)

# The service layer: proto <-> model types, the gRPC handlers, the server's wiring.
add_library(equidiff_server_lib
  src/request_parser.cc src/response_builder.cc src/service.cc src/inference_server.cc
  src/listen_address.cc src/cpu_budget.cc src/connection_acceptor.cc src/http_endpoint.cc src/tls_options.cc)
target_link_libraries(equidiff_server_lib PUBLIC equidiff_scheduler equidiff_proto gRPC::grpc++ gRPC::grpc++_reflection
                      spdlog::spdlog nlohmann_json::nlohmann_json PkgConfig::HTTPLIB OpenSSL::SSL)
target_compile_options(equidiff_server_lib PRIVATE -Wall -Wextra)

add_executable(equidiff_server src/main.cc)
target_link_libraries(equidiff_server PRIVATE equidiff_server_lib absl::flags absl::flags_parse absl::flags_usage)
target_compile_definitions(equidiff_server PRIVATE
  EQUIDIFF_DEFAULT_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors")
