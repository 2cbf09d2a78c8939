// `retarget-client`: talks to a retarget server (models, health, clip, stream).
#include <string>
#include <vector>

#include "client/client_command.h"
#include "proto/grpc_runtime.h"

int main(int argc, char** argv) {
  retarget::SetMutexDeadlockDetectionForBuild();
  return retarget::RunClientMain(std::vector<std::string>(argv + 1, argv + argc));
}
