#include "model/core/foot_contacts.h"

#include <algorithm>

#include <glm/geometric.hpp>

namespace retarget {

FootContactDetector::FootContactDetector(
    const std::array<Transform, kCanonicalJointCount>& source_rest, double fps,
    const FootContactOptions& options)
    : options_(options), fps_(fps) {
  double ground = source_rest[kSkateJoints[0]].translation.y;
  for (int c : kSkateJoints) ground = std::min(ground, source_rest[c].translation.y);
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
  const double scale = leg_length_;
  for (int i = 0; i < kFootJointCount; ++i) {
    if (!previous_.has_value()) {
      contact_[i] = false;  // no speed on a first frame
      continue;
    }
    const double height = feet[i].y - *floor_ - standing_height_[i];
    const double speed = glm::length(feet[i] - (*previous_)[i]) * fps_;
    if (contact_[i]) {
      contact_[i] = height <= options_.exit_height * scale && speed <= options_.exit_speed * scale;
    } else {
      contact_[i] = height < options_.enter_height * scale && speed < options_.enter_speed * scale;
    }
  }
  previous_ = feet;
}

}  // namespace retarget
