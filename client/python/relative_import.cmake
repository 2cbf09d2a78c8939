# Makes the generated gRPC module import its message module from its own package.
file(READ "${FILE}" text)
string(REPLACE "import retarget_pb2 as" "from . import retarget_pb2 as" text "${text}")
file(WRITE "${FILE}" "${text}")
