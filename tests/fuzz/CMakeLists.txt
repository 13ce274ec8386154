# libFuzzer harnesses (EQUIDIFF_FUZZ=ON, clang only): the server's request parser, the
# safetensors loader, the client's scene JSON parser and the NGSIM reader. Each is also a test
# that fuzzes for EQUIDIFF_FUZZ_SECONDS from its seed corpus (corpus/<name>/); new inputs go to
# the build folder, never into the committed corpus. bench/fuzz.sh runs them longer.
set(EQUIDIFF_FUZZ_SECONDS 5 CACHE STRING "seconds each fuzz harness runs in the test suite")

add_library(equidiff_fuzz_request_parser STATIC ${CMAKE_SOURCE_DIR}/server/src/api/request_parser.cc)
target_include_directories(equidiff_fuzz_request_parser PUBLIC ${CMAKE_SOURCE_DIR}/server/src)
target_link_libraries(equidiff_fuzz_request_parser PUBLIC equidiff_model equidiff_proto)

add_library(equidiff_fuzz_scene_json STATIC ${CMAKE_SOURCE_DIR}/client/src/scene_json.cc)
target_include_directories(equidiff_fuzz_scene_json PUBLIC ${CMAKE_SOURCE_DIR}/client/src)
target_link_libraries(equidiff_fuzz_scene_json PUBLIC equidiff_model equidiff_proto nlohmann_json::nlohmann_json
                      absl::strings absl::str_format)

set(fuzz_libs_request_parser equidiff_fuzz_request_parser)
set(fuzz_libs_safetensors equidiff_model)
set(fuzz_libs_scene_json equidiff_fuzz_scene_json)
set(fuzz_libs_ngsim_reader equidiff_data)
foreach(name request_parser safetensors scene_json ngsim_reader)
  add_executable(${name}_fuzz ${name}_fuzz.cc)
  target_link_libraries(${name}_fuzz PRIVATE ${fuzz_libs_${name}})
  target_link_options(${name}_fuzz PRIVATE -fsanitize=fuzzer)
  set(found ${CMAKE_CURRENT_BINARY_DIR}/found/${name})
  file(MAKE_DIRECTORY ${found})
  add_test(NAME fuzz_${name}
    COMMAND ${name}_fuzz -max_total_time=${EQUIDIFF_FUZZ_SECONDS} -rss_limit_mb=2048 -timeout=10
            -print_final_stats=1 ${found} ${CMAKE_CURRENT_SOURCE_DIR}/corpus/${name})
endforeach()
add_custom_target(fuzzers DEPENDS request_parser_fuzz safetensors_fuzz scene_json_fuzz ngsim_reader_fuzz)
