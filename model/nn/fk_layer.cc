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

// The Hamilton product's table T (16, 4): (a * b)_i = sum over j, k of
// a_j b_k T[4 j + k][i], every entry 0 or +-1. One product of the outer
// product a b^T with it replaces 8 selects, 28 elementwise ops and a stack
// (a tenth of the shipped model's step in perf); the same four terms per
// component, summed in the matrix product's order.
const torch::Tensor& HamiltonTable() {
  static const torch::Tensor table = [] {
    // The component of (w, x, y, z) that a_j b_k goes into, and its sign.
    constexpr int kComponent[4][4] = {{0, 1, 2, 3}, {1, 0, 3, 2}, {2, 3, 0, 1}, {3, 2, 1, 0}};
    constexpr float kSign[4][4] = {{1, 1, 1, 1}, {1, -1, 1, -1}, {1, -1, -1, 1}, {1, 1, -1, -1}};
    std::vector<float> m(16 * 4, 0.f);
    for (int j = 0; j < 4; ++j) {
      for (int k = 0; k < 4; ++k) m[(4 * j + k) * 4 + kComponent[j][k]] = kSign[j][k];
    }
    return torch::tensor(m).view({16, 4});
  }();
  return table;
}

}  // namespace

torch::Tensor QuaternionMultiply(const torch::Tensor& a, const torch::Tensor& b) {
  TORCH_CHECK(a.size(-1) == 4 && b.size(-1) == 4, "QuaternionMultiply: expected (..., 4), got ",
              a.sizes(), " and ", b.sizes());
  const torch::Tensor outer = (a.unsqueeze(-1) * b.unsqueeze(-2)).flatten(-2);  // (..., 16)
  return torch::matmul(outer, HamiltonTable().to(outer.options()));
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

// Plain loops over (batch, frame) on the CPU, the tensor path's arithmetic: the
// tensor path is ~90 small LibTorch ops per call (and as many autograd nodes
// in training), which cost more than the serving step's GRUs in bf16 and
// dominated a training step; these are one op, and one autograd node.
template <typename T>
void LocalMatrix(const T* q, T* m) {
  const T w = q[0], x = q[1], y = q[2], z = q[3];
  m[0] = 1 - 2 * (y * y + z * z), m[1] = 2 * (x * y - w * z), m[2] = 2 * (x * z + w * y);
  m[3] = 2 * (x * y + w * z), m[4] = 1 - 2 * (x * x + z * z), m[5] = 2 * (y * z - w * x);
  m[6] = 2 * (x * z - w * y), m[7] = 2 * (y * z + w * x), m[8] = 1 - 2 * (x * x + y * y);
}

// One frame: local matrices, world rotations and positions of every joint.
template <typename T>
void FrameForward(const T* q, const T* offset, T height, std::array<std::array<T, 9>, kJ>* local,
                  std::array<std::array<T, 9>, kJ>* world, T* p) {
  for (int c = 0; c < kJ; ++c) {
    LocalMatrix(q + 4 * c, (*local)[c].data());
    if (c == 0) {
      (*world)[0] = (*local)[0];
      p[0] = 0, p[1] = height, p[2] = 0;
      continue;
    }
    const int parent = kCanonicalParents[c];
    const T* r = (*world)[parent].data();
    const T* s = offset + 3 * c;
    const T* l = (*local)[c].data();
    for (int i = 0; i < 3; ++i) {
      p[3 * c + i] = p[3 * parent + i] + r[3 * i] * s[0] + r[3 * i + 1] * s[1] + r[3 * i + 2] * s[2];
      for (int k = 0; k < 3; ++k) {
        (*world)[c][3 * i + k] = r[3 * i] * l[k] + r[3 * i + 1] * l[3 + k] + r[3 * i + 2] * l[6 + k];
      }
    }
  }
}

template <typename T>
void ForwardLoop(const T* qd, const T* od, const T* hd, int64_t batch, int64_t frames, T* pd) {
  std::array<std::array<T, 9>, kJ> local, world;
  for (int64_t b = 0; b < batch; ++b) {
    for (int64_t t = 0; t < frames; ++t) {
      const int64_t frame = b * frames + t;
      FrameForward(qd + frame * kJ * 4, od + b * kJ * 3, hd[frame], &local, &world,
                   pd + frame * kJ * 3);
    }
  }
}

// Reverse mode of FrameForward. Children have higher indices than their
// parents, so walking the joints downwards finishes each joint's gradients
// (position gp, world rotation gw) before they are passed to its parent:
//   p_c = p_par + W_par s_c:  gp_par += gp_c, gW_par += gp_c s_c^T, gs_c += W_par^T gp_c
//   W_c = W_par L_c:          gW_par += gW_c L_c^T, gL_c = W_par^T gW_c (gL_0 = gW_0)
//   L_c = R(q_c):             gq_c = (dR/dq)^T gL_c.
template <typename T>
void BackwardLoop(const T* qd, const T* od, const T* hd, const T* gpd, int64_t batch,
                  int64_t frames, T* gqd, T* god, T* ghd) {
  std::array<std::array<T, 9>, kJ> local, world, gw;
  std::array<T, 3 * kJ> p, gp;
  for (int64_t b = 0; b < batch; ++b) {
    const T* offset = od + b * kJ * 3;
    T* goffset = god + b * kJ * 3;
    for (int64_t t = 0; t < frames; ++t) {
      const int64_t frame = b * frames + t;
      const T* q = qd + frame * kJ * 4;
      FrameForward(q, offset, hd[frame], &local, &world, p.data());
      std::copy(gpd + frame * kJ * 3, gpd + (frame + 1) * kJ * 3, gp.begin());
      for (auto& g : gw) g.fill(0);
      T* gq = gqd + frame * kJ * 4;
      for (int c = kJ - 1; c >= 0; --c) {
        T gl[9];
        if (c == 0) {
          std::copy(gw[0].begin(), gw[0].end(), gl);
          ghd[frame] = gp[1];
        } else {
          const int parent = kCanonicalParents[c];
          const T* r = world[parent].data();
          const T* s = offset + 3 * c;
          const T* l = local[c].data();
          const T* g = gw[c].data();
          for (int i = 0; i < 3; ++i) {
            gp[3 * parent + i] += gp[3 * c + i];
            for (int k = 0; k < 3; ++k) {
              gw[parent][3 * i + k] += gp[3 * c + i] * s[k];
              // gW_par += gW_c L_c^T
              gw[parent][3 * i + k] += g[3 * i] * l[3 * k] + g[3 * i + 1] * l[3 * k + 1] +
                                       g[3 * i + 2] * l[3 * k + 2];
            }
          }
          for (int k = 0; k < 3; ++k) {
            goffset[3 * c + k] +=
                r[k] * gp[3 * c] + r[3 + k] * gp[3 * c + 1] + r[6 + k] * gp[3 * c + 2];
          }
          // gL_c = W_par^T gW_c
          for (int i = 0; i < 3; ++i) {
            for (int k = 0; k < 3; ++k) {
              gl[3 * i + k] = r[i] * g[k] + r[3 + i] * g[3 + k] + r[6 + i] * g[6 + k];
            }
          }
        }
        const T w = q[4 * c], x = q[4 * c + 1], y = q[4 * c + 2], z = q[4 * c + 3];
        // d(LocalMatrix)/d(w, x, y, z), entry by entry.
        gq[4 * c] = 2 * (-z * gl[1] + y * gl[2] + z * gl[3] - x * gl[5] - y * gl[6] + x * gl[7]);
        gq[4 * c + 1] = 2 * (y * gl[1] + z * gl[2] + y * gl[3] - 2 * x * gl[4] - w * gl[5] +
                             z * gl[6] + w * gl[7] - 2 * x * gl[8]);
        gq[4 * c + 2] = 2 * (-2 * y * gl[0] + x * gl[1] + w * gl[2] + x * gl[3] + z * gl[5] -
                             w * gl[6] + z * gl[7] - 2 * y * gl[8]);
        gq[4 * c + 3] = 2 * (-2 * z * gl[0] - w * gl[1] + x * gl[2] + w * gl[3] - 2 * z * gl[4] +
                             y * gl[5] + x * gl[6] + y * gl[7]);
      }
    }
  }
}

template <typename F>
void DispatchFloating(torch::ScalarType type, F&& f) {
  if (type == torch::kFloat64) {
    f(double{});
  } else {
    f(float{});
  }
}

torch::Tensor RunForwardLoop(const torch::Tensor& q, const torch::Tensor& offsets,
                             const torch::Tensor& height) {
  const int64_t batch = q.size(0), frames = q.size(1);
  torch::Tensor out = torch::empty({batch, frames, kJ, 3}, q.options());
  DispatchFloating(q.scalar_type(), [&](auto zero) {
    using T = decltype(zero);
    ForwardLoop(q.data_ptr<T>(), offsets.data_ptr<T>(), height.data_ptr<T>(), batch, frames,
                out.data_ptr<T>());
  });
  return out;
}

// The loops as one autograd node.
class ForwardKinematicsFunction : public torch::autograd::Function<ForwardKinematicsFunction> {
 public:
  static torch::Tensor forward(torch::autograd::AutogradContext* ctx, const torch::Tensor& q,
                               const torch::Tensor& offsets, const torch::Tensor& height) {
    ctx->save_for_backward({q, offsets, height});
    return RunForwardLoop(q, offsets, height);
  }
  static torch::autograd::tensor_list backward(torch::autograd::AutogradContext* ctx,
                                               torch::autograd::tensor_list grad_outputs) {
    const auto saved = ctx->get_saved_variables();
    const torch::Tensor& q = saved[0];
    const torch::Tensor& offsets = saved[1];
    const torch::Tensor& height = saved[2];
    const torch::Tensor grad_p = grad_outputs[0].contiguous();
    torch::Tensor grad_q = torch::empty_like(q);
    torch::Tensor grad_offsets = torch::zeros_like(offsets);
    torch::Tensor grad_height = torch::empty_like(height);
    DispatchFloating(q.scalar_type(), [&](auto zero) {
      using T = decltype(zero);
      BackwardLoop(q.data_ptr<T>(), offsets.data_ptr<T>(), height.data_ptr<T>(),
                   grad_p.data_ptr<T>(), q.size(0), q.size(1), grad_q.data_ptr<T>(),
                   grad_offsets.data_ptr<T>(), grad_height.data_ptr<T>());
    });
    return {grad_q, grad_offsets, grad_height};
  }
};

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
  const torch::ScalarType type = q.scalar_type();
  if (q.device().is_cpu() && offsets.device().is_cpu() && height.device().is_cpu() &&
      (type == torch::kFloat32 || type == torch::kFloat64) && offsets.scalar_type() == type &&
      height.scalar_type() == type) {
    if (!torch::GradMode::is_enabled()) {
      return RunForwardLoop(q.contiguous(), offsets.contiguous(), height.contiguous());
    }
    return ForwardKinematicsFunction::apply(q.contiguous(), offsets.contiguous(),
                                            height.contiguous());
  }
  return ForwardKinematicsTensorOps(q, offsets, height);
}

torch::Tensor ForwardKinematicsTensorOps(const torch::Tensor& q, const torch::Tensor& offsets,
                                         const torch::Tensor& height) {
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
