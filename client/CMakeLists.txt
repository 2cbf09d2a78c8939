# client/: the retarget.v1 client library, the `retarget-client` CLI and the
# Python client module.
add_library(retarget_client_lib STATIC latency_stats.cc pacing.cc retarget_client.cc
  stream_recorder.cc load_generator.cc client_command.cc)
target_include_directories(retarget_client_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_client_lib PUBLIC retarget_proto_convert retarget_grpc_runtime retarget_cli absl::strings
  absl::str_format)

add_executable(retarget-client client_main.cc)
target_link_libraries(retarget-client PRIVATE retarget_client_lib)

add_subdirectory(python)
