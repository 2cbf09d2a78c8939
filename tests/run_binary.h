// Running the project's binaries from tests.
#pragma once

#include <string>
#include <vector>

namespace retarget::testing {

struct RunResult {
  int exit_code = -1;  // -1 when the command could not run or was killed
  std::string output;  // stdout and stderr together
};

// Runs build/bin/<binary> with `args` (each shell-quoted) and waits for it.
RunResult RunBinary(const std::string& binary, const std::vector<std::string>& args);

}  // namespace retarget::testing
