// libFuzzer target: a user joint-map JSON file (ReadUserJointMap) applied to a
// procedural humanoid (MapToCanonical with the map). Any input must give a
// value or an error naming the problem, never a crash, a hang or a leak.
#include <cstddef>
#include <cstdint>
#include <string>

#include "fuzz/fuzz_file.h"
#include "model/core/joint_map.h"
#include "model/core/procedural.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  static const retarget::Skeleton humanoid = retarget::MakeHumanoid(retarget::HumanoidProportions{});
  const std::string path = retarget::fuzz::WriteInput(data, size, ".json");
  absl::StatusOr<retarget::UserJointMap> user = retarget::ReadUserJointMap(path);
  if (!user.ok()) return 0;
  absl::StatusOr<retarget::JointMap> map = retarget::MapToCanonical(humanoid, *user);
  if (map.ok()) (void)retarget::ValidateJointMap(humanoid, *map, "fuzz");
  return 0;
}
