# model/core: skeletons, motion, FK, file I/O, mapping, features, copy baseline,
# metrics. No LibTorch and no gRPC here, so it builds fast and any tool can use it.
file(GLOB RETARGET_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core/*.cc)
add_library(retarget_core STATIC ${RETARGET_CORE_SOURCES})
target_include_directories(retarget_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_core
  PUBLIC absl::status absl::statusor absl::strings absl::str_format glm::glm
  PRIVATE absl::flat_hash_map absl::flat_hash_set nlohmann_json::nlohmann_json tinygltf)

# model/checkpoint: checkpoint folders, manifests, checksums. No LibTorch, so the
# server's model repository and the tools can use it cheaply.
file(GLOB RETARGET_CHECKPOINT_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/checkpoint/*.cc)
add_library(retarget_checkpoint STATIC ${RETARGET_CHECKPOINT_SOURCES})
target_include_directories(retarget_checkpoint PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_checkpoint
  PUBLIC retarget_core nlohmann_json::nlohmann_json absl::status absl::statusor absl::strings
         absl::str_format)

# Configs read without LibTorch: the network's keys, the training job's and a
# device's spelling (fuzz/config_fuzzer.cc links these alone).
set(RETARGET_CONFIG_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/nn/network_config.cc
  ${CMAKE_CURRENT_SOURCE_DIR}/nn/device_spec.cc ${CMAKE_CURRENT_SOURCE_DIR}/train/training_config.cc)
add_library(retarget_config STATIC ${RETARGET_CONFIG_SOURCES})
target_include_directories(retarget_config PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_config
  PUBLIC retarget_core retarget_checkpoint absl::status absl::statusor
  PRIVATE nlohmann_json::nlohmann_json)

# model/nn: network, FK layer, discriminator, losses (LibTorch). Built when
# LibTorch is found (Debian's libtorch-dev here; a CUDA LibTorch on GPU hosts).
find_package(Torch QUIET GLOBAL)  # GLOBAL: tests/ and bench/ link its targets too
if(Torch_FOUND)
  file(GLOB RETARGET_NN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/nn/*.cc)
  list(REMOVE_ITEM RETARGET_NN_SOURCES ${RETARGET_CONFIG_SOURCES})
  if(RETARGET_NN_SOURCES)
    add_library(retarget_nn STATIC ${RETARGET_NN_SOURCES})
    target_include_directories(retarget_nn PUBLIC ${PROJECT_SOURCE_DIR})
    target_link_libraries(retarget_nn PUBLIC retarget_core retarget_checkpoint retarget_config
      nlohmann_json::nlohmann_json
      ${TORCH_LIBRARIES} ${CMAKE_DL_LIBS})
    # LibTorch's headers trip -Wextra; keep our own warnings on.
    target_include_directories(retarget_nn SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS})
  endif()
  # model/train: the training job and `retarget-train`.
  add_subdirectory(train)
else()
  message(STATUS "LibTorch not found: model/nn, training and the server are not built")
endif()

# After model/nn: the `retarget` tool links retarget_nn when it exists.
add_subdirectory(tools)
