include(GoogleTest)

# One test executable per source folder; tests mirror the source tree
# (tests/model/core/foo_test.cc tests model/core/foo.cc).
#   retarget_test_suite(NAME FOLDER LIBS ... [SOURCES ...] [DEPENDS ...]
#                       [DEFINITIONS ...] [PROPERTIES ...] [ONLY ...] [EXCLUDE ...])
# DEPENDS: binaries the tests run, built first. PROPERTIES go to every test.
# ONLY: these FOLDER/*_test.cc files instead of all; EXCLUDE: all but these.
function(retarget_test_suite name folder)
  cmake_parse_arguments(ARG "" "" "LIBS;SOURCES;DEPENDS;DEFINITIONS;PROPERTIES;ONLY;EXCLUDE"
                        ${ARGN})
  file(GLOB tests CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/*_test.cc)
  if(ARG_ONLY)
    list(TRANSFORM ARG_ONLY PREPEND ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/ OUTPUT_VARIABLE tests)
  endif()
  foreach(excluded ${ARG_EXCLUDE})
    list(REMOVE_ITEM tests ${CMAKE_CURRENT_SOURCE_DIR}/${folder}/${excluded})
  endforeach()
  if(NOT tests)
    return()
  endif()
  add_executable(${name} ${tests} test_data.cc run_binary.cc ${ARG_SOURCES})
  target_include_directories(${name} PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(${name} PRIVATE ${ARG_LIBS} GTest::gtest_main GTest::gmock)
  target_compile_definitions(${name} PRIVATE
    RETARGET_SHARED_DATA="${RETARGET_SHARED_DATA}"
    RETARGET_UNPACKED_DATA="${RETARGET_UNPACKED_DATA}"
    RETARGET_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
    ${ARG_DEFINITIONS})
  if(TARGET unpack_data)
    add_dependencies(${name} unpack_data)
  endif()
  if(ARG_DEPENDS)
    add_dependencies(${name} ${ARG_DEPENDS})
  endif()
  if(ARG_PROPERTIES)
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120 PROPERTIES ${ARG_PROPERTIES})
  else()
    gtest_discover_tests(${name} DISCOVERY_TIMEOUT 120)
  endif()
endfunction()

retarget_test_suite(retarget_core_tests model/core
  LIBS retarget_core tinygltf nlohmann_json::nlohmann_json)
# Some run the real `retarget` binary.
set(tools_test_libs retarget_cli nlohmann_json::nlohmann_json)
set(tools_test_definitions)
if(TARGET retarget_preview)  # Cairo found: `retarget preview` is built and tested
  list(APPEND tools_test_libs retarget_preview)
  list(APPEND tools_test_definitions RETARGET_HAVE_PREVIEW=1)
  # Its animations are decoded again with libwebp's demuxer.
  find_package(PkgConfig QUIET)
  pkg_check_modules(WEBPDEMUX QUIET IMPORTED_TARGET libwebpdemux)
  if(WEBPDEMUX_FOUND)
    list(APPEND tools_test_libs PkgConfig::WEBPDEMUX)
  endif()
endif()
retarget_test_suite(retarget_tools_tests model/tools
  LIBS ${tools_test_libs} DEPENDS retarget DEFINITIONS ${tools_test_definitions})
retarget_test_suite(retarget_checkpoint_tests model/checkpoint
  LIBS retarget_checkpoint nlohmann_json::nlohmann_json)

if(TARGET retarget_nn)
  # The stream tests run `retarget apply --model` through the real binary.
  retarget_test_suite(retarget_nn_tests model/nn
    LIBS retarget_nn SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/model/nn/stream_test_util.cc
    DEPENDS retarget
    DEFINITIONS RETARGET_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

if(TARGET retarget_train)
  retarget_test_suite(retarget_train_tests model/train
    LIBS retarget_train DEPENDS retarget-train
    DEFINITIONS RETARGET_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
endif()

# Tests of client/ and proto/convert, against a fake service that lives only
# here (fake_retargeter.cc). Some run `retarget-client`.
if(TARGET retarget_client_lib)
  retarget_test_suite(retarget_client_tests client
    LIBS retarget_client_lib SOURCES client/fake_retargeter.cc DEPENDS retarget-client)
  # The Python client module: importable with PYTHONPATH=build/python.
  if(TARGET retarget_python_client AND RETARGET_PYTHON)
    add_test(NAME ClientPython.Import
      COMMAND ${RETARGET_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/client/python_client_test.py)
    set_tests_properties(ClientPython.Import PROPERTIES
      ENVIRONMENT "PYTHONPATH=${CMAKE_BINARY_DIR}/python:${PROJECT_SOURCE_DIR}/client/python/examples")
  endif()
endif()

# Tests of server/ (in-process servers over loopback and the real binary).
if(TARGET retarget_server_lib)
  find_package(Protobuf REQUIRED)
  find_package(gRPC CONFIG REQUIRED)
  # Client stubs of grpc.health.v1 and grpc.reflection.v1alpha for the tests.
  set(stubs_dir "${CMAKE_CURRENT_BINARY_DIR}/generated")
  set(stubs_generated)
  foreach(service health reflection)
    set(proto "${CMAKE_CURRENT_SOURCE_DIR}/server/${service}.proto")
    set(outputs "${stubs_dir}/${service}.pb.cc" "${stubs_dir}/${service}.grpc.pb.cc"
                "${stubs_dir}/${service}.pb.h" "${stubs_dir}/${service}.grpc.pb.h")
    add_custom_command(
      OUTPUT ${outputs}
      COMMAND ${CMAKE_COMMAND} -E make_directory "${stubs_dir}"
      COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}/server
              --cpp_out=${stubs_dir} --grpc_out=${stubs_dir}
              --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${proto}
      DEPENDS ${proto})
    list(APPEND stubs_generated "${stubs_dir}/${service}.pb.cc" "${stubs_dir}/${service}.grpc.pb.cc")
  endforeach()
  add_library(retarget_test_grpc_stubs STATIC ${stubs_generated})
  target_include_directories(retarget_test_grpc_stubs SYSTEM PUBLIC "${stubs_dir}")
  target_link_libraries(retarget_test_grpc_stubs PUBLIC protobuf::libprotobuf gRPC::grpc++)
  target_compile_options(retarget_test_grpc_stubs PRIVATE -w)
  # ServerPythonClientTest runs the generated Python module against the server.
  set(python_client_target "")
  if(TARGET retarget_python_client AND RETARGET_PYTHON)
    set(python_client_target retarget_python_client)
  endif()
  set(server_suite_args
    LIBS retarget_server_lib retarget_test_grpc_stubs nlohmann_json::nlohmann_json
    SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/server/server_test_util.cc
            ${CMAKE_CURRENT_SOURCE_DIR}/server/raw_http2_client.cc
            ${CMAKE_CURRENT_SOURCE_DIR}/model/nn/stream_test_util.cc
    DEPENDS retarget retarget-server retarget-client ${python_client_target}
    DEFINITIONS RETARGET_SOURCE_DIR="${PROJECT_SOURCE_DIR}"
                RETARGET_PYTHON="${RETARGET_PYTHON}"
                RETARGET_PYTHON_MODULE_DIR="${CMAKE_BINARY_DIR}/python")
  retarget_test_suite(retarget_server_tests server ${server_suite_args}
    EXCLUDE chaos_test.cc PROPERTIES TIMEOUT 300)
  # The storm (1,000 streams with kills, reloads and bad input; CI runs it under
  # ASan + UBSan): its own binary, so its ASan options are its own; `ctest -L chaos`.
  retarget_test_suite(retarget_chaos_tests server ${server_suite_args}
    ONLY chaos_test.cc PROPERTIES TIMEOUT 900 LABELS chaos)
endif()

# deploy/ (Dockerfiles, compose, Kubernetes) agrees with the image and with the
# binaries' --help: tests/deploy/manifests_test.py (Debian's python3-yaml).
find_program(RETARGET_DEPLOY_PYTHON python3 PATHS /usr/bin NO_DEFAULT_PATH)
if(RETARGET_DEPLOY_PYTHON AND TARGET retarget-server AND TARGET retarget-client
   AND TARGET retarget-train)
  add_test(NAME Deploy.Manifests
    COMMAND ${RETARGET_DEPLOY_PYTHON} ${CMAKE_CURRENT_SOURCE_DIR}/deploy/manifests_test.py
            ${PROJECT_SOURCE_DIR} $<TARGET_FILE:retarget-server> $<TARGET_FILE:retarget-client>
            $<TARGET_FILE:retarget-train>)
endif()

# deploy/build-image.sh --prebuilt refuses a folder without the binaries, naming the
# missing one, before podman runs, and leaves no deploy/prebuilt behind.
add_test(NAME Deploy.PrebuiltImageNeedsTheBinaries
  COMMAND sh ${CMAKE_CURRENT_SOURCE_DIR}/deploy/prebuilt_refused_test.sh ${PROJECT_SOURCE_DIR}
          ${CMAKE_CURRENT_BINARY_DIR}/no-such-bin)
