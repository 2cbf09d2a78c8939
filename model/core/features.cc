#include "model/core/features.h"

#include <cmath>

#include "absl/strings/str_format.h"

namespace retarget {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Wraps an angle into (-pi, pi].
double WrapAngle(double a) {
  a = std::fmod(a + kPi, 2.0 * kPi);
  if (a < 0.0) a += 2.0 * kPi;
  return a - kPi;
}

bool Finite(const glm::dvec3& v) {
  return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z);
}

}  // namespace

glm::dvec3 RotateAboutY(double angle, const glm::dvec3& v) {
  const double c = std::cos(angle);
  const double s = std::sin(angle);
  return {c * v.x + s * v.z, v.y, -s * v.x + c * v.z};
}

bool RawFacing(const Transform* canonical_world, double* angle) {
  const glm::dvec3 across =
      (canonical_world[kLeftUpLeg].translation - canonical_world[kRightUpLeg].translation) +
      (canonical_world[kLeftArm].translation - canonical_world[kRightArm].translation);
  // forward = across x up, up = +Y: (across.x, ., across.z) -> (-across.z, 0, across.x).
  const double fx = -across.z;
  const double fz = across.x;
  if (!(fx * fx + fz * fz > 1e-18)) return false;
  *angle = std::atan2(fx, fz);
  return true;
}

FeatureExtractor::FeatureExtractor(const FeatureOptions& options) : options_(options) {
  const double frames = options_.facing_time_constant_s * options_.fps;
  alpha_ = frames > 0.0 ? 1.0 - std::exp(-1.0 / frames) : 1.0;
}

void FeatureExtractor::Reset() {
  frames_ = 0;
  raw_unwrapped_ = 0.0;
  facing_ = 0.0;
  root_ = glm::dvec3(0.0);
}

absl::StatusOr<FeatureFrame> FeatureExtractor::Push(const Transform* canonical_world) {
  if (canonical_world == nullptr) {
    return absl::InvalidArgumentError("FeatureExtractor::Push: null canonical transforms");
  }
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    if (!Finite(canonical_world[c].translation)) {
      return absl::InvalidArgumentError(
          absl::StrFormat("FeatureExtractor::Push: frame %d: non-finite position of joint %s",
                          frames_, std::string(kCanonicalNames[c])));
    }
  }

  // Facing: unwrap the raw angle against the previous unwrapped one, then smooth.
  double raw = 0.0;
  const bool have_raw = RawFacing(canonical_world, &raw);
  double raw_unwrapped;
  if (frames_ == 0) {
    raw_unwrapped = have_raw ? raw : 0.0;
  } else {
    raw_unwrapped = have_raw ? raw_unwrapped_ + WrapAngle(raw - raw_unwrapped_) : raw_unwrapped_;
  }
  const double facing = frames_ == 0 ? raw_unwrapped : facing_ + alpha_ * (raw_unwrapped - facing_);

  const glm::dvec3 root = canonical_world[kHips].translation;
  const glm::dvec3 ground(root.x, 0.0, root.z);

  FeatureFrame out;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const glm::dvec3 p = RotateAboutY(-facing, canonical_world[c].translation - ground);
    out.x[3 * c + 0] = static_cast<float>(p.x);
    out.x[3 * c + 1] = static_cast<float>(p.y);
    out.x[3 * c + 2] = static_cast<float>(p.z);
  }
  glm::dvec3 velocity(0.0);
  double turn = 0.0;
  if (frames_ > 0) {
    velocity = RotateAboutY(-facing, root - root_);
    turn = facing - facing_;
  }
  out.x[kPoseFeatureSize + 0] = static_cast<float>(velocity.x);
  out.x[kPoseFeatureSize + 1] = static_cast<float>(velocity.y);
  out.x[kPoseFeatureSize + 2] = static_cast<float>(velocity.z);
  out.x[kPoseFeatureSize + 3] = static_cast<float>(turn);
  out.facing = facing;
  out.root = root;

  raw_unwrapped_ = raw_unwrapped;
  facing_ = facing;
  root_ = root;
  ++frames_;
  return out;
}

std::vector<float> SkeletonVector(const std::array<Transform, kCanonicalJointCount>& rest) {
  std::vector<float> s(kPoseFeatureSize);
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const int parent = kCanonicalParents[c];
    const glm::dvec3 offset = parent < 0 ? glm::dvec3(0.0, rest[c].translation.y, 0.0)
                                         : rest[c].translation - rest[parent].translation;
    s[3 * c + 0] = static_cast<float>(offset.x);
    s[3 * c + 1] = static_cast<float>(offset.y);
    s[3 * c + 2] = static_cast<float>(offset.z);
  }
  return s;
}

absl::StatusOr<ClipFeatures> ExtractClipFeatures(
    const std::vector<Transform>& canonical_world,
    const std::array<Transform, kCanonicalJointCount>& rest, const FeatureOptions& options) {
  if (canonical_world.size() % kCanonicalJointCount != 0) {
    return absl::InvalidArgumentError(
        absl::StrFormat("ExtractClipFeatures: %d canonical transforms is not a multiple of %d",
                        canonical_world.size(), kCanonicalJointCount));
  }
  ClipFeatures clip;
  clip.frame_count = static_cast<int>(canonical_world.size() / kCanonicalJointCount);
  clip.x.reserve(static_cast<size_t>(clip.frame_count) * kFrameFeatureSize);
  clip.facing.reserve(clip.frame_count);
  clip.root.reserve(clip.frame_count);
  FeatureExtractor extractor(options);
  for (int f = 0; f < clip.frame_count; ++f) {
    auto frame = extractor.Push(&canonical_world[static_cast<size_t>(f) * kCanonicalJointCount]);
    if (!frame.ok()) return frame.status();
    clip.x.insert(clip.x.end(), frame->x.begin(), frame->x.end());
    clip.facing.push_back(frame->facing);
    clip.root.push_back(frame->root);
  }
  clip.s = SkeletonVector(rest);
  return clip;
}

RootPose RootIntegrator::Push(const float* v) {
  pose_.facing += static_cast<double>(v[3]);
  pose_.position += RotateAboutY(pose_.facing, glm::dvec3(v[0], v[1], v[2]));
  return pose_;
}

void RootIntegrator::PoseToWorld(const RootPose& pose, const float* p,
                                 std::array<glm::dvec3, kCanonicalJointCount>* world) {
  const glm::dvec3 ground(pose.position.x, 0.0, pose.position.z);
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    (*world)[c] =
        ground + RotateAboutY(pose.facing, glm::dvec3(p[3 * c], p[3 * c + 1], p[3 * c + 2]));
  }
}

}  // namespace retarget
