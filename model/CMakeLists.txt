# model/core: skeletons, motion, FK, file I/O, mapping, features, copy baseline,
# metrics. No LibTorch and no gRPC here, so it builds fast and any tool can use it.
file(GLOB RETARGET_CORE_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/core/*.cc)
add_library(retarget_core STATIC ${RETARGET_CORE_SOURCES})
target_include_directories(retarget_core PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_core
  PUBLIC absl::status absl::statusor absl::strings absl::str_format glm::glm
  PRIVATE nlohmann_json::nlohmann_json tinygltf)

add_subdirectory(tools)
