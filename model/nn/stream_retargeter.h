// The one streaming retargeter behind every way in (architecture.md): a file
// (`retarget apply --model`), a whole clip over RPC and a live stream all drive
// RetargetStream frame by frame, so their outputs agree by construction.
//
// Per frame:
//   source frame (root translation + local rotations of the source skeleton)
//     -> canonical world transforms (joint map) -> x_t (FeatureExtractor)
//     -> network Step (StepStreams: many streams in one batch)
//     -> q (22 rest-aligned local rotations), v_hat, height
//     -> CanonicalPose: world_delta_c = R_y(theta_t) * q_root * ... * q_c along
//        the canonical chain; hips = (integrated root x, height, integrated
//        root z), theta_t and the root integrated from v_hat (RootIntegrator)
//     -> TargetPoseWriter: the target's full hierarchy (non-canonical joints
//        copied by name from the source where it has them, else at rest).
//
// Threading: a RetargetStream is not thread-safe; one owner (the server's
// session, or the batcher while a step is in flight) uses it at a time. The
// model is shared and immutable.
#pragma once

#include <array>
#include <memory>
#include <optional>
#include <vector>

#include <torch/types.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/types/span.h"
#include "model/core/animation.h"
#include "model/core/canonical_pose.h"
#include "model/core/conformed_skeleton.h"
#include "model/core/copy_prior.h"
#include "model/core/copy_retarget.h"
#include "model/core/features.h"
#include "model/core/foot_planting.h"
#include "model/core/joint_map.h"
#include "model/core/motion.h"
#include "model/core/skeleton.h"
#include "model/nn/retarget_model.h"

namespace retarget {

struct RetargetStreamOptions {
  // Frame rate of the source (and of the output). A model trained at another
  // rate (RetargetModel::fps) sees per-frame velocities rescaled to its rate
  // (x_t's v entries times model fps / fps, its v_hat divided back), so the
  // root moves at the right speed at any input rate without resampling a
  // live stream.
  double fps = 30.0;
  // Causal facing filter of the source features; the model's
  // (RetargetModel::facing_time_constant_s) overrides this when its manifest
  // records one, since it must match training.
  double facing_time_constant_s = FeatureOptions().facing_time_constant_s;
  // Foot planting on every output frame (foot_planting.h): the same planter,
  // step by step, as PlantFeet on the whole clip, so a planted stream equals
  // the planted clip bit for bit. Off: the output is untouched.
  bool plant_feet = false;
  FootPlantingOptions planting;
  // Each skeleton's reference pose and conventions (reference_pose.h): frames
  // in are conformed to the source's, frames out restored from the target's,
  // so a capture file's skeleton streams as it is. Unset: found from the
  // skeleton's zero pose alone (FindReferencePose without a motion).
  std::optional<ReferencePose> source_reference;
  std::optional<ReferencePose> target_reference;
};

class RetargetStream {
 public:
  // Maps must fit their skeletons (MapToCanonical). The skeletons are copied.
  // InvalidArgument for a bad map, fps <= 0, or skeletons without hips above
  // the feet (the root placement uses copy's hip-height ratio).
  static absl::StatusOr<std::unique_ptr<RetargetStream>> Create(
      std::shared_ptr<const RetargetModel> model, const Skeleton& source,
      const JointMap& source_map, const Skeleton& target, const JointMap& target_map,
      const RetargetStreamOptions& options = RetargetStreamOptions());

  RetargetStream(const RetargetStream&) = delete;
  RetargetStream& operator=(const RetargetStream&) = delete;

  // Computes the features of frame `frame` of `source` (a motion on the source
  // skeleton; a live stream passes a one-frame motion and 0) and holds them as
  // the pending input of the next step. InvalidArgument for a motion that does
  // not fit the source skeleton, a frame out of range or non-finite values
  // (the stream is unchanged then); FailedPrecondition when an input is
  // already pending.
  absl::Status Prepare(const Motion& source, int frame);
  bool has_pending() const { return pending_.has_value(); }

  // Consumes the pending input without a network step (the server's overload
  // policy skips a frame that waited too long for its turn). The root moves
  // as copy moves it (the source's travel times the hip-height ratio, its
  // turn as it is: what the residual model serves with copy's root), so the
  // trajectory has no gap; the recurrent state and output() stay as they
  // are, so the network sees the motion as if the frame were missing, while
  // the next input's velocities are still taken from this frame (the
  // features saw it). Foot planting holds through it. FailedPrecondition
  // without a pending input.
  absl::Status SkipPending();
  // Frames skipped since creation or Reset().
  int frames_skipped() const { return frames_skipped_; }

  // Prepare + a batch-of-one StepStreams: the next output frame.
  absl::StatusOr<const Motion*> Push(const Motion& source, int frame);

  // The last output frame: a one-frame motion on the target skeleton (all its
  // joints) at the stream's fps. Rest pose before the first step.
  const Motion& output() const { return output_; }
  // Frames stepped since creation or Reset().
  int frames_done() const { return frames_done_; }

  // Starts the motion afresh: features, recurrent state and root placement
  // (the next frame is a first frame again; any pending input is dropped).
  void Reset();

  const RetargetModel& model() const { return *model_; }
  const std::shared_ptr<const RetargetModel>& shared_model() const { return model_; }
  // The skeletons as given (frames in and out are on these).
  const Skeleton& target() const { return target_side_.original(); }
  const Skeleton& source() const { return source_side_.original(); }
  // Each side's conventions and reference pose.
  const ConformedSkeleton& source_side() const { return source_side_; }
  const ConformedSkeleton& target_side() const { return target_side_; }
  // The share of the model's learned correction this source/target pair gets
  // (1 without a trust region; 0 = copy) and why it is below 1
  // (NetworkConfig::trust_region).
  const PairTrust& trust() const { return trust_; }

 private:
  friend absl::Status StepStreams(const RetargetModel& model,
                                  absl::Span<RetargetStream* const> streams);

  struct Pending {
    std::array<float, kFrameFeatureSize> x;
    std::array<float, kCopyRotationSize> copy_rotations;  // the residual variant's input
    double facing = 0.0;
    glm::dvec3 root{0.0};
    std::array<Transform, kCanonicalJointCount> source_canonical;  // for foot planting
  };
  // One row of the step outputs, on the CPU: q (22 x 4, w x y z), v_hat (4), height.
  struct StepRow {
    const float* rotations;
    const float* velocity;
    float height;
  };

  RetargetStream(std::shared_ptr<const RetargetModel> model, ConformedSkeleton source,
                 ConformedSkeleton target, const RetargetStreamOptions& options,
                 const RootScale& scale);
  // Turns the step's row for this stream into output_ and consumes pending_.
  void Finish(const StepRow& row);
  // Moves the root by `velocity` (v_t in the stream's rate), or for the first
  // frame places it where copy would (the velocity is then not integrated).
  RootPose AdvanceRoot(const Pending& pending, const float* velocity);

  std::shared_ptr<const RetargetModel> model_;
  // Both sides, original and conformed; everything below works on the
  // conformed skeletons (source_, target_ and their maps refer into these).
  ConformedSkeleton source_side_;
  ConformedSkeleton target_side_;
  const Skeleton& source_;
  const JointMap& source_map_;
  const Skeleton& target_;
  const JointMap& target_map_;
  // A source frame conformed (when the source is not already conformed), and
  // the output on the conformed target before it is restored into output_.
  Motion conformed_input_;
  Motion conformed_output_;
  RetargetStreamOptions options_;
  RootScale scale_;
  // Model fps / stream fps (1 when the model does not record its rate).
  float velocity_scale_ = 1.0f;
  FeatureExtractor features_;
  SameNameJoints same_name_;
  std::optional<TargetPoseWriter> writer_;  // points at target_
  std::array<Transform, kCanonicalJointCount> source_rest_;  // canonical rest of the source
  // The network's fixed terms of this pair from the two skeleton vectors,
  // computed once, not every step, and the recurrent state: batch of one, on
  // the CPU whatever the model's device (a batch is gathered from these rows
  // and each stream's next state written back into its own, batch_gather.h).
  Conditioning conditioning_;
  RecurrentState state_;
  RootIntegrator root_;
  std::optional<Pending> pending_;
  Motion output_;
  int frames_done_ = 0;
  int frames_skipped_ = 0;
  bool root_started_ = false;
  PairTrust trust_;
  std::optional<FootPlanter> planter_;  // when options_.plant_feet; points at target_
  // Scratch. world_scratch_ holds the prepared frame's world transforms (the full
  // hierarchy) until Finish, which reads the same-name joints' from it.
  std::vector<Transform> world_scratch_;
  std::vector<std::optional<glm::dquat>> other_deltas_;
};

// Steps every stream in `streams` (each with a pending input from Prepare, each
// on `model`, each possibly at a different frame of its own motion) through
// ONE batched network step under torch::NoGradGuard, then splits outputs and
// recurrent states back and writes each stream's output(). The results equal
// stepping each stream alone (up to float rounding of batched kernels).
// InvalidArgument when a stream is null, appears twice, has no pending input
// or uses another model (nothing is changed then); Internal if the network
// throws. An empty list is OK. This is what the server's batcher calls.
absl::Status StepStreams(const RetargetModel& model, absl::Span<RetargetStream* const> streams);

// A whole clip: one RetargetStream stepped frame by frame (exactly the stream
// path), so clip output == stream output bit for bit. The result has the
// target's full hierarchy and the source's frame count and fps.
// `trust` (optional) receives the pair's RetargetStream::trust().
absl::StatusOr<Motion> RetargetClipWithModel(std::shared_ptr<const RetargetModel> model,
                                             const Animation& source, const JointMap& source_map,
                                             const Skeleton& target, const JointMap& target_map,
                                             PairTrust* trust = nullptr);

}  // namespace retarget
