// Mapping a file's skeleton onto the 22 canonical joints.
#pragma once

#include <array>
#include <map>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "absl/status/statusor.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"
#include "model/core/transform.h"

namespace retarget {

// Where one canonical joint sits in a file's skeleton.
struct CanonicalBinding {
  // The skeleton joint whose world transform this canonical joint follows.
  int joint = -1;
  // A point in that joint's local frame: zero for a joint the file has; for a
  // joint the file lacks (a second spine joint in a two-spine rig, toes placed
  // at the foot's End Site) the synthesized position.
  glm::dvec3 local_offset{0.0};
  bool synthesized = false;
  // Which rule chose the joint, for `retarget inspect`: "user map", "name",
  // "shape" (model/core/humanoid_topology.h), "parent of the joint below",
  // "hierarchy" (where limbs and spine branch, the chain between) or
  // "synthesized".
  std::string rule;
};

struct JointMap {
  std::array<CanonicalBinding, kCanonicalJointCount> bindings;
  // Human-readable notes on choices made (folded joints, synthesized joints).
  std::vector<std::string> notes;
};

// Maps a humanoid skeleton automatically: by name (Mixamo with any prefix,
// CMU cgspeed and ASF, Bandai, Xsens MVN, OptiTrack, Unreal, Unity, VRM,
// Reallusion CC3, DAZ, 3ds Max biped), and where the names do not
// map it, by its shape (model/core/humanoid_topology.h). A skeleton that
// cannot be mapped gives InvalidArgument listing the missing canonical joints,
// why its shape is not a humanoid's, and how to pass a JSON map.
absl::StatusOr<JointMap> MapToCanonical(const Skeleton& skeleton);

// A user map: canonical name -> joint name in the file. Joints not named fall
// back to the automatic rules.
using UserJointMap = std::map<std::string, std::string>;
absl::StatusOr<JointMap> MapToCanonical(const Skeleton& skeleton, const UserJointMap& user_map);
// The same, where the names do not map and the rest pose shows no humanoid
// (bones along their X axes), reading the shape in frames of `motion` too
// (nullptr: the rest pose only).
absl::StatusOr<JointMap> MapToCanonical(const Skeleton& skeleton, const UserJointMap& user_map,
                                        const Motion* motion);

// OK when every binding of `map` names a joint of `skeleton`; otherwise
// InvalidArgument naming the canonical joint, with `which` ("source", "target")
// labelling the skeleton.
absl::Status ValidateJointMap(const Skeleton& skeleton, const JointMap& map, const char* which);

// Reads a JSON object {"Hips": "mixamorig:Hips", ...}; errors name the file.
absl::StatusOr<UserJointMap> ReadUserJointMap(const std::string& path);

// World transforms of the 22 canonical joints at every frame, frame-major
// (frame f, canonical joint c at f * 22 + c), by FK over the full hierarchy:
// rotation = the bound joint's world rotation, translation = its world transform
// applied to the binding's local_offset.
std::vector<Transform> CanonicalWorldTransforms(const Skeleton& skeleton, const JointMap& map,
                                                const Motion& motion);
// One frame of the same: `world` holds every joint's world transform
// (FrameWorld); `out` receives the 22 canonical transforms.
void CanonicalFromWorld(const JointMap& map, const std::vector<Transform>& world, Transform* out);
// The same for the rest pose.
std::array<Transform, kCanonicalJointCount> CanonicalRestTransforms(const Skeleton& skeleton,
                                                                    const JointMap& map);

}  // namespace retarget
