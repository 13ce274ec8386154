# gRPC server: proto <-> model types, validation, scheduler, health, metrics, main.
# cpp-httplib serves the Prometheus endpoint; Debian builds it as a shared library (pkg-config).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
# One library per folder of src/, so that a file's folder says what it may use (and
# tests/server_layout_test.py checks the includes):
#   ops/metrics, ops/thread_priority  leaves: counters and thread settings, no model, no RPC
#   scheduling/  queue, admission, batching: model types only, no protobuf, gRPC or HTTP
#   transport/   listen addresses, the connection acceptor, TLS: nothing of the model
#   api/         proto <-> model types and the gRPC handlers, on top of scheduling/
#   ops/         the server's wiring, the /metrics endpoint, CPU budget, main
add_library(equidiff_server_metrics src/ops/metrics.cc src/ops/thread_priority.cc)
target_include_directories(equidiff_server_metrics PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(equidiff_server_metrics PUBLIC absl::synchronization absl::status spdlog::spdlog)
target_compile_options(equidiff_server_metrics PRIVATE -Wall -Wextra)

add_library(equidiff_scheduler
  src/scheduling/clock.cc src/scheduling/step_times.cc src/scheduling/estimate_margin.cc src/scheduling/deadline_reserve.cc
  src/scheduling/admission_policy.cc src/scheduling/request_queue.cc src/scheduling/work_encoding.cc
  src/scheduling/batch_runner.cc src/scheduling/completion_executor.cc src/scheduling/scheduler.cc)
target_include_directories(equidiff_scheduler PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(equidiff_scheduler PUBLIC equidiff_model equidiff_server_metrics absl::synchronization spdlog::spdlog)
target_compile_options(equidiff_scheduler PRIVATE -Wall -Wextra)

add_library(equidiff_transport
  src/transport/listen_address.cc src/transport/connection_acceptor.cc src/transport/tls_options.cc
  src/transport/http_listener.cc)
target_include_directories(equidiff_transport PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(equidiff_transport PUBLIC gRPC::grpc++ absl::status absl::strings spdlog::spdlog OpenSSL::SSL
                      PkgConfig::HTTPLIB)
target_compile_options(equidiff_transport PRIVATE -Wall -Wextra)

add_library(equidiff_api src/api/request_parser.cc src/api/response_builder.cc src/api/service.cc
  src/api/predictor.cc src/api/trace_context.cc src/api/request_log.cc src/api/http_json_service.cc)
target_link_libraries(equidiff_api PUBLIC equidiff_scheduler equidiff_proto gRPC::grpc++ gRPC::grpc++_reflection
                      spdlog::spdlog nlohmann_json::nlohmann_json)
target_compile_options(equidiff_api PRIVATE -Wall -Wextra)

add_library(equidiff_server_lib src/ops/inference_server.cc src/ops/cpu_budget.cc src/ops/http_endpoint.cc src/ops/lifecycle.cc
  src/ops/http_api.cc src/ops/model_manager.cc src/ops/admin_service.cc src/ops/signal_inbox.cc)
target_link_libraries(equidiff_server_lib PUBLIC equidiff_api equidiff_transport PkgConfig::HTTPLIB OpenSSL::SSL)
target_compile_options(equidiff_server_lib PRIVATE -Wall -Wextra)
# ServerOptions' default web page folder (inference_server.h), the source tree's web/.
target_compile_definitions(equidiff_server_lib PUBLIC EQUIDIFF_DEFAULT_WEB_DIR="${CMAKE_SOURCE_DIR}/web")

add_executable(equidiff_server src/ops/main.cc)
target_link_libraries(equidiff_server PRIVATE equidiff_server_lib absl::flags absl::flags_parse absl::flags_usage)
target_compile_definitions(equidiff_server PRIVATE
  EQUIDIFF_DEFAULT_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors")
