#include "model/core/foot_contacts.h"

#include <algorithm>

#include <glm/geometric.hpp>

#include "model/core/copy_retarget.h"

namespace retarget {

FootContactDetector::FootContactDetector(
    const std::array<Transform, kCanonicalJointCount>& source_rest, double fps,
    const FootContactOptions& options)
    : options_(options), fps_(fps) {
  const double ground = RestGround(source_rest);
  leg_length_ = source_rest[kHips].translation.y - ground;
  for (int i = 0; i < kFootJointCount; ++i) {
    standing_height_[i] = source_rest[kSkateJoints[i]].translation.y - ground;
  }
}

void FootContactDetector::Reset() {
  floor_.reset();
  previous_.reset();
  contact_.fill(false);
}

void FootContactDetector::Push(const Transform* source_canonical) {
  std::array<glm::dvec3, kFootJointCount> feet;
  for (int i = 0; i < kFootJointCount; ++i) {
    feet[i] = source_canonical[kSkateJoints[i]].translation;
    floor_ = std::min(floor_.value_or(feet[i].y), feet[i].y);
  }
  for (int i = 0; i < kFootJointCount; ++i) {
    if (!previous_.has_value()) {
      contact_[i] = false;  // no speed on a first frame
      continue;
    }
    const double height = feet[i].y - *floor_ - standing_height_[i];
    const double speed = glm::length(feet[i] - (*previous_)[i]) * fps_;
    if (contact_[i]) {
      contact_[i] = height <= options_.exit_height * leg_length_ &&
                    speed <= options_.exit_speed * leg_length_;
    } else {
      contact_[i] = height < options_.enter_height * leg_length_ &&
                    speed < options_.enter_speed * leg_length_;
    }
  }
  previous_ = feet;
}

std::vector<bool> DetectFootContacts(const std::vector<Transform>& world,
                                     const std::array<Transform, kCanonicalJointCount>& rest,
                                     double fps, const FootContactOptions& options) {
  FootContactDetector detector(rest, fps, options);
  std::vector<bool> contacts;
  contacts.reserve(world.size() / kCanonicalJointCount * kFootJointCount);
  for (size_t f = 0; f + kCanonicalJointCount <= world.size(); f += kCanonicalJointCount) {
    detector.Push(&world[f]);
    for (int i = 0; i < kFootJointCount; ++i) contacts.push_back(detector.contact(i));
  }
  return contacts;
}

double ClipFloor(const std::vector<Transform>& world, const glm::dvec3& up) {
  std::vector<double> lows;
  lows.reserve(world.size() / kCanonicalJointCount);
  for (size_t f = 0; f + kCanonicalJointCount <= world.size(); f += kCanonicalJointCount) {
    lows.push_back(LowestFoot(&world[f], up));
  }
  if (lows.empty()) return 0.0;
  std::nth_element(lows.begin(), lows.begin() + lows.size() / 20, lows.end());
  return lows[lows.size() / 20];
}

std::optional<double> PlantedFootSpeed(const Transform* previous, const Transform* current,
                                       int foot, const glm::dvec3& up, double floor, double leg,
                                       double fps) {
  const double low = std::min(glm::dot(current[foot].translation, up),
                              glm::dot(current[foot + 1].translation, up));
  const glm::dvec3 moved = current[foot].translation - previous[foot].translation;
  const double speed = glm::length(moved - glm::dot(moved, up) * up) * fps / leg;
  if (low - floor > kOnFloorLegs * leg || speed > kPlantedLegsPerSecond) return std::nullopt;
  return speed;
}

}  // namespace retarget
