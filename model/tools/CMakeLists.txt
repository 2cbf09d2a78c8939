# Offline command-line tools built on the model library.
add_library(retarget_cli STATIC command_line.cc)
target_link_libraries(retarget_cli PUBLIC retarget_core)

add_executable(retarget retarget_main.cc apply_command.cc eval_command.cc inspect_command.cc
  generate_command.cc)
target_link_libraries(retarget PRIVATE retarget_cli nlohmann_json::nlohmann_json)
