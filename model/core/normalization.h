// Feature normalisation (method.md): one mean/std per joint-axis shared by p_t
// and s (3J values), a separate mean/std for the 4 components of v_t. A std
// below 1e-8 (e.g. the root's x and z in p, always 0) is replaced by 1. A tiny
// but non-zero std is floored: at 10 % of the RMS std of its group (the pose's
// 66; the root velocity's x, y, z) and at 0.01 rad/frame for the yaw rate. The
// losses divide errors by these stds and the decoder reads its own normalised
// output back, so a component that barely varies in the training data (the
// spine's sideways sway of a procedural walk: 0.02 cm against ~10 cm elsewhere;
// the yaw rate of a straight walk) would weigh its millimetres thousands of
// times more than other joints' centimetres: on one procedural walk the A = B
// loss went from 80 to ~20,000 and stayed there (2 % floor: the same; 10 %:
// down to 2.7 in 300 steps). On the six Mixamo characters the floor moves two
// of the 66 pose stds (Spine x 1.17 and Spine1 x 2.28 cm, to 2.42; RMS 24 cm)
// and no velocity std (yaw rate 0.044). The statistics travel with
// a checkpoint as versioned JSON.
#pragma once

#include <string>
#include <string_view>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "model/core/features.h"

namespace retarget {

struct Normalization {
  std::vector<double> pose_mean = std::vector<double>(kPoseFeatureSize, 0.0);
  std::vector<double> pose_std = std::vector<double>(kPoseFeatureSize, 1.0);
  std::vector<double> velocity_mean = std::vector<double>(kVelocityFeatureSize, 0.0);
  std::vector<double> velocity_std = std::vector<double>(kVelocityFeatureSize, 1.0);

  // Sizes right, values finite, stds > 0. InvalidArgument naming the field.
  absl::Status Validate() const;

  // In place on `frames` frames of x (kFrameFeatureSize floats each).
  void NormalizeFrames(float* x, size_t frames) const;
  void DenormalizeFrames(float* x, size_t frames) const;
  // In place on one skeleton vector s (kPoseFeatureSize floats).
  void NormalizeSkeleton(float* s) const;
  void DenormalizeSkeleton(float* s) const;
  // Vector forms; InvalidArgument when the size is not a whole number of frames
  // (or not kPoseFeatureSize for s).
  absl::Status NormalizeFrames(std::vector<float>* x) const;
  absl::Status DenormalizeFrames(std::vector<float>* x) const;
  absl::Status NormalizeSkeleton(std::vector<float>* s) const;
  absl::Status DenormalizeSkeleton(std::vector<float>* s) const;
};

// Accumulates the statistics. Each frame of x contributes its p_t to the pose
// statistics and its v_t to the velocity ones; a clip's s counts once (NKN's
// preprocessing adds one rest-pose frame per clip): counted once per frame,
// the T-pose would make up half the samples and inflate the stds the losses
// divide by. Weighted Welford updates in double.
class NormalizationAccumulator {
 public:
  NormalizationAccumulator();
  void AddFrames(const float* x, size_t frames);
  void AddSkeleton(const float* s, double weight);
  // AddFrames(x) + AddSkeleton(s, 1).
  void AddClip(const ClipFeatures& clip);
  // FailedPrecondition when nothing (or no frame) was added.
  absl::StatusOr<Normalization> Finish() const;

 private:
  struct Moments {
    double weight = 0.0;
    double mean = 0.0;
    double m2 = 0.0;
    void Add(double x, double w);
  };
  std::vector<Moments> pose_;
  std::vector<Moments> velocity_;
};

absl::StatusOr<Normalization> ComputeNormalization(const std::vector<ClipFeatures>& clips);

// JSON text: {"format": "retarget.normalization", "version": 1, "joint_count",
// "joint_names", "pose_axes", "velocity_names", "pose_mean", "pose_std",
// "velocity_mean", "velocity_std"}.
std::string NormalizationToJson(const Normalization& normalization);
// `source` labels errors ("<source>: field 'pose_std': ...").
absl::StatusOr<Normalization> NormalizationFromJson(std::string_view text, std::string_view source);
absl::Status SaveNormalization(const Normalization& normalization, const std::string& path);
// NotFound when the file cannot be opened; InvalidArgument naming the file and
// field for a missing field, wrong length, non-finite value or std <= 0.
absl::StatusOr<Normalization> LoadNormalization(const std::string& path);

}  // namespace retarget
