// Model names and version folder names under MODELS_DIR.
#pragma once

#include <cstdint>
#include <optional>
#include <string_view>

#include "absl/status/status.h"

namespace retarget {

inline constexpr size_t kMaxModelNameLength = 128;

// A model name is 1..128 of [A-Za-z0-9._-], not "." or "..", and does not start
// with '.' (hidden and temporary folders start with '.'). So a name is always one
// path component and no path built from it can leave MODELS_DIR.
// InvalidArgument naming the offending character (and its position) otherwise.
absl::Status ValidateModelName(std::string_view name);

// A version folder name: a positive decimal integer without sign or leading
// zeros that fits int64 ("1", "10"; not "0", "01", "+1", "1a", ".tmp-1-...").
std::optional<int64_t> ParseVersionName(std::string_view name);

}  // namespace retarget
