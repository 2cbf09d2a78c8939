// Per-frame network features x_t = [p_t, v_t] and the skeleton vector s
// (method.md, "Representation"), computed causally so that a live stream and a
// whole clip give the same numbers.
//
// Conventions (the Mixamo/BVH world: Y up, centimetres, rest pose faces +Z):
// - Facing angle theta (radians, about +Y): the body faces
//   (sin theta, 0, cos theta), so theta = 0 faces +Z. The raw facing of a frame
//   is forward = across x up with across = (LeftUpLeg - RightUpLeg) + (LeftArm - RightArm),
//   projected on the ground plane (XZ). It is unwrapped (no jumps of 2 pi) and smoothed by a causal
//   exponential filter: theta_t = theta_{t-1} + a (raw_t - theta_{t-1}), a = 1 - exp(-1 /
//   (time_constant_s * fps)); theta_0 = raw_0. A frame whose across vector has no horizontal length
//   keeps the previous raw facing (0 on the first frame).
// - p_t (3J values, joint-major x,y,z): R(-theta_t) (pos_c - (root.x, 0, root.z))
//   for each canonical joint c. Only the root's horizontal position is removed,
//   so the root's own entry is (0, root height, 0) and heights stay absolute
//   (as in NKN / Holden et al.).
// - v_t (4 values): backward differences, so they are causal:
//   [0..2] = R(-theta_t) (root_t - root_{t-1})  (root velocity, per frame, in
//   the facing frame of frame t), [3] = theta_t - theta_{t-1} (rad/frame).
//   Both are 0 on the first frame after construction or Reset().
// - s (3J values): rest offset of each canonical joint from its canonical
//   parent, in the rest (world) frame; for the root (0, rest root height, 0),
//   the same convention as the root's entry of p_t (its rest horizontal
//   position is dropped).
// RootIntegrator inverts v_t exactly: theta_t = theta_{t-1} + v_t[3],
// root_t = root_{t-1} + R(theta_t) v_t[0..2].
#pragma once

#include <array>
#include <vector>

#include <glm/vec3.hpp>

#include "absl/status/statusor.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/transform.h"

namespace retarget {

inline constexpr int kPoseFeatureSize = 3 * kCanonicalJointCount;                  // p_t and s
inline constexpr int kVelocityFeatureSize = 4;                                     // v_t
inline constexpr int kFrameFeatureSize = kPoseFeatureSize + kVelocityFeatureSize;  // x_t

struct FeatureOptions {
  // Frame rate of the input; with facing_time_constant_s it sets the filter.
  double fps = 60.0;
  // Time constant of the causal exponential facing filter; 0 = no smoothing.
  double facing_time_constant_s = 0.1;
};

struct FeatureFrame {
  std::array<float, kFrameFeatureSize> x{};  // [p_t (3J), v_t (4)]
  double facing = 0.0;                       // smoothed, unwrapped theta_t (rad)
  glm::dvec3 root{0.0};                      // world root position at this frame
};

// Rotation by `angle` about +Y applied to a vector.
glm::dvec3 RotateAboutY(double angle, const glm::dvec3& v);

// The raw (unsmoothed, wrapped to (-pi, pi]) facing angle of one frame of 22
// canonical world transforms, or false when the across-body vector has no
// horizontal length.
bool RawFacing(const Transform* canonical_world, double* angle);

// Streaming extractor: one frame of canonical world transforms in, x_t out.
// State: previous root position, the unwrapped raw and smoothed facing.
class FeatureExtractor {
 public:
  explicit FeatureExtractor(const FeatureOptions& options = FeatureOptions());

  // `canonical_world` points at 22 transforms (one frame of
  // CanonicalWorldTransforms). InvalidArgument on a null pointer or non-finite
  // positions (the state is left unchanged then).
  absl::StatusOr<FeatureFrame> Push(const Transform* canonical_world);
  // Forgets all history: the next Push is a first frame again.
  void Reset();

  int frames_seen() const { return frames_; }
  const FeatureOptions& options() const { return options_; }

 private:
  FeatureOptions options_;
  double alpha_ = 1.0;
  int frames_ = 0;
  double raw_unwrapped_ = 0.0;
  double facing_ = 0.0;
  glm::dvec3 root_{0.0};
};

// The features of one clip.
struct ClipFeatures {
  int frame_count = 0;
  std::vector<float> x;          // frame_count * kFrameFeatureSize, frame-major
  std::vector<float> s;          // kPoseFeatureSize
  std::vector<double> facing;    // theta_t per frame
  std::vector<glm::dvec3> root;  // world root position per frame
};

// Skeleton vector s from CanonicalRestTransforms.
std::vector<float> SkeletonVector(const std::array<Transform, kCanonicalJointCount>& rest);

// Whole clip: drives one fresh FeatureExtractor over every frame, so the result
// equals frame-by-frame Push calls bit for bit. `canonical_world` is
// frame-major (f * 22 + c); its size must be a multiple of 22.
absl::StatusOr<ClipFeatures> ExtractClipFeatures(
    const std::vector<Transform>& canonical_world,
    const std::array<Transform, kCanonicalJointCount>& rest,
    const FeatureOptions& options = FeatureOptions());

// A world root pose recovered by RootIntegrator.
struct RootPose {
  glm::dvec3 position{0.0};  // world root position
  double facing = 0.0;       // theta (rad)
};

// Integrates v_t (root velocity in the facing frame + facing angular velocity)
// back into a world root trajectory; the inverse of FeatureExtractor's v_t.
// The state is the pose *before* the next frame: start it at the first frame's
// pose (FeatureFrame::root/facing of frame 0, or any chosen placement) and push
// v_0 (0 for the extractor's first frame) to get that pose back.
class RootIntegrator {
 public:
  explicit RootIntegrator(const RootPose& start = RootPose()) : start_(start), pose_(start) {}

  // `v` points at 4 values (v_t of x_t, i.e. x + kPoseFeatureSize).
  RootPose Push(const float* v);
  // Back to the start pose (or a new one).
  void Reset() { pose_ = start_; }
  void Reset(const RootPose& start) { start_ = pose_ = start; }

  const RootPose& pose() const { return pose_; }

  // World positions of the 22 joints from p_t (3J values) at `pose`:
  // R(theta) p_c + (x, 0, z).
  static void PoseToWorld(const RootPose& pose, const float* p,
                          std::array<glm::dvec3, kCanonicalJointCount>* world);

 private:
  RootPose start_;
  RootPose pose_;
};

}  // namespace retarget
