#include "model/core/foot_planting.h"

#include <algorithm>
#include <cmath>

#include <glm/geometric.hpp>

#include "absl/strings/str_format.h"
#include "model/core/forward_kinematics.h"
#include "model/core/status_macros.h"
#include "model/core/two_bone_ik.h"

namespace retarget {
namespace {

constexpr glm::dquat kIdentity(1.0, 0.0, 0.0, 0.0);

bool IsAncestor(const Skeleton& skeleton, int ancestor, int joint) {
  for (int j = skeleton.joints[joint].parent; j >= 0; j = skeleton.joints[j].parent) {
    if (j == ancestor) return true;
  }
  return false;
}

}  // namespace

absl::StatusOr<FootPlanter> FootPlanter::Create(
    const std::array<Transform, kCanonicalJointCount>& source_rest, const Skeleton& target,
    const JointMap& target_map, double fps, const FootPlantingOptions& options) {
  if (!(fps > 0.0) || !std::isfinite(fps)) {
    return absl::InvalidArgumentError(absl::StrFormat("foot planting: fps %g is not positive", fps));
  }
  RETURN_IF_ERROR(ValidateJointMap(target, target_map, "target"));
  const std::array<Transform, kCanonicalJointCount> target_rest =
      CanonicalRestTransforms(target, target_map);
  ASSIGN_OR_RETURN(const RootScale scale, ComputeRootScale(source_rest, target_rest));
  FootPlanter planter(source_rest, fps, options);
  planter.target_ = &target;
  planter.target_map_ = target_map;
  planter.scale_ = scale;
  planter.target_leg_length_ = target_rest[kHips].translation.y - scale.target_ground;
  for (int i = 0; i < kFootJointCount; ++i) {
    planter.target_standing_height_[i] =
        target_rest[kSkateJoints[i]].translation.y - scale.target_ground;
  }
  const int canonical_legs[2][4] = {{kLeftUpLeg, kLeftLeg, kLeftFoot, kLeftToeBase},
                                    {kRightUpLeg, kRightLeg, kRightFoot, kRightToeBase}};
  for (int side = 0; side < 2; ++side) {
    const CanonicalBinding* b[3];
    for (int k = 0; k < 3; ++k) b[k] = &target_map.bindings[canonical_legs[side][k]];
    Leg& leg = planter.legs_[side];
    leg.thigh = b[0]->joint;
    leg.shin = b[1]->joint;
    leg.foot = b[2]->joint;
    leg.ankle_slot = 2 * side;
    leg.toe_slot = 2 * side + 1;
    leg.usable = !b[0]->synthesized && !b[1]->synthesized && !b[2]->synthesized &&
                 IsAncestor(target, leg.thigh, leg.shin) && IsAncestor(target, leg.shin, leg.foot);
  }
  return planter;
}

double FootPlanter::MappedFloor() const {
  return scale_.target_ground + scale_.ratio * (detector_.floor() - scale_.source_ground);
}

int FootPlanter::usable_legs() const {
  return static_cast<int>(legs_[0].usable) + static_cast<int>(legs_[1].usable);
}

void FootPlanter::Reset() {
  detector_.Reset();
  plants_ = {};
  last_output_.reset();
  floor_offset_.reset();
}

void FootPlanter::Refresh(int frame, const Motion& motion) {
  FrameWorld(*target_, motion, frame, &world_);
  CanonicalFromWorld(target_map_, world_, canonical_.data());
}

void FootPlanter::UpdatePlants() {
  const double release_step = options_.release_s > 0.0 ? 1.0 / (options_.release_s * fps_) : 1.0;
  for (int i = 0; i < kFootJointCount; ++i) {
    Plant& plant = plants_[i];
    const glm::dvec3& free = canonical_[kSkateJoints[i]].translation;
    const glm::dvec2 offset(plant.hold.x - free.x, plant.hold.z - free.z);
    if (plant.in_contact && options_.max_hold_offset > 0.0 &&
        glm::length(offset) > options_.max_hold_offset * target_leg_length_) {
      plant.let_go = true;
    }
    if (!detector_.contact(i)) plant.let_go = false;
    if (detector_.contact(i) && !plant.let_go) {
      if (!plant.in_contact) {
        // Touchdown: hold the joint where the last output frame had it (where the
        // foot already is, so the plant starts without a jump).
        plant.hold = last_output_ ? (*last_output_)[i] : free;
        const double offset = plant.hold.y - target_standing_height_[i] - MappedFloor();
        floor_offset_ = std::min(floor_offset_.value_or(offset), offset);
        plant.in_contact = true;
      }
      plant.weight = 1.0;
    } else {
      plant.in_contact = false;
      plant.weight = std::max(0.0, plant.weight - release_step);
    }
  }
}

glm::dvec3 FootPlanter::DesiredAnkle(const Leg& leg, glm::dquat* foot_turn) const {
  const glm::dvec3& ankle = canonical_[kSkateJoints[leg.ankle_slot]].translation;
  const glm::dvec3& toe = canonical_[kSkateJoints[leg.toe_slot]].translation;
  const Plant& ankle_plant = plants_[leg.ankle_slot];
  const Plant& toe_plant = plants_[leg.toe_slot];
  const double wa = ankle_plant.weight;
  const double wt = toe_plant.weight;
  glm::dvec3 desired = ankle;
  // Held horizontally; the height stays the method's (above the floor, below).
  const glm::dvec3 ankle_hold(ankle_plant.hold.x, ankle.y, ankle_plant.hold.z);
  const glm::dvec3 toe_hold(toe_plant.hold.x, toe.y, toe_plant.hold.z);
  if (wa > 0.0) desired += wa * (ankle_hold - ankle);
  if (wt > 0.0) desired += (1.0 - wa) * wt * (toe_hold - toe);
  *foot_turn = kIdentity;
  if (wa > 0.0 && wt > 0.0) {
    *foot_turn = glm::slerp(kIdentity, RotationBetween(toe - ankle, toe_hold - desired), wa * wt);
  }
  if (floor_offset_.has_value()) {
    const double floor = MappedFloor() + *floor_offset_;
    const glm::dvec3 new_toe = desired + *foot_turn * (toe - ankle);
    const double lowest = std::min(desired.y, new_toe.y);
    if (lowest < floor) desired.y += floor - lowest;
  }
  return desired;
}

void FootPlanter::MoveRoot(const glm::dvec3& by, int frame, Motion* motion) {
  const int hips = target_map_.bindings[kHips].joint;
  const int parent_joint = target_->joints[hips].parent;
  const Transform& parent = parent_joint < 0 ? target_->root_parent : world_[parent_joint];
  const glm::dvec3 moved = world_[hips].translation + by;
  motion->translation(frame, hips) =
      (glm::inverse(parent.rotation) * (moved - parent.translation)) / parent.scale;
}

bool FootPlanter::SolveLeg(const Leg& leg, int frame, Motion* motion) {
  glm::dquat foot_turn;
  const glm::dvec3 desired = DesiredAnkle(leg, &foot_turn);
  const glm::dvec3& ankle = canonical_[kSkateJoints[leg.ankle_slot]].translation;
  if (desired == ankle && foot_turn == kIdentity) return false;
  const glm::dvec3& toe = canonical_[kSkateJoints[leg.toe_slot]].translation;
  const TwoBoneIkResult ik = SolveTwoBoneIk(world_[leg.thigh].translation,
                                            world_[leg.shin].translation, ankle, desired, toe - ankle);
  auto parent_rotation = [&](int joint) {
    const int parent = target_->joints[joint].parent;
    return parent < 0 ? target_->root_parent.rotation : world_[parent].rotation;
  };
  // Every joint below the thigh turns with it; below the shin, with both.
  const glm::dquat thigh_turn = ik.thigh_swing;
  const glm::dquat shin_turn = ik.shin_swing * ik.thigh_swing;
  motion->rotation(frame, leg.thigh) = glm::normalize(
      glm::inverse(parent_rotation(leg.thigh)) * (thigh_turn * world_[leg.thigh].rotation));
  motion->rotation(frame, leg.shin) =
      glm::normalize(glm::inverse(thigh_turn * parent_rotation(leg.shin)) *
                     (shin_turn * world_[leg.shin].rotation));
  motion->rotation(frame, leg.foot) =
      glm::normalize(glm::inverse(shin_turn * parent_rotation(leg.foot)) *
                     (foot_turn * world_[leg.foot].rotation));
  return true;
}

void FootPlanter::Step(const Transform* source_canonical, int frame, Motion* motion) {
  detector_.Push(source_canonical);
  Refresh(frame, *motion);
  UpdatePlants();

  // Lower the root only as far as a planted leg needs to reach its hold.
  double drop = 0.0;
  for (const Leg& leg : legs_) {
    if (!leg.usable || (plants_[leg.ankle_slot].weight == 0.0 && plants_[leg.toe_slot].weight == 0.0)) {
      continue;
    }
    glm::dquat unused;
    const glm::dvec3 to_target = DesiredAnkle(leg, &unused) - world_[leg.thigh].translation;
    const double reach = (glm::length(world_[leg.shin].translation - world_[leg.thigh].translation) +
                          glm::length(canonical_[kSkateJoints[leg.ankle_slot]].translation -
                                      world_[leg.shin].translation)) *
                         (1.0 - 1e-6);
    const double distance_sq = glm::dot(to_target, to_target);
    if (distance_sq <= reach * reach) continue;
    // Smallest d >= 0 with |to_target + d * up| = reach. Lowering cannot close a
    // horizontal gap (a body lying down): then the leg straightens instead.
    const double discriminant = to_target.y * to_target.y - (distance_sq - reach * reach);
    if (discriminant < 0.0) continue;
    drop = std::max(drop, -to_target.y - std::sqrt(discriminant));
  }
  drop = std::min(drop, options_.max_root_drop * target_leg_length_);
  if (drop > 0.0) {
    MoveRoot(glm::dvec3(0.0, -drop, 0.0), frame, motion);
    Refresh(frame, *motion);
  }
  bool changed = drop > 0.0;
  for (const Leg& leg : legs_) {
    if (!leg.usable) continue;
    if (SolveLeg(leg, frame, motion)) changed = true;
  }
  if (changed) Refresh(frame, *motion);
  std::array<glm::dvec3, kFootJointCount> out;
  for (int i = 0; i < kFootJointCount; ++i) out[i] = canonical_[kSkateJoints[i]].translation;
  last_output_ = out;
}

absl::Status PlantFeet(const Animation& source, const JointMap& source_map, const Skeleton& target,
                       const JointMap& target_map, const FootPlantingOptions& options,
                       Motion* motion) {
  RETURN_IF_ERROR(source.motion.Validate(source.skeleton));
  RETURN_IF_ERROR(ValidateJointMap(source.skeleton, source_map, "source"));
  RETURN_IF_ERROR(motion->Validate(target));
  const int frames = source.motion.frame_count();
  if (motion->frame_count() != frames) {
    return absl::InvalidArgumentError(
        absl::StrFormat("foot planting: the retargeted motion has %d frames, its source %d",
                        motion->frame_count(), frames));
  }
  ASSIGN_OR_RETURN(FootPlanter planter,
                   FootPlanter::Create(CanonicalRestTransforms(source.skeleton, source_map), target,
                                       target_map, source.motion.fps, options));
  const std::vector<Transform> source_world =
      CanonicalWorldTransforms(source.skeleton, source_map, source.motion);
  for (int f = 0; f < frames; ++f) {
    planter.Step(&source_world[static_cast<size_t>(f) * kCanonicalJointCount], f, motion);
  }
  return absl::OkStatus();
}

}  // namespace retarget
