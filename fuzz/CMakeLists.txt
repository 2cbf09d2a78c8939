# libFuzzer targets (configure with the `fuzz` preset, clang). The core library is
# instrumented for coverage and sanitizers; only the fuzzers link libFuzzer's main.
target_compile_options(retarget_core PRIVATE -fsanitize=fuzzer-no-link,address,undefined
  -fno-omit-frame-pointer)

# bvh_fuzzer: BVH parse/format/parse; gltf_fuzzer: glTF/GLB (tinygltf and our
# skin/animation reading, the joint mapping, body ratios); joint_map_fuzzer:
# user joint-map JSON applied to a humanoid.
foreach(fuzzer bvh_fuzzer gltf_fuzzer joint_map_fuzzer)
  add_executable(${fuzzer} ${fuzzer}.cc)
  target_include_directories(${fuzzer} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${fuzzer} PRIVATE retarget_core)
  target_compile_options(${fuzzer} PRIVATE -fsanitize=fuzzer,address,undefined -fno-omit-frame-pointer)
  target_link_options(${fuzzer} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
