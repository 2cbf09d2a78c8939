// The `retarget-client` command line (client_main.cc calls this).
#pragma once

#include <string>
#include <vector>

namespace retarget {

extern const char kClientUsage[];

// Runs `retarget-client ARGS...` (args without the program name) and returns
// the exit code: 0 success; 1 failure (server errors, unreachable server, a
// failed stream; late or dropped frames alone do not fail a stream); 2 bad
// usage (unknown command or flag) or any other InvalidArgument error.
int RunClientMain(const std::vector<std::string>& args);

}  // namespace retarget
