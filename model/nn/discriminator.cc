#include "model/nn/discriminator.h"

#include <string>

#include "model/core/canonical_skeleton.h"

namespace retarget {
namespace {

constexpr int64_t kKernel = 4;
constexpr int64_t kStride = 2;

int64_t SameLength(int64_t length) { return (length + kStride - 1) / kStride; }

// Zero padding of TensorFlow's "SAME": output length ceil(L / stride).
torch::Tensor PadSame(const torch::Tensor& x) {
  const int64_t length = x.size(2);
  const int64_t total = std::max<int64_t>((SameLength(length) - 1) * kStride + kKernel - length, 0);
  const int64_t left = total / 2;
  return torch::constant_pad_nd(x, {left, total - left});
}

}  // namespace

torch::Tensor DiscriminatorInput(const torch::Tensor& p, const torch::Tensor& v) {
  TORCH_CHECK(p.dim() == 4 && p.size(2) == kCanonicalJointCount && p.size(3) == 3,
              "DiscriminatorInput: p must be (B, T, 22, 3), got ", p.sizes());
  TORCH_CHECK(v.dim() == 3 && v.size(0) == p.size(0) && v.size(1) == p.size(1) && v.size(2) == 4,
              "DiscriminatorInput: v must be (B, T, 4) matching p, got ", v.sizes());
  const int64_t t = p.size(1);
  TORCH_CHECK(t >= 2, "DiscriminatorInput: need at least 2 frames, got ", t);
  const torch::Tensor dp = (p.slice(1, 1, t) - p.slice(1, 0, t - 1)).flatten(2);
  return torch::cat({dp, v.slice(1, 1, t)}, 2);
}

DiscriminatorImpl::DiscriminatorImpl(const DiscriminatorOptions& options) : options_(options) {
  TORCH_CHECK(!options_.channels.empty(), "Discriminator: no layers");
  int64_t in = options_.input_size;
  for (size_t i = 0; i < options_.channels.size(); ++i) {
    const int64_t out = options_.channels[i];
    convs_.push_back(register_module(
        "conv" + std::to_string(i),
        torch::nn::Conv1d(torch::nn::Conv1dOptions(in, out, kKernel).stride(kStride))));
    in = out + (static_cast<int64_t>(i) < options_.skeleton_layers ? options_.skeleton_size : 0);
  }
  output_ = register_module("output", torch::nn::Conv1d(torch::nn::Conv1dOptions(in, 1, 1)));
}

torch::Tensor DiscriminatorImpl::forward(const torch::Tensor& x, const torch::Tensor& s) {
  TORCH_CHECK(x.dim() == 3 && x.size(2) == options_.input_size && x.size(1) >= 1,
              "Discriminator: input must be (B, L >= 1, ", options_.input_size, "), got ",
              x.sizes());
  TORCH_CHECK(s.dim() == 2 && s.size(0) == x.size(0) && s.size(1) == options_.skeleton_size,
              "Discriminator: skeleton must be (B, ", options_.skeleton_size, "), got ", s.sizes());
  torch::Tensor h = x.transpose(1, 2);  // (B, C, L)
  const torch::Tensor skeleton = s.to(h.options()).unsqueeze(2);
  for (size_t i = 0; i < convs_.size(); ++i) {
    h = torch::leaky_relu(convs_[i]->forward(PadSame(h)), options_.negative_slope);
    if (static_cast<int64_t>(i) < options_.skeleton_layers) {
      h = torch::cat({h, skeleton.expand({-1, -1, h.size(2)})}, 1);
    }
  }
  return output_->forward(h).squeeze(1);  // (B, L_out)
}

torch::Tensor DiscriminatorImpl::Score(const torch::Tensor& p, const torch::Tensor& v,
                                       const torch::Tensor& s) {
  return forward(DiscriminatorInput(p, v), s);
}

int64_t DiscriminatorImpl::OutputLength(int64_t length) const {
  for (size_t i = 0; i < convs_.size(); ++i) length = SameLength(length);
  return length;
}

torch::Tensor DiscriminatorLoss(const torch::Tensor& real_logits,
                                const torch::Tensor& fake_logits) {
  namespace F = torch::nn::functional;
  return F::binary_cross_entropy_with_logits(real_logits, torch::ones_like(real_logits)) +
         F::binary_cross_entropy_with_logits(fake_logits, torch::zeros_like(fake_logits));
}

torch::Tensor GeneratorAdversarialLoss(const torch::Tensor& fake_logits) {
  return torch::nn::functional::binary_cross_entropy_with_logits(fake_logits,
                                                                 torch::ones_like(fake_logits));
}

}  // namespace retarget
