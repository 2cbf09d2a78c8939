// Which feet are on the ground, decided causally on the source motion (frames
// up to t only, so a live stream and a whole clip agree), for foot planting.
//
// Per foot joint (LeftFoot, LeftToeBase, RightFoot, RightToeBase: kSkateJoints):
//   height(t) = y(t) - floor(t) - standing height of the joint (its rest height
//               above the rest pose's lowest foot joint: an ankle standing flat
//               is at height 0, not at its ankle height);
//   speed(t)  = |p(t) - p(t-1)| * fps (3-D; none on the first frame).
// A joint enters contact when height < enter_height * L and speed <
// enter_speed * L, and leaves it when height > exit_height * L or speed >
// exit_speed * L (hysteresis: a foot resting near the thresholds does not
// flicker). L = the source's leg length (rest hips height above its lowest
// foot joint), so thresholds scale with the body and hold at any frame rate.
// floor(t) = the lowest foot joint Y over frames 0..t: it comes from the clip
// (a clip standing at Y = -50 plants at -50), never assumed at 0. Only feet are
// ever candidates: a clip lying down or sitting plants no hands or hips.
#pragma once

#include <array>
#include <optional>
#include <vector>

#include <glm/vec3.hpp>

#include "model/core/canonical_skeleton.h"
#include "model/core/metrics.h"
#include "model/core/transform.h"

namespace retarget {

inline constexpr int kFootJointCount = static_cast<int>(kSkateJoints.size());

struct FootContactOptions {
  // Multiples of the leg length L (heights) and of L per second (speeds).
  // The speeds were chosen by measurement (docs/RESULTS.md "Feet that stay
  // planted"): 0.35 / 0.6 L/s held turning and shuffling feet that Mixamo's
  // own retargets let slide (local MSE 1.14x copy's vs 1.11x at 0.2 / 0.35,
  // at the same skate); 0.12 / 0.25 misses plants (skate 0.55x vs 0.52x).
  double enter_height = 0.05;
  double exit_height = 0.08;
  double enter_speed = 0.2;
  double exit_speed = 0.35;
};

class FootContactDetector {
 public:
  // `source_rest`: the source's canonical rest transforms (joint_map.h).
  FootContactDetector(const std::array<Transform, kCanonicalJointCount>& source_rest, double fps,
                      const FootContactOptions& options = FootContactOptions());

  // Takes the next frame's canonical world transforms of the source (22).
  void Push(const Transform* source_canonical);
  // Forgets every frame (the next one is a first frame).
  void Reset();

  // Whether foot joint i (kSkateJoints order) is in contact after the last Push.
  bool contact(int i) const { return contact_[i]; }
  // The floor height so far; 0 before the first frame.
  double floor() const { return floor_.value_or(0.0); }
  double leg_length() const { return leg_length_; }

 private:
  FootContactOptions options_;
  double fps_ = 30.0;
  double leg_length_ = 0.0;
  std::array<double, kFootJointCount> standing_height_{};
  std::optional<double> floor_;
  std::optional<std::array<glm::dvec3, kFootJointCount>> previous_;
  std::array<bool, kFootJointCount> contact_{};
};

// The detector over a whole clip: `world` holds its canonical world transforms
// frame-major (CanonicalWorldTransforms); the result is frame-major too,
// kFootJointCount flags per frame (kSkateJoints order).
std::vector<bool> DetectFootContacts(const std::vector<Transform>& world,
                                     const std::array<Transform, kCanonicalJointCount>& rest,
                                     double fps,
                                     const FootContactOptions& options = FootContactOptions());

// The same question asked of a whole clip after the fact, in a file's own
// axes (any up axis, any unit) and without hysteresis: what the reference
// pose (how a foot lies flat) and the no-truth score (pose_fidelity.h) read.
// The clip's floor: the 5th percentile over its frames of the lowest foot or
// toe along `up`; `world` holds canonical world transforms, frame-major
// (CanonicalWorldTransforms). 0 for an empty clip.
double ClipFloor(const std::vector<Transform>& world, const glm::dvec3& up);
// A foot within this many leg lengths of the floor is on it.
inline constexpr double kOnFloorLegs = 0.1;
// A foot moving along its floor slower than this is planted: a walking
// foot's stance drifts well under a tenth of a leg per second, its swing
// moves at several legs per second.
inline constexpr double kPlantedLegsPerSecond = 0.5;
// When canonical foot `foot` (kLeftFoot or kRightFoot; its toe is foot + 1)
// is planted at `current`: its lower end (ankle or toe) within kOnFloorLegs
// of `floor` and its ankle moving along the floor since `previous` under
// kPlantedLegsPerSecond. Then its speed along the floor in leg lengths per
// second, else none.
std::optional<double> PlantedFootSpeed(const Transform* previous, const Transform* current,
                                       int foot, const glm::dvec3& up, double floor, double leg,
                                       double fps);

}  // namespace retarget
