# libFuzzer targets (configure with the `fuzz` preset, clang). The core library is
# instrumented for coverage and sanitizers; only the fuzzer links libFuzzer's main.
target_compile_options(retarget_core PRIVATE -fsanitize=fuzzer-no-link,address,undefined
  -fno-omit-frame-pointer)

add_executable(bvh_fuzzer bvh_fuzzer.cc)
target_link_libraries(bvh_fuzzer PRIVATE retarget_core)
target_compile_options(bvh_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined -fno-omit-frame-pointer)
target_link_options(bvh_fuzzer PRIVATE -fsanitize=fuzzer,address,undefined)
