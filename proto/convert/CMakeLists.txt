# Core types <-> retarget.v1 messages, shared by the client and the server.
add_library(retarget_proto_convert STATIC proto_convert.cc)
target_include_directories(retarget_proto_convert PUBLIC ${PROJECT_SOURCE_DIR})
target_link_libraries(retarget_proto_convert PUBLIC retarget_proto retarget_core)
