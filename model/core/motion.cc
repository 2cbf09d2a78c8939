#include "model/core/motion.h"

#include <cmath>

#include "absl/strings/str_format.h"

namespace retarget {

Transform Motion::Local(const Skeleton& skeleton, int frame, int joint) const {
  Transform local;
  local.translation = translation(frame, joint);
  local.rotation = rotation(frame, joint);
  local.scale = scales.empty() ? skeleton.joints[joint].rest.scale
                               : scales[static_cast<size_t>(frame) * joint_count + joint];
  return local;
}

absl::Status Motion::Validate(const Skeleton& skeleton) const {
  if (joint_count != skeleton.size()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "motion has %d joints per frame but the skeleton has %d", joint_count, skeleton.size()));
  }
  if (!(fps > 0.0) || !std::isfinite(fps)) {
    return absl::InvalidArgumentError(absl::StrFormat("motion fps %g is not positive", fps));
  }
  if (translations.size() != rotations.size() ||
      (!scales.empty() && scales.size() != rotations.size()) ||
      (joint_count > 0 && rotations.size() % joint_count != 0)) {
    return absl::InvalidArgumentError("motion arrays disagree in size");
  }
  for (size_t i = 0; i < rotations.size(); ++i) {
    const glm::dquat& q = rotations[i];
    const glm::dvec3& t = translations[i];
    if (!std::isfinite(q.w) || !std::isfinite(q.x) || !std::isfinite(q.y) || !std::isfinite(q.z) ||
        !std::isfinite(t.x) || !std::isfinite(t.y) || !std::isfinite(t.z)) {
      return absl::InvalidArgumentError(absl::StrFormat(
          "motion frame %d joint '%s' has a non-finite value", static_cast<int>(i) / joint_count,
          skeleton.joints[i % joint_count].name));
    }
  }
  return absl::OkStatus();
}

Motion RestMotion(const Skeleton& skeleton, int frame_count, double fps) {
  Motion motion;
  motion.fps = fps;
  motion.joint_count = skeleton.size();
  motion.translations.reserve(static_cast<size_t>(frame_count) * skeleton.size());
  motion.rotations.reserve(static_cast<size_t>(frame_count) * skeleton.size());
  for (int f = 0; f < frame_count; ++f) {
    for (const Joint& joint : skeleton.joints) {
      motion.translations.push_back(joint.rest.translation);
      motion.rotations.push_back(joint.rest.rotation);
    }
  }
  return motion;
}

void TruncateFrames(Motion* motion, int frame_count) {
  if (frame_count < 0 || frame_count >= motion->frame_count()) return;
  const size_t values = static_cast<size_t>(frame_count) * motion->joint_count;
  motion->translations.resize(values);
  motion->rotations.resize(values);
  if (!motion->scales.empty()) motion->scales.resize(values);
}

void RepeatFrame(Motion* motion, int frame, int count) {
  const size_t joints = static_cast<size_t>(motion->joint_count);
  const size_t first = static_cast<size_t>(frame) * joints;
  auto repeat = [&](auto& values) {
    if (values.empty()) return;
    values.reserve(values.size() + joints * count);
    for (int i = 0; i < count; ++i) {
      for (size_t j = 0; j < joints; ++j) values.push_back(values[first + j]);
    }
  };
  repeat(motion->translations);
  repeat(motion->rotations);
  repeat(motion->scales);
}

}  // namespace retarget
