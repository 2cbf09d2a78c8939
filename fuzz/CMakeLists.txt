# libFuzzer targets (configure with the `fuzz` preset, clang). The libraries under
# fuzz are instrumented for coverage and sanitizers; only the fuzzers link libFuzzer's main.
set(instrumented retarget_core retarget_checkpoint retarget_config retarget_proto_convert
  retarget_session_request)
foreach(library ${instrumented})
  target_compile_options(${library} PRIVATE -fsanitize=fuzzer-no-link,address,undefined
    -fno-omit-frame-pointer)
endforeach()

# Each fuzzer and what it links (docs: fuzz/README.md):
#   bvh_fuzzer              BVH parse/format/parse
#   gltf_fuzzer             glTF/GLB: tinygltf, our skin/animation reading, mapping, body ratios
#   joint_map_fuzzer        user joint-map JSON applied to a humanoid
#   manifest_fuzzer         a checkpoint's manifest.json, parse/write/parse
#   config_fuzzer           a training config (with the network's keys), parse/write/parse
#   session_request_fuzzer  RetargetClipRequest bytes as the server checks them
set(bvh_fuzzer_libs retarget_core)
set(gltf_fuzzer_libs retarget_core)
set(joint_map_fuzzer_libs retarget_core)
set(manifest_fuzzer_libs retarget_checkpoint)
set(config_fuzzer_libs retarget_config)
set(session_request_fuzzer_libs retarget_session_request)
foreach(fuzzer bvh_fuzzer gltf_fuzzer joint_map_fuzzer manifest_fuzzer config_fuzzer
               session_request_fuzzer)
  add_executable(${fuzzer} ${fuzzer}.cc)
  target_include_directories(${fuzzer} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${fuzzer} PRIVATE ${${fuzzer}_libs} nlohmann_json::nlohmann_json)
  target_compile_options(${fuzzer} PRIVATE -fsanitize=fuzzer,address,undefined -fno-omit-frame-pointer)
  target_link_options(${fuzzer} PRIVATE -fsanitize=fuzzer,address,undefined)
endforeach()
