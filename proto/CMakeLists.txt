# The wire format: C++ messages and gRPC stubs generated from proto/retarget/v1.
find_package(Protobuf REQUIRED)
find_package(gRPC CONFIG REQUIRED)
find_program(GRPC_CPP_PLUGIN grpc_cpp_plugin REQUIRED)

set(proto_file "${CMAKE_CURRENT_SOURCE_DIR}/retarget/v1/retarget.proto")
set(generated_dir "${CMAKE_CURRENT_BINARY_DIR}/generated")
set(generated
  "${generated_dir}/retarget/v1/retarget.pb.cc" "${generated_dir}/retarget/v1/retarget.pb.h"
  "${generated_dir}/retarget/v1/retarget.grpc.pb.cc" "${generated_dir}/retarget/v1/retarget.grpc.pb.h")
add_custom_command(
  OUTPUT ${generated}
  COMMAND ${CMAKE_COMMAND} -E make_directory "${generated_dir}"
  COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}
          --cpp_out=${generated_dir} --grpc_out=${generated_dir}
          --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${proto_file}
  DEPENDS ${proto_file}
  COMMENT "Generating C++ and gRPC code from retarget/v1/retarget.proto")

add_library(retarget_proto STATIC ${generated})
# Generated code is not ours to warn about.
target_include_directories(retarget_proto SYSTEM PUBLIC "${generated_dir}")
target_link_libraries(retarget_proto PUBLIC protobuf::libprotobuf gRPC::grpc++)
target_compile_options(retarget_proto PRIVATE -w)
add_subdirectory(convert)

# What every binary that speaks gRPC sets first in main (grpc_runtime.h).
add_library(retarget_grpc_runtime STATIC grpc_runtime.cc)
target_include_directories(retarget_grpc_runtime PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_grpc_runtime PUBLIC absl::synchronization)
