// The subcommands of `retarget`, one file each.
#pragma once

#include <string>
#include <vector>

#include "absl/status/status.h"

namespace retarget {

absl::Status RunApplyCommand(const std::vector<std::string>& args);
absl::Status RunEvalCommand(const std::vector<std::string>& args);
absl::Status RunInspectCommand(const std::vector<std::string>& args);
absl::Status RunGenerateCommand(const std::vector<std::string>& args);

}  // namespace retarget
