// libFuzzer target: a checkpoint's manifest.json text (ManifestFromText, what the
// server's model repository reads for every version it finds). Whatever parses
// must write back (ManifestToJson) and read again to an equal JSON (it aborts,
// printing both, if not). Any input must give a value or an error naming the
// problem, never a crash, a hang or a leak.
#include <cstddef>
#include <cstdint>
#include <string_view>

#include "fuzz/round_trip.h"
#include "model/checkpoint/manifest.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  const std::string_view text(reinterpret_cast<const char*>(data), size);
  absl::StatusOr<retarget::Manifest> manifest = retarget::ManifestFromText(text, "fuzz");
  if (!manifest.ok()) return 0;
  const nlohmann::json written = retarget::ManifestToJson(*manifest);
  absl::StatusOr<retarget::Manifest> again = retarget::ManifestFromJson(written, "rewritten");
  retarget::fuzz::CheckRoundTrip("manifest", written, again, retarget::ManifestToJson);
  return 0;
}
