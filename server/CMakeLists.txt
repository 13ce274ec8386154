# gRPC server: proto <-> model types, validation, scheduler, health, metrics, main.
# cpp-httplib serves the Prometheus endpoint; Debian builds it as a shared library (pkg-config).
find_package(PkgConfig REQUIRED)
pkg_check_modules(HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
add_library(equidiff_server_lib
  src/request_parser.cc src/metrics.cc src/scheduler.cc src/response_builder.cc src/service.cc
  src/inference_server.cc)
target_include_directories(equidiff_server_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(equidiff_server_lib PUBLIC equidiff_model equidiff_proto gRPC::grpc++ gRPC::grpc++_reflection
                      spdlog::spdlog nlohmann_json::nlohmann_json PkgConfig::HTTPLIB)
target_compile_options(equidiff_server_lib PRIVATE -Wall -Wextra)

add_executable(equidiff_server src/main.cc)
target_link_libraries(equidiff_server PRIVATE equidiff_server_lib absl::flags absl::flags_parse absl::flags_usage)
target_compile_definitions(equidiff_server PRIVATE
  EQUIDIFF_DEFAULT_WEIGHTS="${CMAKE_SOURCE_DIR}/model/weights/equidiff-us101.safetensors")
