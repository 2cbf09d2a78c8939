# Benchmarks: small binaries, not unit tests. Each one only when its libraries are built.
if(TARGET retarget_nn)
  add_executable(nn_step_bench nn_step_bench.cc)
  target_link_libraries(nn_step_bench PRIVATE retarget_nn)
endif()
