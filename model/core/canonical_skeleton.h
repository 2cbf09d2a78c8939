// The 22 canonical joints every humanoid is mapped onto (method.md).
#pragma once

#include <array>
#include <string>
#include <string_view>

namespace retarget {

inline constexpr int kCanonicalJointCount = 22;

enum CanonicalJoint : int {
  kHips = 0,
  kSpine,
  kSpine1,
  kSpine2,
  kNeck,
  kHead,
  kLeftUpLeg,
  kLeftLeg,
  kLeftFoot,
  kLeftToeBase,
  kRightUpLeg,
  kRightLeg,
  kRightFoot,
  kRightToeBase,
  kLeftShoulder,
  kLeftArm,
  kLeftForeArm,
  kLeftHand,
  kRightShoulder,
  kRightArm,
  kRightForeArm,
  kRightHand,
};

inline constexpr std::array<std::string_view, kCanonicalJointCount> kCanonicalNames = {
    "Hips",          "Spine",        "Spine1",       "Spine2",      "Neck",        "Head",
    "LeftUpLeg",     "LeftLeg",      "LeftFoot",     "LeftToeBase", "RightUpLeg",  "RightLeg",
    "RightFoot",     "RightToeBase", "LeftShoulder", "LeftArm",     "LeftForeArm", "LeftHand",
    "RightShoulder", "RightArm",     "RightForeArm", "RightHand"};

inline constexpr std::array<int, kCanonicalJointCount> kCanonicalParents = {
    -1, 0, 1, 2, 3, 4, 0, 6, 7, 8, 0, 10, 11, 12, 3, 14, 15, 16, 3, 18, 19, 20};

// Index of a canonical joint name (exact, case-sensitive), or -1.
int CanonicalIndex(std::string_view name);
bool IsCanonicalName(std::string_view name);
// "Hips, Spine, ..." for error messages that list the valid names.
std::string CanonicalNameList();

}  // namespace retarget
