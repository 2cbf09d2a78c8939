# Offline command-line tools built on the model library.
add_library(retarget_cli STATIC command_line.cc progress.cc)
target_link_libraries(retarget_cli PUBLIC retarget_core)

add_executable(retarget retarget_main.cc apply_command.cc eval_command.cc inspect_command.cc
  generate_command.cc)
target_link_libraries(retarget PRIVATE retarget_cli nlohmann_json::nlohmann_json)

# The learned model (--model) when LibTorch is found; without it apply says so.
if(TARGET retarget_nn)
  target_link_libraries(retarget PRIVATE retarget_nn)
  target_compile_definitions(retarget PRIVATE RETARGET_HAVE_TORCH=1
    RETARGET_DEFAULT_MODEL_DIR="${PROJECT_SOURCE_DIR}/models/default")
endif()
