// libFuzzer target: glTF / GLB bytes through tinygltf and our reading of skins
// and animations (ListGltf, ReadGltf), then the automatic joint mapping and the
// body ratios of whatever reads. Any input must give a value or an error,
// never a crash, a hang or a leak.
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include "fuzz/fuzz_file.h"
#include "model/core/body_ratios.h"
#include "model/core/features.h"
#include "model/core/gltf.h"
#include "model/core/joint_map.h"

extern "C" int LLVMFuzzerTestOneInput(const uint8_t* data, size_t size) {
  // tinygltf tells GLB from JSON by the file name's extension.
  const bool binary = size >= 4 && data[0] == 'g' && data[1] == 'l' && data[2] == 'T' && data[3] == 'F';
  const std::string path = retarget::fuzz::WriteInput(data, size, binary ? ".glb" : ".gltf");
  (void)retarget::ListGltf(path);
  retarget::GltfReadOptions options;
  options.fps = 30.0;
  absl::StatusOr<retarget::Animation> animation = retarget::ReadGltf(path, options);
  if (!animation.ok()) return 0;
  absl::StatusOr<retarget::JointMap> map = retarget::MapToCanonical(animation->skeleton);
  if (!map.ok()) return 0;
  const std::vector<float> s =
      retarget::SkeletonVector(retarget::CanonicalRestTransforms(animation->skeleton, *map));
  (void)retarget::BodyRatiosFromSkeletonVector(s.data());
  (void)retarget::CanonicalWorldTransforms(animation->skeleton, *map, animation->motion);
  return 0;
}
