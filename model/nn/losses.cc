#include "model/nn/losses.h"

#include <cmath>

#include "absl/strings/str_cat.h"
#include "model/core/canonical_skeleton.h"

namespace retarget {
namespace {

constexpr double kPi = 3.14159265358979323846;

void CheckSameShape(const torch::Tensor& a, const torch::Tensor& b, const char* what) {
  TORCH_CHECK(a.defined() && b.defined(), what, ": undefined tensor");
  TORCH_CHECK(a.sizes() == b.sizes(), what, ": shapes differ, ", a.sizes(), " vs ", b.sizes());
}

void CheckPositions(const torch::Tensor& p, const char* what) {
  TORCH_CHECK(p.dim() >= 2 && p.size(-1) == 3 && p.size(-2) == kCanonicalJointCount, what,
              ": positions must be (..., 22, 3), got ", p.sizes());
}

void CheckVelocity(const torch::Tensor& v, const char* what) {
  TORCH_CHECK(v.dim() >= 1 && v.size(-1) == 4, what, ": root velocity must be (..., 4), got ",
              v.sizes());
}

// The squared differences `sq` reduced: the mean over every element, or the
// sum over the trailing `frame_dims` dimensions (one frame's features) averaged
// over the rest.
torch::Tensor Reduce(const torch::Tensor& sq, int frame_dims, Reduction reduction) {
  if (reduction == Reduction::kElementMean) return sq.mean();
  int64_t per_frame = 1;
  for (int d = 1; d <= frame_dims; ++d) per_frame *= sq.size(-d);
  return sq.mean() * static_cast<double>(per_frame);
}

}  // namespace

torch::Tensor MaskedPositionError(const torch::Tensor& p, const torch::Tensor& p_ref,
                                  const torch::Tensor& mask, const torch::Tensor& scale,
                                  Reduction reduction) {
  CheckSameShape(p, p_ref, "MaskedPositionError");
  CheckPositions(p, "MaskedPositionError");
  torch::Tensor diff = p - p_ref;
  if (scale.defined()) {
    torch::Tensor s = scale.to(diff.options());
    if (s.numel() == 3 * kCanonicalJointCount) s = s.reshape({kCanonicalJointCount, 3});
    diff = diff / s;
  }
  if (mask.defined()) {
    torch::Tensor m = mask.to(diff.options());
    if (m.dim() == 1) {
      TORCH_CHECK(m.size(0) == kCanonicalJointCount,
                  "MaskedPositionError: a 1-D mask must have 22 values, got ", m.size(0));
      m = m.reshape({kCanonicalJointCount, 1});
    }
    diff = diff * m;  // M∘p - M∘p_ref = M∘(p - p_ref)
  }
  return Reduce(diff.square(), 2, reduction);
}

torch::Tensor VelocityError(const torch::Tensor& v, const torch::Tensor& v_ref,
                            const torch::Tensor& scale, Reduction reduction) {
  CheckSameShape(v, v_ref, "VelocityError");
  CheckVelocity(v, "VelocityError");
  torch::Tensor diff = v - v_ref;
  if (scale.defined()) diff = diff / scale.to(diff.options()).reshape({4});
  return Reduce(diff.square(), 1, reduction);
}

torch::Tensor CycleLoss(const torch::Tensor& p_cycle, const torch::Tensor& v_cycle,
                        const torch::Tensor& p_input, const torch::Tensor& v_input,
                        const torch::Tensor& mask, const ErrorScale& scale,
                        Reduction reduction) {
  return MaskedPositionError(p_cycle, p_input, mask, scale.positions, reduction) +
         VelocityError(v_cycle, v_input, scale.velocity, reduction);
}

torch::Tensor SelfReconstructionLoss(const torch::Tensor& p_out, const torch::Tensor& v_out,
                                     const torch::Tensor& p_in, const torch::Tensor& v_in,
                                     const torch::Tensor& mask, const ErrorScale& scale,
                                     Reduction reduction) {
  return MaskedPositionError(p_out, p_in, mask, scale.positions, reduction) +
         VelocityError(v_out, v_in, scale.velocity, reduction);
}

torch::Tensor IntegrateRootPath(const torch::Tensor& v) {
  TORCH_CHECK(v.defined() && v.dim() == 3 && v.size(2) == 4,
              "IntegrateRootPath: root outputs must be (B, T, 4), got ", v.sizes());
  const torch::Tensor theta = v.select(2, 3).cumsum(1);
  const torch::Tensor c = theta.cos(), s = theta.sin();
  const torch::Tensor vx = v.select(2, 0), vy = v.select(2, 1), vz = v.select(2, 2);
  return torch::stack({c * vx + s * vz, vy, -s * vx + c * vz}, 2).cumsum(1);
}

torch::Tensor TrajectoryLoss(const torch::Tensor& v, const torch::Tensor& v_ref, double scale,
                             Reduction reduction) {
  CheckSameShape(v, v_ref, "TrajectoryLoss");
  TORCH_CHECK(scale > 0.0, "TrajectoryLoss: scale must be > 0, got ", scale);
  return Reduce(((IntegrateRootPath(v) - IntegrateRootPath(v_ref)) / scale).square(), 1,
                reduction);
}

torch::Tensor TwistAngles(const torch::Tensor& q) {
  TORCH_CHECK(q.defined() && q.dim() >= 1 && q.size(-1) == 4,
              "TwistAngles: quaternions must be (..., 4), got ", q.sizes());
  const torch::Tensor w = q.select(-1, 0);
  const torch::Tensor x = q.select(-1, 1);
  const torch::Tensor y = q.select(-1, 2);
  const torch::Tensor z = q.select(-1, 3);
  // R = Ry(a) Rz(b) Rx(c): R00 = cos a cos b, R20 = -sin a cos b (times |q|^2).
  const torch::Tensor sin_part = 2 * (w * y - x * z);
  const torch::Tensor cos_part = w.square() + x.square() - y.square() - z.square();
  // Both vanish only at gimbal lock; atan2's gradient there is 0/0, so substitute (0, 1).
  const torch::Tensor degenerate = (sin_part.square() + cos_part.square()) < 1e-12;
  const torch::Tensor safe_sin = torch::where(degenerate, torch::zeros_like(sin_part), sin_part);
  const torch::Tensor safe_cos = torch::where(degenerate, torch::ones_like(cos_part), cos_part);
  return torch::atan2(safe_sin, safe_cos);
}

torch::Tensor TwistLoss(const torch::Tensor& q, double limit_degrees) {
  TORCH_CHECK(q.defined() && q.dim() >= 2 && q.size(-2) == kCanonicalJointCount,
              "TwistLoss: quaternions must be (..., 22, 4), got ", q.sizes());
  const double limit = limit_degrees * kPi / 180.0;
  const torch::Tensor below_root = q.narrow(-2, 1, kCanonicalJointCount - 1);
  return torch::relu(TwistAngles(below_root).abs() - limit).square().mean();
}

torch::Tensor SmoothingLoss(const torch::Tensor& v_hat, Reduction reduction) {
  TORCH_CHECK(v_hat.defined() && v_hat.dim() == 3 && v_hat.size(2) == 4,
              "SmoothingLoss: root outputs must be (B, T, 4), got ", v_hat.sizes());
  if (v_hat.size(1) < 2) return (v_hat * 0).sum();  // keeps the graph and the device
  const int64_t t = v_hat.size(1);
  return Reduce((v_hat.slice(1, 1, t) - v_hat.slice(1, 0, t - 1)).square(), 1, reduction);
}

absl::Status LossWeights::Validate() const {
  const std::pair<const char*, double> fields[] = {
      {"lambda", lambda},     {"omega", omega}, {"adversarial", adversarial},
      {"identity", identity}, {"cycle", cycle}, {"paired", paired},
      {"trajectory", trajectory}};
  for (const auto& [name, value] : fields) {
    if (!std::isfinite(value) || value < 0) {
      return absl::InvalidArgumentError(
          absl::StrCat("LossWeights: ", name, " must be finite and >= 0, got ", value));
    }
  }
  return absl::OkStatus();
}

std::vector<std::pair<std::string, double>> LossTerms::Scalars() const {
  auto value = [](const torch::Tensor& t) { return t.defined() ? t.item<double>() : 0.0; };
  return {{"cycle", value(cycle)},         {"adversarial", value(adversarial)},
          {"identity", value(identity)},   {"twist", value(twist)},
          {"smoothing", value(smoothing)}, {"paired", value(paired)},
          {"trajectory", value(trajectory)}, {"total", value(total)}};
}

LossTerms CombineLosses(LossTerms terms, const LossWeights& weights) {
  torch::Tensor total;
  auto add = [&total](const torch::Tensor& term, double weight) {
    if (!term.defined()) return;
    torch::Tensor weighted = weight == 1.0 ? term : term * weight;
    total = total.defined() ? total + weighted : weighted;
  };
  add(terms.cycle, weights.cycle);
  add(terms.paired, weights.paired);
  add(terms.trajectory, weights.trajectory);
  add(terms.identity, weights.identity);
  add(terms.adversarial, weights.adversarial);
  add(terms.twist, weights.lambda);
  add(terms.smoothing, weights.omega);
  TORCH_CHECK(total.defined(), "CombineLosses: every term is undefined");
  terms.total = total;
  return terms;
}

}  // namespace retarget
