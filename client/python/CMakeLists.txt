# The Python client module: retarget_pb2.py and retarget_pb2_grpc.py generated
# from proto/retarget/v1/retarget.proto beside the hand-written __init__.py in
# build/python/retarget_client/ (PYTHONPATH=build/python).
find_program(GRPC_PYTHON_PLUGIN grpc_python_plugin)
find_program(RETARGET_PROTOC protoc)
if(NOT GRPC_PYTHON_PLUGIN OR NOT RETARGET_PROTOC)
  message(STATUS "protoc or grpc_python_plugin not found: the Python client is not generated")
  return()
endif()

# A python3 that can import grpc (Debian's python3-grpcio lives in /usr/bin's).
set(RETARGET_PYTHON "")
foreach(candidate /usr/bin/python3 python3)
  find_program(candidate_path ${candidate} NO_CACHE)
  if(candidate_path)
    execute_process(COMMAND ${candidate_path} -c "import grpc, google.protobuf"
                    RESULT_VARIABLE import_result OUTPUT_QUIET ERROR_QUIET)
    if(import_result EQUAL 0)
      set(RETARGET_PYTHON ${candidate_path})
      break()
    endif()
  endif()
  unset(candidate_path)
endforeach()
set(RETARGET_PYTHON "${RETARGET_PYTHON}" CACHE INTERNAL "python3 with grpc for the Python client")

set(package_dir "${CMAKE_BINARY_DIR}/python/retarget_client")
set(proto_dir "${PROJECT_SOURCE_DIR}/proto/retarget/v1")
set(outputs "${package_dir}/retarget_pb2.py" "${package_dir}/retarget_pb2_grpc.py"
            "${package_dir}/__init__.py")
add_custom_command(
  OUTPUT ${outputs}
  COMMAND ${CMAKE_COMMAND} -E make_directory "${package_dir}"
  # proto_path = the proto's own folder: the modules are retarget_pb2(_grpc),
  # and the package-relative import fix below makes them a package's modules.
  COMMAND ${RETARGET_PROTOC} --proto_path=${proto_dir} --python_out=${package_dir}
          --grpc_python_out=${package_dir} --plugin=protoc-gen-grpc_python=${GRPC_PYTHON_PLUGIN}
          ${proto_dir}/retarget.proto
  COMMAND ${CMAKE_COMMAND} -DFILE=${package_dir}/retarget_pb2_grpc.py
          -P ${CMAKE_CURRENT_SOURCE_DIR}/relative_import.cmake
  COMMAND ${CMAKE_COMMAND} -E copy ${CMAKE_CURRENT_SOURCE_DIR}/retarget_client/__init__.py
          ${package_dir}/__init__.py
  DEPENDS ${proto_dir}/retarget.proto ${CMAKE_CURRENT_SOURCE_DIR}/retarget_client/__init__.py
          ${CMAKE_CURRENT_SOURCE_DIR}/relative_import.cmake
  COMMENT "Generating the Python client module from retarget/v1/retarget.proto")
add_custom_target(retarget_python_client ALL DEPENDS ${outputs})
