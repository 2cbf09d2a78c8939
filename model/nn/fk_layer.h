// Differentiable, batched forward kinematics over the 22 canonical joints
// (method.md, "FK layer"): local joint rotations + skeleton offsets -> p_t.
//
// Convention (rest-aligned local frames):
// - q[..., c, :] is the local rotation of canonical joint c as a unit
//   quaternion (w, x, y, z) relative to its rest orientation, so the rest pose
//   is all identities. The root's rotation is relative to the body's facing
//   frame (the frame p_t is expressed in).
// - offsets[b, c, :] is s_c, the rest world offset of joint c from its
//   canonical parent (the skeleton vector s of model/core/features.h, raw
//   units, reshaped to (22, 3)); the root's entry is ignored.
// - World rotation R_c = R_parent(c) * rot(q_c), R_root = rot(q_root);
//   position_c = position_parent(c) + R_parent(c) s_c; position_root =
//   (0, height, 0).
// The result matches p_t of FeatureExtractor: positions relative to the root
// with only its horizontal position removed, in the facing frame.
// Any floating dtype and device; quaternions are used as given (not
// renormalised).
#pragma once

#include <torch/types.h>

namespace retarget {

// (..., 4) quaternions (w, x, y, z) -> (..., 3, 3) rotation matrices.
torch::Tensor QuaternionToMatrix(const torch::Tensor& q);

// Hamilton product a * b of (..., 4) quaternions (w, x, y, z), broadcasting.
torch::Tensor QuaternionMultiply(const torch::Tensor& a, const torch::Tensor& b);

// Copy's root placement (model/core/copy_retarget.h, RootScale) from skeleton
// vectors s (B, 66): rest heights are summed along the canonical chain from
// the root's (0, height, 0); ground = the lowest rest height of the feet and
// toes. Each field (B).
struct RootPlacementTensors {
  torch::Tensor hips_height;  // rest root height
  torch::Tensor ground;       // lowest rest foot/toe height
};
RootPlacementTensors RestRootPlacement(const torch::Tensor& s);

// q (B, T, 22, 4), offsets (B, 22, 3), height (B, T) -> positions (B, T, 22, 3).
// Shape mismatches throw c10::Error. On the CPU in float32 or float64 it runs
// as plain loops, the same arithmetic, with a hand-written backward (one
// autograd node instead of ~90 ops per call: the serving step and training on
// the CPU); elsewhere as ForwardKinematicsTensorOps.
torch::Tensor ForwardKinematicsLayer(const torch::Tensor& q, const torch::Tensor& offsets,
                                     const torch::Tensor& height);

// The same from LibTorch ops (any device and dtype, autograd by LibTorch): the
// GPU path, and the reference the loops are tested against. No shape checks.
torch::Tensor ForwardKinematicsTensorOps(const torch::Tensor& q, const torch::Tensor& offsets,
                                         const torch::Tensor& height);

}  // namespace retarget
