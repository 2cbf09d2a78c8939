// Training losses of the retargeting network (method.md, "Losses"):
//   Loss = L_C + L_A + lambda L_T + omega L_S,   lambda = 10, omega = 0.01,
// with the paper's joint-weight mask M (model/nn/joint_weights.h) on p in L_C and
// in the A = B branch of L_A. The discriminator and the adversarial terms live in
// model/nn/discriminator.h.
//
// Tensor conventions (as the network produces them):
//   p (B, T, 22, 3)  joint positions, raw units, facing frame
//   v (B, T, 4)      root velocity (x, y, z per frame, facing frame), yaw rate (rad/frame)
//   q (B, T, 22, 4)  unit quaternions (w, x, y, z), canonical local rotations
//
// Reductions (Reduction below): the squared-error terms either sum over one
// frame's features and average over frames and samples (kFrameSum, NKN's code:
// tf.reduce_sum over the features divided by the frame count) or average over
// every element (kElementMean). Either way a term's size does not depend on B
// or T; kFrameSum weights positions (66 values a frame) against v (4) and
// against the mean-reduced terms (twist, adversarial) as NKN does. Shape
// mismatches throw c10::Error.
#pragma once

#include <string>
#include <utility>
#include <vector>

#include <torch/torch.h>

#include "absl/status/status.h"

namespace retarget {

// Optional per-component scales (normally the normalisation std's that travel with
// the checkpoint) so that errors are measured in normalised units: the difference
// of each component is divided by its scale before squaring. Normalisation means
// cancel in a difference, so this equals the error of normalised values. An
// undefined tensor means raw units.
enum class Reduction {
  kFrameSum,    // sum over a frame's features, mean over frames and samples (NKN)
  kElementMean  // mean over every element
};

struct ErrorScale {
  torch::Tensor positions;  // 66 values (joint-major, x y z) or any shape broadcastable to (22, 3)
  torch::Tensor velocity;   // 4 values
};

// Mean over (B, T, 22, 3) of (M∘p - M∘p_ref)^2 / scale^2, exactly the paper's
// ||M∘p - M∘p_ref||^2 (so a joint's squared error is weighted by M_j^2). The
// mask M (22) multiplies all 3 coordinates of its joint in every frame; a mask
// broadcastable to p (e.g. (22, 3) or (B, T, 22, 1)) is also accepted, and an
// undefined mask means no weighting.
// With Reduction::kFrameSum: the sum over (22, 3), mean over (B, T).
torch::Tensor MaskedPositionError(const torch::Tensor& p, const torch::Tensor& p_ref,
                                  const torch::Tensor& mask,
                                  const torch::Tensor& scale = torch::Tensor(),
                                  Reduction reduction = Reduction::kElementMean);

// Mean over (B, T, 4) of (v - v_ref)^2 / scale^2.
torch::Tensor VelocityError(const torch::Tensor& v, const torch::Tensor& v_ref,
                            const torch::Tensor& scale = torch::Tensor(),
                            Reduction reduction = Reduction::kElementMean);

// L_C, cycle consistency of A -> B -> A against the input A:
//   MaskedPositionError(p_cycle, p_input, mask) + VelocityError(v_cycle, v_input).
torch::Tensor CycleLoss(const torch::Tensor& p_cycle, const torch::Tensor& v_cycle,
                        const torch::Tensor& p_input, const torch::Tensor& v_input,
                        const torch::Tensor& mask, const ErrorScale& scale = {},
                        Reduction reduction = Reduction::kElementMean);

// The A = B branch of L_A (target skeleton = source, probability 0.2 in
// training): the same masked squared error, of the retargeted output against the
// input itself. It replaces the adversarial term and, per the paper's formula, is
// weighted 1 (LossWeights::identity), not by the adversarial weight.
torch::Tensor SelfReconstructionLoss(const torch::Tensor& p_out, const torch::Tensor& v_out,
                                     const torch::Tensor& p_in, const torch::Tensor& v_in,
                                     const torch::Tensor& mask, const ErrorScale& scale = {},
                        Reduction reduction = Reduction::kElementMean);

// The twist of each joint's local rotation, radians in (-pi, pi], shape q's
// without the last dimension: the Y angle of the yzx Euler decomposition
// R = Ry(twist) Rz(b) Rx(c) (column vectors; the same as
// QuatToEuler(q, {1, 2, 0})[0] of model/core/euler.h), as NKN measures it:
//   twist = atan2(2 (w y - x z), w^2 + x^2 - y^2 - z^2).
// The formula is invariant to the quaternion's sign and length. At gimbal lock
// (Z angle +-90 deg, both arguments 0) the twist is taken as 0 with a finite
// gradient.
// The root path (B, T, 3) a velocity sequence v (B, T, 4) integrates to from the
// origin, facing 0: RootIntegrator's rule, theta_t = theta_{t-1} + v_t[3],
// root_t = root_{t-1} + R_y(theta_t) v_t[0..2], batched and differentiable.
torch::Tensor IntegrateRootPath(const torch::Tensor& v);

// Mean over (B, T, 3) of ((path(v) - path(v_ref)) / scale)^2: how far the
// integrated root drifts from the reference's over the window. `scale` > 0 is one
// length (e.g. the root height's std).
torch::Tensor TrajectoryLoss(const torch::Tensor& v, const torch::Tensor& v_ref, double scale,
                             Reduction reduction = Reduction::kElementMean);

torch::Tensor TwistAngles(const torch::Tensor& q);

// L_T: mean over batch, time and the 21 joints below the root (NKN's code leaves
// the root out: its rotation is the body's heading, which may take any angle) of
// max(0, |twist| - limit)^2, in radians; limit = 100 deg by default. Always a
// mean over elements, as in NKN.
torch::Tensor TwistLoss(const torch::Tensor& q, double limit_degrees = 100.0);

// L_S: mean over (B, T - 1, 4) of (v_hat[t] - v_hat[t - 1])^2, the squared
// difference of consecutive frames' root outputs (kFrameSum: summed over the 4);
// 0 when T < 2.
torch::Tensor SmoothingLoss(const torch::Tensor& v_hat,
                            Reduction reduction = Reduction::kElementMean);

struct LossWeights {
  double lambda = 10.0;        // twist (L_T)
  double omega = 0.01;         // smoothing (L_S)
  double adversarial = 0.001;  // generator's adversarial term (NKN's code: 0.001)
  double identity = 1.0;       // A = B self-reconstruction, which replaces L_A there
  double cycle = 1.0;          // L_C (the paper: 1)
  double paired = 0.0;         // supervised A -> B against B's own clip (not in the paper)
  double trajectory = 0.0;     // integrated root path against the paired clip's (not in the paper)

  // InvalidArgument (naming the field) for a negative or non-finite weight.
  absl::Status Validate() const;
};

// The unweighted terms of one step and their weighted total. An undefined term
// counts 0 (e.g. `adversarial` on an A = B step, `identity` otherwise).
struct LossTerms {
  torch::Tensor cycle;        // L_C
  torch::Tensor adversarial;  // generator loss of L_A (A != B)
  torch::Tensor identity;     // A = B branch of L_A
  torch::Tensor twist;        // L_T
  torch::Tensor smoothing;    // L_S
  torch::Tensor paired;       // A -> B against B's own clip of the motion, where paired
  torch::Tensor trajectory;   // A -> B's integrated root path against the paired clip's
  torch::Tensor total;        // filled by CombineLosses

  // (name, value) of every term, unweighted, and the total, for the progress bar
  // and the JSONL log; an undefined term reads 0.
  std::vector<std::pair<std::string, double>> Scalars() const;
};

// total = cycle * w.cycle + identity * w.identity + adversarial * w.adversarial
//       + twist * w.lambda + smoothing * w.omega + paired * w.paired
//       + trajectory * w.trajectory.
// Returns `terms` with `total` set; at least one term must be defined.
LossTerms CombineLosses(LossTerms terms, const LossWeights& weights);

}  // namespace retarget
