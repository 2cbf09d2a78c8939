// Procedural humanoids and motions, for demos and tests that must run without
// the real motion data. Deterministic: the same arguments give the same bits.
//
// Conventions of every skeleton made here: the joints are exactly the 22
// canonical joints (canonical_skeleton.h) in canonical order with canonical
// parents, End Sites on Head, LeftHand, RightHand, LeftToeBase and RightToeBase;
// Y up, facing +Z, the character's left on +X; identity rest rotations; the
// rest pose is a T-pose standing on Y = 0 (the toe joints touch the floor);
// units are centimetres; BVH channels (root: X/Y/Z position + ZXY rotation,
// others ZXY rotation).
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"

namespace retarget {

// Lengths in cm before `scale`; standing height is about
// leg_length + pelvis_height + torso_length + neck_length + head_length.
struct HumanoidProportions {
  double scale = 1.0;            // multiplies every length below
  double leg_length = 88.0;      // hip joint (LeftUpLeg) to the floor
  double pelvis_height = 6.0;    // Hips above the hip joints
  double torso_length = 50.0;    // Hips to Neck
  double neck_length = 10.0;     // Neck to Head
  double head_length = 22.0;     // Head to the crown (End Site)
  double arm_length = 56.0;      // LeftArm (shoulder joint) to LeftHand (wrist)
  double hand_length = 18.0;     // wrist to finger tips (End Site)
  double hip_width = 18.0;       // between the two hip joints
  double shoulder_width = 36.0;  // between the two shoulder (LeftArm) joints
  double foot_length = 24.0;     // ankle to the toe tip, along +Z
};

// Preset names: "average", "tall", "short_legs", "long_arms", "child".
std::vector<std::string> HumanoidPresetNames();
// InvalidArgument listing the presets for an unknown name.
absl::StatusOr<HumanoidProportions> HumanoidPreset(std::string_view name);

Skeleton MakeHumanoid(const HumanoidProportions& proportions);

// Motion kinds: "walk" (walk cycle travelling along +Z), "squat", "wave" (right
// arm), "jump" (in place: crouch, flight, landing) and "turn" (stepping in place
// while turning left about +Y at 90 deg/s). All but turn are periodic.
std::vector<std::string> ProceduralMotionKinds();

// A motion for `skeleton`, which must have the canonical joints with canonical
// parents and identity rest rotations (as MakeHumanoid makes; other joints keep
// their rest pose). The root's world translation is in translations[joint 0].
// Legs are placed by two-bone IK on planned foot positions, so planted feet do
// not slide and stay on the floor. InvalidArgument for an unknown kind (listing
// the kinds), frame_count < 1, fps <= 0 or an unsuitable skeleton.
absl::StatusOr<Motion> MakeProceduralMotion(const Skeleton& skeleton, std::string_view kind,
                                            int frame_count, double fps);

// MakeHumanoid(HumanoidPreset(preset)) with MakeProceduralMotion on it; source is
// "procedural:<preset>:<kind>".
absl::StatusOr<Animation> MakeProceduralAnimation(std::string_view preset, std::string_view kind,
                                                  int frame_count, double fps);

}  // namespace retarget
