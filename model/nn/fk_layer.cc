#include "model/nn/fk_layer.h"

#include <algorithm>
#include <array>
#include <vector>

#include <torch/torch.h>

#include "model/core/canonical_skeleton.h"

namespace retarget {
namespace {

constexpr int kJ = kCanonicalJointCount;

// Whether a joint has children (its world rotation is needed).
constexpr std::array<bool, kJ> HasChild() {
  std::array<bool, kJ> has{};
  for (int c = 1; c < kJ; ++c) has[kCanonicalParents[c]] = true;
  return has;
}

}  // namespace

torch::Tensor QuaternionMultiply(const torch::Tensor& a, const torch::Tensor& b) {
  TORCH_CHECK(a.size(-1) == 4 && b.size(-1) == 4, "QuaternionMultiply: expected (..., 4), got ",
              a.sizes(), " and ", b.sizes());
  const torch::Tensor aw = a.select(-1, 0), ax = a.select(-1, 1), ay = a.select(-1, 2),
                      az = a.select(-1, 3);
  const torch::Tensor bw = b.select(-1, 0), bx = b.select(-1, 1), by = b.select(-1, 2),
                      bz = b.select(-1, 3);
  return torch::stack({aw * bw - ax * bx - ay * by - az * bz,  //
                       aw * bx + ax * bw + ay * bz - az * by,  //
                       aw * by - ax * bz + ay * bw + az * bx,  //
                       aw * bz + ax * by - ay * bx + az * bw},
                      -1);
}

namespace {

// chain[j][c] = 1 when j is c or one of its canonical ancestors: a joint's
// rest height is its offsets' y summed along the chain, one matrix product.
const torch::Tensor& ChainMatrix() {
  static const torch::Tensor chain = [] {
    std::vector<float> m(kJ * kJ, 0.f);
    for (int c = 0; c < kJ; ++c) {
      for (int j = c; j >= 0; j = kCanonicalParents[j]) m[j * kJ + c] = 1.f;
    }
    return torch::tensor(m).view({kJ, kJ});
  }();
  return chain;
}

}  // namespace

RootPlacementTensors RestRootPlacement(const torch::Tensor& s) {
  TORCH_CHECK(s.dim() == 2 && s.size(1) == 3 * kJ, "RestRootPlacement: s must be (B, 66), got ",
              s.sizes());
  const torch::Tensor offset_y = s.view({s.size(0), kJ, 3}).select(2, 1);  // (B, 22)
  const torch::Tensor height = offset_y.matmul(ChainMatrix().to(s.options()));  // (B, 22)
  const torch::Tensor feet = height.index_select(
      1, torch::tensor({int64_t{kLeftFoot}, int64_t{kLeftToeBase}, int64_t{kRightFoot},
                        int64_t{kRightToeBase}},
                       torch::TensorOptions().dtype(torch::kLong).device(s.device())));
  return {height.select(1, kHips), std::get<0>(feet.min(1))};
}

torch::Tensor QuaternionToMatrix(const torch::Tensor& q) {
  TORCH_CHECK(q.dim() >= 1 && q.size(-1) == 4, "QuaternionToMatrix: expected (..., 4), got ",
              q.sizes());
  const torch::Tensor w = q.select(-1, 0), x = q.select(-1, 1), y = q.select(-1, 2),
                      z = q.select(-1, 3);
  const torch::Tensor xx = x * x, yy = y * y, zz = z * z;
  const torch::Tensor xy = x * y, xz = x * z, yz = y * z;
  const torch::Tensor wx = w * x, wy = w * y, wz = w * z;
  torch::Tensor m = torch::stack({1 - 2 * (yy + zz), 2 * (xy - wz), 2 * (xz + wy),  //
                                  2 * (xy + wz), 1 - 2 * (xx + zz), 2 * (yz - wx),  //
                                  2 * (xz - wy), 2 * (yz + wx), 1 - 2 * (xx + yy)},
                                 -1);
  std::vector<int64_t> shape = q.sizes().vec();
  shape.back() = 3;
  shape.push_back(3);
  return m.reshape(shape);
}

namespace {

// Inference (no autograd) on CPU float32: the same arithmetic as the tensor
// path below in a plain loop. The tensor path is ~90 small LibTorch ops per
// call, which cost more than the serving step's GRUs in bf16.
torch::Tensor ForwardKinematicsCpu(const torch::Tensor& q_in, const torch::Tensor& offsets_in,
                                   const torch::Tensor& height_in) {
  const torch::Tensor q = q_in.contiguous(), offsets = offsets_in.contiguous(),
                      height = height_in.contiguous();
  const int64_t batch = q.size(0), frames = q.size(1);
  torch::Tensor out = torch::empty({batch, frames, kJ, 3}, q.options());
  const float* qd = q.data_ptr<float>();
  const float* od = offsets.data_ptr<float>();
  const float* hd = height.data_ptr<float>();
  float* pd = out.data_ptr<float>();
  std::array<std::array<float, 9>, kJ> world;
  for (int64_t b = 0; b < batch; ++b) {
    const float* offset = od + b * kJ * 3;
    for (int64_t t = 0; t < frames; ++t) {
      const int64_t frame = b * frames + t;
      const float* qf = qd + frame * kJ * 4;
      float* p = pd + frame * kJ * 3;
      for (int c = 0; c < kJ; ++c) {
        const float w = qf[4 * c], x = qf[4 * c + 1], y = qf[4 * c + 2], z = qf[4 * c + 3];
        const float local[9] = {1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
                                2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
                                2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)};
        if (c == 0) {
          std::copy(local, local + 9, world[0].begin());
          p[0] = 0.f;
          p[1] = hd[frame];
          p[2] = 0.f;
          continue;
        }
        const int parent = kCanonicalParents[c];
        const float* r = world[parent].data();
        const float* s = offset + 3 * c;
        for (int i = 0; i < 3; ++i) {
          p[3 * c + i] = p[3 * parent + i] + r[3 * i] * s[0] + r[3 * i + 1] * s[1] + r[3 * i + 2] * s[2];
        }
        for (int i = 0; i < 3; ++i) {
          for (int k = 0; k < 3; ++k) {
            world[c][3 * i + k] = r[3 * i] * local[k] + r[3 * i + 1] * local[3 + k] +
                                  r[3 * i + 2] * local[6 + k];
          }
        }
      }
    }
  }
  return out;
}

}  // namespace

torch::Tensor ForwardKinematicsLayer(const torch::Tensor& q, const torch::Tensor& offsets,
                                     const torch::Tensor& height) {
  TORCH_CHECK(q.dim() == 4 && q.size(2) == kJ && q.size(3) == 4,
              "ForwardKinematicsLayer: q must be (B, T, 22, 4), got ", q.sizes());
  const int64_t batch = q.size(0), frames = q.size(1);
  TORCH_CHECK(offsets.dim() == 3 && offsets.size(0) == batch && offsets.size(1) == kJ &&
                  offsets.size(2) == 3,
              "ForwardKinematicsLayer: offsets must be (B, 22, 3) with B = ", batch, ", got ",
              offsets.sizes());
  TORCH_CHECK(height.dim() == 2 && height.size(0) == batch && height.size(1) == frames,
              "ForwardKinematicsLayer: height must be (B, T) = (", batch, ", ", frames, "), got ",
              height.sizes());
  if (!torch::GradMode::is_enabled() && q.device().is_cpu() &&
      q.scalar_type() == torch::kFloat32 && offsets.scalar_type() == torch::kFloat32 &&
      height.scalar_type() == torch::kFloat32) {
    return ForwardKinematicsCpu(q, offsets, height);
  }
  static constexpr std::array<bool, kJ> kHasChild = HasChild();

  const torch::Tensor local = QuaternionToMatrix(q);                // (B, T, J, 3, 3)
  const torch::Tensor offset = offsets.unsqueeze(1).unsqueeze(-1);  // (B, 1, J, 3, 1)
  std::array<torch::Tensor, kJ> world_rotation;
  std::vector<torch::Tensor> position(kJ);
  const torch::Tensor zero = torch::zeros_like(height);
  position[0] = torch::stack({zero, height, zero}, -1);  // (B, T, 3)
  world_rotation[0] = local.select(2, 0);
  // kCanonicalParents lists every parent before its children.
  for (int c = 1; c < kJ; ++c) {
    const int parent = kCanonicalParents[c];
    const torch::Tensor& parent_rotation = world_rotation[parent];  // (B, T, 3, 3)
    position[c] =
        position[parent] + torch::matmul(parent_rotation, offset.select(2, c)).squeeze(-1);
    if (kHasChild[c]) world_rotation[c] = torch::matmul(parent_rotation, local.select(2, c));
  }
  return torch::stack(position, 2);
}

}  // namespace retarget
