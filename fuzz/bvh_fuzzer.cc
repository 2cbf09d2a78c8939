// libFuzzer target: ParseBvh must return a value for any input, and whatever it
// accepts must format and parse again.
#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <string_view>

#include "model/core/bvh.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<retarget::Animation> animation = retarget::ParseBvh(text, "fuzz.bvh");
  if (!animation.ok()) return 0;
  absl::StatusOr<std::string> written = retarget::FormatBvh(*animation);
  // A parsed animation is always writable; anything else is a bug.
  if (!written.ok()) {
    std::fprintf(stderr, "FormatBvh failed on parsed input: %s\n",
                 written.status().ToString().c_str());
    std::abort();
  }
  absl::StatusOr<retarget::Animation> again = retarget::ParseBvh(*written, "fuzz-rewritten.bvh");
  if (!again.ok() || again->skeleton.size() != animation->skeleton.size() ||
      again->motion.frame_count() != animation->motion.frame_count()) {
    std::fprintf(stderr, "re-parse failed: %s\n", again.status().ToString().c_str());
    std::abort();
  }
  return 0;
}
