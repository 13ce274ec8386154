# Evaluation: metrics of docs/evaluation.md and the evaluator tool, on the C++ engine.
add_library(equidiff_eval src/metrics.cc src/scene_errors.cc)
target_include_directories(equidiff_eval PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/include)
target_link_libraries(equidiff_eval PUBLIC equidiff_model nlohmann_json::nlohmann_json)

add_executable(equidiff_eval_tool tools/equidiff_eval.cc)
set_target_properties(equidiff_eval_tool PROPERTIES OUTPUT_NAME equidiff_eval)
target_link_libraries(equidiff_eval_tool PRIVATE equidiff_eval equidiff_data absl::flags absl::flags_parse
                      absl::flags_usage absl::str_format)
