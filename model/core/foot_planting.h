// Contact-aware foot cleanup ("planting") on a retargeted target, for every
// method (copy, the learned models), offline and live: while a source foot
// joint is in contact (foot_contacts.h), its target joint is held where it
// touched down, and the leg is re-solved to reach it.
//
// Per frame, causal (the state carries only what frames up to t decided, so a
// stream's frames equal the clip's):
//  - touchdown: the joint's hold is where the target joint was on the previous
//    output frame, so a plant starts without a jump; release: the joint blends
//    from its hold back to the method's own pose over `release_s`;
//  - a hold is horizontal: the joint keeps the method's own height (what slides
//    is the horizontal position; holding the height too bends the knee of a
//    nearly straight stance leg far from the method's pose: measured, local
//    MSE 1.36x copy's vs 1.23x on Aj -> Kaya at the same skate);
//  - desired ankle: the held ankle when the ankle is planted; with only the toe
//    planted, the foot is moved so its toe stays put (the foot pivots on the
//    toe as the method's own foot rotation says); with both, the foot's
//    rotation also turns its toe towards the toe's hold;
//  - the foot's orientation is otherwise the method's own, and no foot joint
//    goes below the target's floor: the source's floor mapped as copy maps
//    the hips (target_ground + ratio * (floor - source_ground)), corrected by
//    where the method itself has put planted feet (the lowest touchdown
//    relative to it: rest feet are not posed as standing, so the mapping alone
//    misses by centimetres). The source's floor follows a clip stepping down
//    from a box, so the target's does too;
//  - the root is lowered only when a planted leg cannot reach (at most
//    `max_root_drop` x the target's leg length), then each leg is re-solved by
//    two-bone IK (two_bone_ik.h) with the knee in the method's own leg plane.
// Frames where no foot is planted and none is below the floor are left exactly
// as the method wrote them.
//
// Assumes the joints between a leg's canonical joints keep their local
// rotation (true of every rig we map; same-name joints copied from the source
// are outside the legs).
#pragma once

#include <array>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/animation.h"
#include "model/core/copy_retarget.h"
#include "model/core/foot_contacts.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"

namespace retarget {

// Whether planting is on when a caller does not say (`retarget apply
// --contacts`, OpenSession.contacts): chosen by measurement, docs/RESULTS.md
// "Feet that stay planted".
inline constexpr bool kPlantFeetByDefault = false;

struct FootPlantingOptions {
  FootContactOptions contacts;
  double release_s = 0.1;
  double max_root_drop = 0.25;
  // A plant lets go (blends out, and waits for the source's next touchdown)
  // once its hold lies further than this x the target's leg length from where
  // the method puts the joint: the method's pose and the source disagree there
  // (a toe sliding as the foot rolls), and holding on would bend the leg away
  // from both. <= 0: never.
  double max_hold_offset = 0.1;
};

class FootPlanter {
 public:
  // `target` must outlive the planter. InvalidArgument for a map that does not
  // fit, fps <= 0, or bodies without hips above their feet.
  static absl::StatusOr<FootPlanter> Create(
      const std::array<Transform, kCanonicalJointCount>& source_rest, const Skeleton& target,
      const JointMap& target_map, double fps,
      const FootPlantingOptions& options = FootPlantingOptions());

  // `source_canonical`: the source's 22 canonical world transforms at this
  // frame; `frame` of `motion` (on the target skeleton) is the method's output
  // for it, adjusted in place.
  void Step(const Transform* source_canonical, int frame, Motion* motion);
  // Forgets every frame (the next one is a first frame).
  void Reset();

  const FootContactDetector& contacts() const { return detector_; }
  // Target legs that can be planted (2 for any mapped humanoid whose UpLeg,
  // Leg and Foot are joints of its own).
  int usable_legs() const;

 private:
  struct Leg {
    int thigh = -1;  // target joints
    int shin = -1;
    int foot = -1;
    int ankle_slot = 0;  // index into kSkateJoints
    int toe_slot = 0;
    bool usable = false;
  };
  struct Plant {
    double weight = 0.0;  // 1 while in contact, falling to 0 after release
    glm::dvec3 hold{0.0};
    bool in_contact = false;
    bool let_go = false;  // released for its offset; waits for the contact to end
  };
  FootPlanter(const std::array<Transform, kCanonicalJointCount>& source_rest, double fps,
              const FootPlantingOptions& options)
      : options_(options), fps_(fps), detector_(source_rest, fps, options.contacts) {}

  // Where the ankle of `leg` should go this frame (world_/canonical_ current),
  // and the rotation turning the foot (left-multiplied onto its world rotation).
  glm::dvec3 DesiredAnkle(const Leg& leg, glm::dquat* foot_turn) const;
  void UpdatePlants();
  // Moves the target's root (world units) on `frame`; world_ must be current.
  void MoveRoot(const glm::dvec3& by, int frame, Motion* motion);
  // Re-solves one leg; false when it needed no change.
  bool SolveLeg(const Leg& leg, int frame, Motion* motion);
  void Refresh(int frame, const Motion& motion);
  // The source's floor so far, mapped onto the target as copy maps the hips.
  double MappedFloor() const;

  const Skeleton* target_ = nullptr;
  JointMap target_map_;
  FootPlantingOptions options_;
  double fps_ = 30.0;
  double target_leg_length_ = 0.0;
  RootScale scale_;
  std::array<double, kFootJointCount> target_standing_height_{};
  // The target's floor is the source's (running) floor mapped as copy maps the
  // hips, plus this offset: the lowest of the touchdowns so far (each hold's
  // height less its joint's standing height, less the mapped floor then).
  // None before the first touchdown.
  std::optional<double> floor_offset_;
  FootContactDetector detector_;
  std::array<Leg, 2> legs_;
  std::array<Plant, kFootJointCount> plants_;
  std::optional<std::array<glm::dvec3, kFootJointCount>> last_output_;
  // Scratch, one frame.
  std::vector<Transform> world_;
  std::array<Transform, kCanonicalJointCount> canonical_;
};

// The whole clip through one FootPlanter, frame by frame (what a stream does
// per frame): `motion` is the method's output for `source` on `target`.
absl::Status PlantFeet(const Animation& source, const JointMap& source_map, const Skeleton& target,
                       const JointMap& target_map, const FootPlantingOptions& options,
                       Motion* motion);

}  // namespace retarget
