include(GoogleTest)

# Tests mirror the source tree: tests/model/core/foo_test.cc tests model/core/foo.cc.
file(GLOB RETARGET_CORE_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/model/core/*_test.cc)
add_executable(retarget_core_tests ${RETARGET_CORE_TESTS} test_data.cc run_binary.cc)
target_include_directories(retarget_core_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_core_tests PRIVATE retarget_core GTest::gtest_main GTest::gmock tinygltf
  nlohmann_json::nlohmann_json)
target_compile_definitions(retarget_core_tests PRIVATE
  RETARGET_SHARED_DATA="${RETARGET_SHARED_DATA}"
  RETARGET_UNPACKED_DATA="${RETARGET_UNPACKED_DATA}"
  RETARGET_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
if(TARGET unpack_data)
  add_dependencies(retarget_core_tests unpack_data)
endif()
gtest_discover_tests(retarget_core_tests DISCOVERY_TIMEOUT 60)

# Tests of the command-line tools (tests/model/tools/foo_test.cc tests model/tools/foo.cc);
# some run the real `retarget` binary, so it is built first.
file(GLOB RETARGET_TOOLS_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/model/tools/*_test.cc)
add_executable(retarget_tools_tests ${RETARGET_TOOLS_TESTS} test_data.cc run_binary.cc)
target_include_directories(retarget_tools_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_tools_tests PRIVATE retarget_cli GTest::gtest_main GTest::gmock
  nlohmann_json::nlohmann_json)
target_compile_definitions(retarget_tools_tests PRIVATE
  RETARGET_SHARED_DATA="${RETARGET_SHARED_DATA}"
  RETARGET_UNPACKED_DATA="${RETARGET_UNPACKED_DATA}"
  RETARGET_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
add_dependencies(retarget_tools_tests retarget)
if(TARGET unpack_data)
  add_dependencies(retarget_tools_tests unpack_data)
endif()
gtest_discover_tests(retarget_tools_tests DISCOVERY_TIMEOUT 60)

# Tests of model/checkpoint (no LibTorch).
file(GLOB RETARGET_CHECKPOINT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/model/checkpoint/*_test.cc)
add_executable(retarget_checkpoint_tests ${RETARGET_CHECKPOINT_TESTS})
target_include_directories(retarget_checkpoint_tests PRIVATE ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_checkpoint_tests PRIVATE retarget_checkpoint GTest::gtest_main
  GTest::gmock nlohmann_json::nlohmann_json)
gtest_discover_tests(retarget_checkpoint_tests DISCOVERY_TIMEOUT 60)

if(TARGET retarget_nn)
  file(GLOB RETARGET_NN_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/model/nn/*_test.cc)
  if(RETARGET_NN_TESTS)
    add_executable(retarget_nn_tests ${RETARGET_NN_TESTS} test_data.cc run_binary.cc
      ${CMAKE_CURRENT_SOURCE_DIR}/model/nn/stream_test_util.cc)
    target_include_directories(retarget_nn_tests PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(retarget_nn_tests PRIVATE retarget_nn GTest::gtest_main GTest::gmock)
    target_compile_definitions(retarget_nn_tests PRIVATE
      RETARGET_SHARED_DATA="${RETARGET_SHARED_DATA}"
      RETARGET_UNPACKED_DATA="${RETARGET_UNPACKED_DATA}"
      RETARGET_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
    # The stream tests run `retarget apply --model` through the real binary.
    add_dependencies(retarget_nn_tests retarget)
    gtest_discover_tests(retarget_nn_tests DISCOVERY_TIMEOUT 120)
  endif()
endif()

if(TARGET retarget_train)
  file(GLOB RETARGET_TRAIN_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/model/train/*_test.cc)
  if(RETARGET_TRAIN_TESTS)
    add_executable(retarget_train_tests ${RETARGET_TRAIN_TESTS} test_data.cc run_binary.cc)
    target_include_directories(retarget_train_tests PRIVATE ${PROJECT_SOURCE_DIR})
    target_link_libraries(retarget_train_tests PRIVATE retarget_train GTest::gtest_main GTest::gmock)
    target_compile_definitions(retarget_train_tests PRIVATE
      RETARGET_SHARED_DATA="${RETARGET_SHARED_DATA}"
      RETARGET_UNPACKED_DATA="${RETARGET_UNPACKED_DATA}"
      RETARGET_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}"
      RETARGET_SOURCE_DIR="${PROJECT_SOURCE_DIR}")
    add_dependencies(retarget_train_tests retarget-train)
    if(TARGET unpack_data)
      add_dependencies(retarget_train_tests unpack_data)
    endif()
    gtest_discover_tests(retarget_train_tests DISCOVERY_TIMEOUT 120)
  endif()
endif()

# Tests of client/ and proto/convert (tests/client/*_test.cc), against a fake
# service that lives only here (fake_retargeter.cc). Some run `retarget-client`.
if(TARGET retarget_client_lib)
  file(GLOB RETARGET_CLIENT_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/client/*_test.cc)
  add_executable(retarget_client_tests ${RETARGET_CLIENT_TESTS} client/fake_retargeter.cc
    test_data.cc run_binary.cc)
  target_include_directories(retarget_client_tests PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(retarget_client_tests PRIVATE retarget_client_lib GTest::gtest_main
    GTest::gmock)
  target_compile_definitions(retarget_client_tests PRIVATE
    RETARGET_SHARED_DATA="${RETARGET_SHARED_DATA}"
    RETARGET_UNPACKED_DATA="${RETARGET_UNPACKED_DATA}"
    RETARGET_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(retarget_client_tests retarget-client)
  gtest_discover_tests(retarget_client_tests DISCOVERY_TIMEOUT 60)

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
  # Client stubs of grpc.health.v1 for the tests.
  set(health_dir "${CMAKE_CURRENT_BINARY_DIR}/generated")
  set(health_generated "${health_dir}/health.pb.cc" "${health_dir}/health.grpc.pb.cc")
  add_custom_command(
    OUTPUT ${health_generated} "${health_dir}/health.pb.h" "${health_dir}/health.grpc.pb.h"
    COMMAND ${CMAKE_COMMAND} -E make_directory "${health_dir}"
    COMMAND protobuf::protoc --proto_path=${CMAKE_CURRENT_SOURCE_DIR}/server
            --cpp_out=${health_dir} --grpc_out=${health_dir}
            --plugin=protoc-gen-grpc=${GRPC_CPP_PLUGIN} ${CMAKE_CURRENT_SOURCE_DIR}/server/health.proto
    DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/health.proto)
  add_library(retarget_test_health STATIC ${health_generated})
  target_include_directories(retarget_test_health SYSTEM PUBLIC "${health_dir}")
  target_link_libraries(retarget_test_health PUBLIC protobuf::libprotobuf gRPC::grpc++)
  target_compile_options(retarget_test_health PRIVATE -w)
  file(GLOB RETARGET_SERVER_TESTS CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/server/*_test.cc)
  add_executable(retarget_server_tests ${RETARGET_SERVER_TESTS} test_data.cc run_binary.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/server/server_test_util.cc
    ${CMAKE_CURRENT_SOURCE_DIR}/model/nn/stream_test_util.cc)
  target_include_directories(retarget_server_tests PRIVATE ${PROJECT_SOURCE_DIR})
  target_link_libraries(retarget_server_tests PRIVATE retarget_server_lib retarget_test_health GTest::gtest_main
    GTest::gmock)
  target_compile_definitions(retarget_server_tests PRIVATE
    RETARGET_SHARED_DATA="${RETARGET_SHARED_DATA}"
    RETARGET_UNPACKED_DATA="${RETARGET_UNPACKED_DATA}"
    RETARGET_BIN_DIR="${CMAKE_RUNTIME_OUTPUT_DIRECTORY}")
  add_dependencies(retarget_server_tests retarget retarget-server)
  gtest_discover_tests(retarget_server_tests DISCOVERY_TIMEOUT 120 PROPERTIES TIMEOUT 300)
endif()
