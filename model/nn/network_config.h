// Size and regularisation of the NKN retargeting network (method.md, "Network").
// Plain data, no LibTorch: the trainer, the checkpoint manifest and the server
// read and write it as JSON.
#pragma once

#include <optional>
#include <string>
#include <vector>

#include <nlohmann/json_fwd.hpp>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/body_ratios.h"

namespace retarget {

// The network variants a checkpoint can hold (manifest "variant").
inline constexpr char kNknVariant[] = "nkn";            // the paper's network
inline constexpr char kResidualVariant[] = "residual";  // a correction on top of copy

struct NetworkConfig {
  // "nkn": method.md's network: rotations from scratch, root velocity and
  // height from the root head. "residual": the encoder also sees the copy
  // baseline's rotations (model/core/copy_prior.h) and the decoder the source
  // skeleton too; the rotation head's output multiplies copy's rotation
  // (q = q_copy * q_head), the root head's adds to copy's root (velocity
  // scaled by the hip-height ratio, height placed as copy places it). With
  // zero head weights it reproduces copy.
  std::string variant = kNknVariant;
  // GRU units per layer, encoder and decoder alike (paper: 512).
  int hidden_size = 512;
  // Stacked GRU layers, encoder and decoder alike (paper: 2).
  int layers = 2;
  // Dropout between stacked GRU layers, training mode only (paper: 0.1). Has
  // no effect with one layer.
  double dropout = 0.1;
  // Standard deviation of the normal initialisation of the output heads'
  // weights (NKN: 0.002); the quaternion head's bias starts at the identity.
  double head_init_std = 0.002;
  // Residual variant: the canonical joints whose rotation the network may
  // correct; the others keep copy's rotation exactly. Empty = all 22. On Mixamo
  // data the upper body of the ground truth is copy's (method.md, "baseline"),
  // so correcting only the legs and the root cannot lose accuracy there.
  std::vector<std::string> corrected_joints;
  // Residual variant: the root's travel is copy's times two factors, one
  // horizontal and one vertical, each 1 + 0.5 tanh(.) of a linear function of
  // the two skeleton vectors: one pair of factors per skeleton pair, as Mixamo's
  // own retargets scale the root (method.md), instead of a per-frame correction
  // from the decoder that can follow the pose into drift. The decoder's root
  // height term stays unless root_height_head is false.
  bool root_scale_from_skeletons = false;
  // Residual variant: whether the decoder adds a per-frame term to copy's root
  // height (rest hip height + ratio x excursion, times the vertical factor with
  // root_scale_from_skeletons). false: the height is that rule alone. Trained
  // on five bodies, the per-frame term made the vertical root error 6-10x
  // copy's on new motions (docs/RESULTS.md, "Root height").
  bool root_height_head = true;
  // Residual variant with root_height_head: whether inference (eval mode) adds
  // the term too. false: the term is used in training only, where it takes up
  // the height misfit the rule leaves (trained without it, the leg correction
  // bent the legs to make up for it: local error up to copy's), and the served
  // height is the rule's.
  bool serve_root_height_head = true;
  // Residual variant, instead of root_scale_from_skeletons: the root's travel
  // is copy's times exp(b tanh(W d / b)) horizontally and vertically, with
  // d = BodyRatios(target) - BodyRatios(source) (model/core/body_ratios.h), W a
  // 2 x 7 matrix (no bias) and b = root_scale_bound: a bounded correction of
  // copy's hip-height rule that is zero between bodies of the same proportions,
  // composes (A -> B -> C = A -> C) and has 14 weights to fit instead of 264.
  // The learned skeleton map ran away on new bodies (4x copy's global error on
  // one pair, docs/RESULTS.md).
  bool root_scale_from_body_ratios = false;
  double root_scale_bound = 0.1;  // b: at most exp(+-b) (+-10 %)
  // With root_scale_from_skeletons or root_scale_from_body_ratios: whether
  // inference (eval mode) applies the factors. false: trained with them (the
  // legs learn beside a fitted root), served with copy's root rule alone (what
  // a body unlike the training ones gets safely).
  bool serve_root_scale = true;
  // Residual variant: every correction (rotations, root factors or velocity
  // term, height term) is multiplied by |d|^2 / (|d|^2 + same_body_width^2),
  // so a body retargeted onto one of the same proportions (itself, or a scaled
  // copy) gets copy's pose and root exactly, and the correction grows with the
  // difference. 0: no such factor.
  double same_body_width = 0.0;
  // Residual variant: the training bodies' span and the rule that shrinks
  // every correction toward copy for a source or target outside it
  // (TrustRegion; 0 = copy's pose and root exactly). The trainer fills `span` from the training
  // characters; a config without it (a training config) has only the rule.
  struct TrustRule {
    double inside = 0.0;
    double beyond = 0.1;
    std::optional<BodySpan> span;
  };
  std::optional<TrustRule> trust_region;

  // The trust region when it is complete (rule and span), else nullopt.
  std::optional<TrustRegion> trust() const;

  // InvalidArgument naming the offending field.
  absl::Status Validate() const;
  bool residual() const { return variant == kResidualVariant; }
};

// {"variant": "nkn", "hidden_size": 512, "layers": 2, "dropout": 0.1, "head_init_std": 0.002}
// plus "corrected_joints" when it is not empty, "root_scale_from_skeletons" when
// true, "root_height_head" and "serve_root_height_head" when false (a model saved
// without them has the defaults), "root_scale_from_body_ratios" (with
// "root_scale_bound"), "same_body_width" and "trust_region" ({"inside", "beyond",
// "span": {"ratios": [names], "min": [...], "max": [...]}}) when set.
nlohmann::json NetworkConfigToJson(const NetworkConfig& config);
// A field that is absent keeps its default; an unknown field, a value of the
// wrong type or one that fails Validate() is InvalidArgument naming the field.
absl::StatusOr<NetworkConfig> NetworkConfigFromJson(const nlohmann::json& json);
// What a model's trust region makes of one source/target pair: the factor its
// correction is scaled by (the smaller of the two bodies' trust; 1 without a
// trust region) and, when below 1, which ratios lie outside the training span
// ("target: ankle 0.310 [0.100, 0.170]"). InvalidArgument when a skeleton
// vector (66 values) has no body ratios.
struct PairTrust {
  double trust = 1.0;
  std::string outside;
};
absl::StatusOr<PairTrust> TrustOfPair(const NetworkConfig& config, const float* s_source,
                                      const float* s_target);

// Whether `key` is a field of NetworkConfig's JSON (the training config hands
// those keys to NetworkConfigFromJson).
bool IsNetworkConfigKey(const std::string& key);

}  // namespace retarget
