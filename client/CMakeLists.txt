# Sample client: predict, stream, load test, plots.
add_library(equidiff_client_lib src/scene_json.cc src/svg_plot.cc src/load_test.cc)
target_include_directories(equidiff_client_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
target_link_libraries(equidiff_client_lib PUBLIC equidiff_model equidiff_proto gRPC::grpc++ nlohmann_json::nlohmann_json
                      absl::strings absl::str_format)
target_compile_options(equidiff_client_lib PRIVATE -Wall -Wextra)

add_executable(equidiff_client src/main.cc)
target_link_libraries(equidiff_client PRIVATE equidiff_client_lib equidiff_data absl::flags absl::flags_parse absl::flags_usage)
