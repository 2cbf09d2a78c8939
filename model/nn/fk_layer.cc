#include "model/nn/fk_layer.h"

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
