# Data pipeline: NGSIM-layout files -> samples -> dataset files. Uses the model's Scene and
# neighbour selection, so training data and served requests are built the same way.
add_library(equidiff_data src/ngsim_reader.cc src/sample_builder.cc src/dataset_io.cc)
target_include_directories(equidiff_data PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(equidiff_data PUBLIC equidiff_model absl::strings absl::status absl::statusor)
target_compile_options(equidiff_data PRIVATE -Wall -Wextra)

add_executable(build_dataset tools/build_dataset.cc)
target_link_libraries(build_dataset PRIVATE equidiff_data absl::flags absl::flags_parse absl::flags_usage
                      nlohmann_json::nlohmann_json)
