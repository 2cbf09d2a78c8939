# server/: the retarget gRPC service (callback API), model repository with hot
# loading, step batcher, metrics endpoint; build/bin/retarget-server.
find_package(gRPC CONFIG REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(CPP_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)

# The wire's session checks without LibTorch (fuzz/session_request_fuzzer.cc links them too).
add_library(retarget_session_request STATIC session_request.cc)
target_include_directories(retarget_session_request PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_session_request PUBLIC retarget_proto_convert retarget_checkpoint)

# /proc/PID/stat's fields, for the server's threads and the bench's view of the server.
add_library(retarget_proc_stat STATIC proc_stat.cc)
target_include_directories(retarget_proc_stat PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_proc_stat PUBLIC absl::status absl::statusor absl::strings)

add_library(retarget_server_lib STATIC
  arrival_estimate.cc background_worker.cc clip_call.cc live_wire.cc metrics.cc model_repository.cc queue_policy.cc
  retargeter_service.cc
  server.cc session.cc
  step_batcher.cc thread_policy.cc token_check.cc)
target_include_directories(retarget_server_lib PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_server_lib PUBLIC retarget_nn retarget_proto retarget_proto_convert
  retarget_session_request retarget_grpc_runtime retarget_proc_stat gRPC::grpc++
  gRPC::grpc++_reflection)
# Debian's cpp-httplib is a compiled library; the tests use its client too.
target_link_libraries(retarget_server_lib PUBLIC PkgConfig::CPP_HTTPLIB)

# retarget-server is a libc-only launcher that execs retarget-server-main with
# SIGTERM/SIGINT blocked (see server_launcher.cc: an early SIGTERM must drain).
add_executable(retarget-server-main server_main.cc)
target_link_libraries(retarget-server-main PRIVATE retarget_server_lib)
add_executable(retarget-server server_launcher.cc)
add_dependencies(retarget-server retarget-server-main)
if(RETARGET_SANITIZE)
  # The launcher must reach main (and block the signals) within a few ms of its
  # exec; instrumented, ASan's start-up alone took longer and a SIGTERM 2 ms
  # after the exec killed it. Its few lines are checked by the tests anyway.
  target_compile_options(retarget-server PRIVATE -fno-sanitize=address,undefined)
  target_link_options(retarget-server PRIVATE -fno-sanitize=address,undefined)
endif()
