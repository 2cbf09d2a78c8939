// The copy baseline's pose in the FK layer's convention (model/nn/fk_layer.h):
// the rest-aligned local rotation of each canonical joint, the root's relative
// to the body's facing frame. The "residual" network variant takes these as
// input and predicts a correction on top of them, so an untrained residual
// network retargets exactly like copy and training only has to learn what
// copy gets wrong.
//
// With D_c = W_c.rotation * inverse(W_c(rest).rotation) (copy's world delta):
//   q_root = R_y(-facing) * D_root,   q_c = inverse(D_parent(c)) * D_c,
// each as (w, x, y, z) with w >= 0 (q and -q are one rotation; one sign keeps
// the network's input continuous).
#pragma once

#include <array>
#include <vector>

#include "absl/status/statusor.h"
#include "model/core/canonical_skeleton.h"
#include "model/core/transform.h"

namespace retarget {

inline constexpr int kCopyRotationSize = 4 * kCanonicalJointCount;  // 88

// One frame: `canonical_world` points at 22 transforms (CanonicalFromWorld),
// `facing` is the frame's smoothed facing angle (FeatureFrame::facing).
std::array<float, kCopyRotationSize> CopyLocalRotations(
    const Transform* canonical_world, const std::array<Transform, kCanonicalJointCount>& rest,
    double facing);

// A whole clip, frame-major (frames * 88): canonical_world is f * 22 + c,
// `facing` one angle per frame. InvalidArgument when the sizes disagree.
absl::StatusOr<std::vector<float>> ClipCopyRotations(
    const std::vector<Transform>& canonical_world,
    const std::array<Transform, kCanonicalJointCount>& rest, const std::vector<double>& facing);

}  // namespace retarget
