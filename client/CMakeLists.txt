# Sample client: predict, stream, load test, plots.
add_library(equidiff_client_lib src/scene_json.cc src/svg_plot.cc src/load_test.cc src/channel.cc src/sampler_flag.cc
            src/svg_chart.cc src/html_report.cc src/tls_credentials.cc src/request_limits.cc)
target_include_directories(equidiff_client_lib PUBLIC ${CMAKE_CURRENT_SOURCE_DIR}/src)
# Of the model only the statistics (equidiff_stats: Percentile for the load report) and the
# header-only Point and Scene; the engine is not linked (tests/server_layout_test.py checks).
target_link_libraries(equidiff_client_lib PUBLIC equidiff_stats equidiff_proto gRPC::grpc++ nlohmann_json::nlohmann_json
                      absl::strings absl::str_format)
target_compile_options(equidiff_client_lib PRIVATE -Wall -Wextra)

add_executable(equidiff_client src/main.cc)
target_link_libraries(equidiff_client PRIVATE equidiff_client_lib equidiff_data absl::flags absl::flags_parse absl::flags_usage)

# Python client library (client/python/equidiff_client), assembled in the build folder with its
# gRPC stubs: put <build>/client/python on PYTHONPATH. The proto is compiled under the name
# equidiff_client/_api/equidiff.proto so the stubs live inside the package (equidiff_client._api)
# and no top-level "equidiff" module clashes with the training package of that name.
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
if(GRPC_PYTHON_PLUGIN)
  set(py_root ${CMAKE_CURRENT_BINARY_DIR}/python)
  set(py_api ${py_root}/equidiff_client/_api)
  set(py_stage ${CMAKE_CURRENT_BINARY_DIR}/python_proto/equidiff_client/_api)
  add_custom_command(
    OUTPUT ${py_api}/equidiff_pb2.py ${py_api}/equidiff_pb2_grpc.py ${py_api}/__init__.py
    COMMAND ${CMAKE_COMMAND} -E make_directory ${py_stage} ${py_api}
    COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_SOURCE_DIR}/proto/equidiff/v1/equidiff.proto ${py_stage}/equidiff.proto
    COMMAND ${Protobuf_PROTOC_EXECUTABLE} -I ${CMAKE_CURRENT_BINARY_DIR}/python_proto --python_out=${py_root}
            --grpc_out=${py_root} --plugin=protoc-gen-grpc=${GRPC_PYTHON_PLUGIN} ${py_stage}/equidiff.proto
    COMMAND ${CMAKE_COMMAND} -E touch ${py_api}/__init__.py
    DEPENDS ${CMAKE_SOURCE_DIR}/proto/equidiff/v1/equidiff.proto
    COMMENT "Generating the Python client's stubs from equidiff.proto")
  set(py_outputs ${py_api}/equidiff_pb2.py ${py_api}/equidiff_pb2_grpc.py ${py_api}/__init__.py)
  foreach(name __init__.py client.py errors.py aio.py limits.py)
    set(src ${CMAKE_CURRENT_SOURCE_DIR}/python/equidiff_client/${name})
    add_custom_command(OUTPUT ${py_root}/equidiff_client/${name}
      COMMAND ${CMAKE_COMMAND} -E copy ${src} ${py_root}/equidiff_client/${name} DEPENDS ${src})
    list(APPEND py_outputs ${py_root}/equidiff_client/${name})
  endforeach()
  add_custom_target(equidiff_python_client ALL DEPENDS ${py_outputs})
  set(EQUIDIFF_PYTHON_CLIENT_DIR ${py_root} PARENT_SCOPE)
else()
  message(STATUS "grpc_python_plugin not found: the Python client library is not built")
endif()
