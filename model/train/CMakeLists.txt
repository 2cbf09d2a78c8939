# model/train: the training job (LibTorch). Included from model/CMakeLists.txt
# when LibTorch is found.
if(NOT TARGET retarget_nn)
  return()
endif()
file(GLOB RETARGET_TRAIN_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cc)
list(FILTER RETARGET_TRAIN_SOURCES EXCLUDE REGEX "retarget_train_main\\.cc$")
list(REMOVE_ITEM RETARGET_TRAIN_SOURCES ${RETARGET_CONFIG_SOURCES})  # in retarget_config
add_library(retarget_train STATIC ${RETARGET_TRAIN_SOURCES})
target_include_directories(retarget_train PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_train PUBLIC retarget_nn nlohmann_json::nlohmann_json)
if(TARGET retarget_checkpoint)
  target_link_libraries(retarget_train PUBLIC retarget_checkpoint)
endif()

add_executable(retarget-train retarget_train_main.cc)
target_link_libraries(retarget-train PRIVATE retarget_train)
