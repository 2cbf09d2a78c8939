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
// Only when Cairo was found at build time (RETARGET_HAVE_PREVIEW).
absl::Status RunPreviewCommand(const std::vector<std::string>& args);
absl::Status RunChartCommand(const std::vector<std::string>& args);
absl::Status RunCurvesCommand(const std::vector<std::string>& args);

}  // namespace retarget
