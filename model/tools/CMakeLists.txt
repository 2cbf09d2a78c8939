# Offline command-line tools built on the model library.
add_library(retarget_cli STATIC command_line.cc progress.cc)
target_link_libraries(retarget_cli PUBLIC retarget_core)

add_executable(retarget retarget_main.cc apply_command.cc eval_command.cc inspect_command.cc
  generate_command.cc)
target_link_libraries(retarget PRIVATE retarget_cli nlohmann_json::nlohmann_json)

# `retarget preview` draws with Cairo (libcairo2-dev); without it the command
# says how to get it.
find_package(PkgConfig QUIET)
if(PkgConfig_FOUND)
  pkg_check_modules(CAIRO QUIET IMPORTED_TARGET cairo)
endif()
if(CAIRO_FOUND)
  add_library(retarget_preview STATIC drawing.cc preview.cc chart.cc curves.cc preview_command.cc)
  target_link_libraries(retarget_preview PUBLIC retarget_cli PkgConfig::CAIRO
    nlohmann_json::nlohmann_json)
  # `preview --out CLIP.webp` animates with libwebp's encoder (libwebp-dev) when found.
  pkg_check_modules(WEBPMUX QUIET IMPORTED_TARGET libwebpmux)
  if(WEBPMUX_FOUND)
    target_sources(retarget_preview PRIVATE webp_animation.cc)
    target_link_libraries(retarget_preview PUBLIC PkgConfig::WEBPMUX)
    target_compile_definitions(retarget_preview PUBLIC RETARGET_HAVE_WEBP=1)
  else()
    message(STATUS "libwebpmux not found: retarget preview writes no animation (apt install libwebp-dev)")
  endif()
  target_link_libraries(retarget PRIVATE retarget_preview)
  target_compile_definitions(retarget PRIVATE RETARGET_HAVE_PREVIEW=1)
else()
  message(STATUS "Cairo not found: retarget preview is not built (apt install libcairo2-dev)")
endif()

# The learned model (--model) when LibTorch is found; without it apply says so.
if(TARGET retarget_nn)
  target_link_libraries(retarget PRIVATE retarget_nn)
  target_compile_definitions(retarget PRIVATE RETARGET_HAVE_TORCH=1
    RETARGET_DEFAULT_MODEL_DIR="${PROJECT_SOURCE_DIR}/models/default")
endif()
