# C++ code generated from the service definitions (protoc + grpc_cpp_plugin).
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)
set(gen ${CMAKE_CURRENT_BINARY_DIR})
set(generated)
foreach(name equidiff/v1/equidiff equidiff/v1/admin grpc/health/v1/health)
  set(out ${gen}/${name}.pb.cc ${gen}/${name}.pb.h ${gen}/${name}.grpc.pb.cc ${gen}/${name}.grpc.pb.h)
  add_custom_command(
    OUTPUT ${out}
    COMMAND ${Protobuf_PROTOC_EXECUTABLE} -I ${CMAKE_CURRENT_SOURCE_DIR} --cpp_out=${gen} --grpc_out=${gen}
            --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${CMAKE_CURRENT_SOURCE_DIR}/${name}.proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${name}.proto
    COMMENT "Generating C++ from ${name}.proto")
  list(APPEND generated ${gen}/${name}.pb.cc ${gen}/${name}.grpc.pb.cc)
endforeach()
add_library(equidiff_proto ${generated})
target_include_directories(equidiff_proto PUBLIC ${gen})
target_link_libraries(equidiff_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
