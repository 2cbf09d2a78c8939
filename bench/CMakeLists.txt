# Benchmarks: small binaries, not unit tests. Each one only when its libraries are built.
# scripts/bench.sh runs them and writes docs/BENCHMARKS.md.
if(TARGET retarget_nn)
  add_executable(nn_step_bench nn_step_bench.cc)
  target_link_libraries(nn_step_bench PRIVATE retarget_nn)
endif()

# The serving benchmark: a real retarget-server, the client's load generator,
# the in-process step, hot reload. The random paper-size model comes from the
# tests' fixture (tests/model/nn/stream_test_util.h).
if(TARGET retarget_nn AND TARGET retarget-server)
  find_package(PkgConfig REQUIRED)
  pkg_check_modules(BENCH_HTTPLIB REQUIRED IMPORTED_TARGET cpp-httplib)
  add_executable(stream_bench stream_bench.cc server_process.cc
    ${PROJECT_SOURCE_DIR}/tests/model/nn/stream_test_util.cc)
  target_link_libraries(stream_bench PRIVATE retarget_client_lib retarget_nn retarget_proc_stat
    PkgConfig::BENCH_HTTPLIB)
  # The server binary it starts.
  add_dependencies(stream_bench retarget-server)
  # Its bad model and clip flags are refused with clear errors (tests/bench/).
  add_test(NAME Bench.StreamBenchRefusesBadModelsAndClips
    COMMAND sh ${PROJECT_SOURCE_DIR}/tests/bench/stream_bench_refused_test.sh
            $<TARGET_FILE:stream_bench> ${CMAKE_CURRENT_BINARY_DIR}/refused-scratch)
  # The same short bench as one StreamStage call (a stage's performers, each
  # tick in one message), the hot reload during it included.
  add_test(NAME Bench.StreamBenchServesAStage COMMAND stream_bench --short --stage)
endif()

# Foot planting's cost per frame (LibTorch-free: model/core only).
find_package(benchmark QUIET)
if(benchmark_FOUND)
  add_executable(foot_planting_bench foot_planting_bench.cc)
  target_link_libraries(foot_planting_bench PRIVATE retarget_core benchmark::benchmark)
endif()

# The gRPC transport's floor: retarget-server's Stream protocol answered with
# fixed frames, no model (stream_bench --server-bin build/bin/echo-server).
if(TARGET retarget_server_lib)
  add_executable(echo-server echo_server.cc)
  target_link_libraries(echo-server PRIVATE retarget_server_lib)
  if(TARGET stream_bench)
    # It carries the bench's streams (an open, then every frame answered; a
    # failed RPC fails the bench).
    add_test(NAME Bench.EchoServerCarriesTheBenchsStreams
      COMMAND stream_bench --short --reload-streams 0 --server-bin $<TARGET_FILE:echo-server>)
  endif()
endif()
