// Finding a humanoid's main joints from the shape of its hierarchy alone, for
// skeletons whose joint names no naming rule knows (model/core/joint_map.h).
#pragma once

#include <array>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/skeleton.h"
#include "model/core/motion.h"

namespace retarget {

// The joints a humanoid's shape determines: Hips, Spine2 (the chest the arms
// and the head hang from), Head, and for each side UpLeg, Leg, Foot, Arm,
// ForeArm, Hand and, where the chains go on, ToeBase and Shoulder. -1 where
// the shape says nothing (Spine, Spine1, Neck: the hierarchy rules of
// joint_map find those, and a toe or clavicle the file lacks).
struct TopologyBindings {
  std::array<int, kCanonicalJointCount> joints;
  // How each choice was made, for `retarget inspect` and apply's notes.
  std::vector<std::string> notes;
};

// A humanoid is two mirrored leg chains (the same layout, lengths within
// 25 %, about as many joints) and a spine, meeting at the hips, the spine
// ending in a joint (the chest) with two mirrored arm chains and a head chain.
// A leg's two longest consecutive bones are the thigh and shin; an arm's hand
// is where its fingers branch (else as for a leg), its forearm, upper arm and
// clavicle the points before it. The pose the shape is read in must show each
// leg pointing away from the spine and the hands well above the feet (a
// quadruped is refused): the rest pose, else (bones along their X axes make
// it a line) up to 8 frames spread over `motion` (nullptr: the rest pose
// only). Left and right come from `name_sides` (per joint 'L', 'R' or 0) when
// the names tell them apart, else from the facing: up along the spine,
// forward along the feet and the knees' bend, left = up x forward (in the
// rest pose, or by the majority of the frames). FailedPrecondition says why a
// skeleton is not taken for a humanoid.
absl::StatusOr<TopologyBindings> BindByTopology(const Skeleton& skeleton,
                                                const std::vector<char>& name_sides,
                                                const Motion* motion = nullptr);

}  // namespace retarget
