cmake_minimum_required(VERSION 3.25)
project(retarget VERSION 0.1.0 LANGUAGES CXX)

set(CMAKE_CXX_STANDARD 17)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_CXX_EXTENSIONS OFF)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
set(CMAKE_RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR}/bin)

option(RETARGET_BUILD_TESTS "Build the unit tests" ON)
option(RETARGET_BUILD_FUZZERS "Build libFuzzer targets (needs clang)" OFF)
option(RETARGET_SANITIZE "Build with AddressSanitizer and UBSan" OFF)

find_program(CCACHE_PROGRAM ccache)
if(CCACHE_PROGRAM)
  # base_dir = the source tree: paths inside it are hashed relative, so a fresh
  # clone (CI, a worktree) reuses the objects of any other checkout.
  set(CMAKE_CXX_COMPILER_LAUNCHER
      ${CMAKE_COMMAND} -E env CCACHE_BASEDIR=${CMAKE_SOURCE_DIR} ${CCACHE_PROGRAM})
  # With -g ccache also hashes the build folder (hash_dir), so without this map no two
  # checkouts ever shared an object; mapped, it hashes "./build" (and the container
  # image's /src build hits a host build's objects). Debug info paths are then relative
  # to the checkout: run gdb from its root or say `directory CHECKOUT`.
  add_compile_options(-fdebug-prefix-map=${CMAKE_SOURCE_DIR}=.)
endif()

add_compile_options(-Wall -Wextra)
if(RETARGET_SANITIZE)
  add_compile_options(-fsanitize=address,undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined)
endif()

find_package(absl REQUIRED)
find_package(glm REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(TinyGLTF REQUIRED)

add_subdirectory(model)
add_subdirectory(proto)
add_subdirectory(client)
if(TARGET retarget_nn)
  add_subdirectory(server)
endif()

# The shared motion data (never part of the repository) is read where it lies;
# its archives are unpacked into build/data when present. Tests that need it
# skip with a message when it is absent; .ci/run insists on it.
get_filename_component(RETARGET_SHARED_DATA "${PROJECT_SOURCE_DIR}/../shared/data" ABSOLUTE)
set(RETARGET_UNPACKED_DATA "${CMAKE_BINARY_DIR}/data")
if(EXISTS "${RETARGET_SHARED_DATA}/mixamo.tar.gz")
  set(data_stamps)
  foreach(archive mixamo peer-san foreign-mocap)
    set(stamp "${RETARGET_UNPACKED_DATA}/.${archive}.stamp")
    add_custom_command(
      OUTPUT "${stamp}"
      COMMAND ${CMAKE_COMMAND} -E make_directory "${RETARGET_UNPACKED_DATA}"
      COMMAND ${CMAKE_COMMAND} -E rm -rf "${RETARGET_UNPACKED_DATA}/${archive}"
      COMMAND tar -xzf "${RETARGET_SHARED_DATA}/${archive}.tar.gz" -C "${RETARGET_UNPACKED_DATA}"
      COMMAND ${CMAKE_COMMAND} -E touch "${stamp}"
      DEPENDS "${RETARGET_SHARED_DATA}/${archive}.tar.gz"
      COMMENT "Unpacking ${archive}.tar.gz into ${RETARGET_UNPACKED_DATA}")
    list(APPEND data_stamps "${stamp}")
  endforeach()
  add_custom_target(unpack_data ALL DEPENDS ${data_stamps})
endif()

# After the data variables above: the tests compile their paths in.
if(RETARGET_BUILD_TESTS)
  enable_testing()
  find_package(GTest REQUIRED)
  add_subdirectory(tests)
endif()

if(RETARGET_BUILD_FUZZERS)
  add_subdirectory(fuzz)
endif()


if(EXISTS "${PROJECT_SOURCE_DIR}/bench/CMakeLists.txt")
  add_subdirectory(bench)
endif()
