#include "model/nn/stream_retargeter.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>
#include <utility>

#include <torch/torch.h>

#include "absl/container/inlined_vector.h"
#include "absl/strings/str_format.h"
#include "model/core/forward_kinematics.h"
#include "model/core/status_macros.h"
#include "model/nn/batch_gather.h"

namespace retarget {
namespace {

// A stream's own copy on the CPU, contiguous: StepStreams gathers a batch
// from these rows (a memcpy each) and writes the next state back into them.
torch::Tensor HostRow(const torch::Tensor& t) {
  return t.defined() ? t.to(torch::kCPU, torch::kFloat32).contiguous().clone() : t;
}

RecurrentState HostState(const RecurrentState& state) {
  return {HostRow(state.encoder_hidden), HostRow(state.decoder_hidden),
          HostRow(state.previous_output)};
}

}  // namespace

absl::StatusOr<std::unique_ptr<RetargetStream>> RetargetStream::Create(
    std::shared_ptr<const RetargetModel> model, const Skeleton& source_original,
    const JointMap& source_original_map, const Skeleton& target_original,
    const JointMap& target_original_map, const RetargetStreamOptions& options) {
  if (model == nullptr) return absl::InvalidArgumentError("RetargetStream: no model");
  if (!(options.fps > 0.0) || !std::isfinite(options.fps)) {
    return absl::InvalidArgumentError(
        absl::StrFormat("RetargetStream: fps must be positive, got %g", options.fps));
  }
  if (!(options.facing_time_constant_s >= 0.0)) {
    return absl::InvalidArgumentError("RetargetStream: facing_time_constant_s must be >= 0");
  }
  RETURN_IF_ERROR(ValidateJointMap(source_original, source_original_map, "source"));
  RETURN_IF_ERROR(ValidateJointMap(target_original, target_original_map, "target"));
  auto reference_of = [](const Skeleton& skeleton, const JointMap& map,
                         const std::optional<ReferencePose>& given,
                         const char* label) -> absl::StatusOr<ReferencePose> {
    if (given.has_value()) return *given;
    absl::StatusOr<ReferencePose> found = FindReferencePose(skeleton, map, nullptr);
    if (!found.ok()) return Prefixed(found.status(), label);
    return found;
  };
  ASSIGN_OR_RETURN(const ReferencePose source_reference,
                   reference_of(source_original, source_original_map, options.source_reference,
                                "source"));
  ASSIGN_OR_RETURN(const ReferencePose target_reference,
                   reference_of(target_original, target_original_map, options.target_reference,
                                "target"));
  ASSIGN_OR_RETURN(ConformedPair pair,
                   ConformPair(source_original, source_original_map, source_reference,
                               target_original, target_original_map, target_reference));
  ConformedSkeleton source_side = std::move(pair.source);
  ConformedSkeleton target_side = std::move(pair.target);
  const Skeleton& source = source_side.skeleton();
  const JointMap& source_map = source_side.map();
  const Skeleton& target = target_side.skeleton();
  const JointMap& target_map = target_side.map();
  ASSIGN_OR_RETURN(const RootScale scale,
                   ComputeRootScale(CanonicalRestTransforms(source, source_map),
                                    CanonicalRestTransforms(target, target_map)));
  RetargetStreamOptions effective = options;
  if (model->facing_time_constant_s() >= 0.0) {
    effective.facing_time_constant_s = model->facing_time_constant_s();
  }
  // How much of the model's correction this pair gets (its trust region).
  const std::vector<float> source_vector =
      SkeletonVector(CanonicalRestTransforms(source, source_map));
  const std::vector<float> target_vector =
      SkeletonVector(CanonicalRestTransforms(target, target_map));
  ASSIGN_OR_RETURN(const PairTrust trust,
                   TrustOfPair(model->config(), source_vector.data(), target_vector.data()));
  std::unique_ptr<RetargetStream> stream(new RetargetStream(
      std::move(model), std::move(source_side), std::move(target_side), effective, scale));
  stream->trust_ = trust;
  auto skeleton_row = [&](const std::vector<float>& s) {
    return SkeletonRow(s).to(stream->model_->device());
  };
  try {
    torch::NoGradGuard no_grad;
    stream->conditioning_ =
        stream->model_->Condition(skeleton_row(source_vector), skeleton_row(target_vector));
    for (torch::Tensor Conditioning::*field : kConditioningFields) {
      stream->conditioning_.*field = HostRow(stream->conditioning_.*field);
    }
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(std::string("RetargetStream: the skeletons' terms: ") +
                                      e.what_without_backtrace());
  }
  ASSIGN_OR_RETURN(TargetPoseWriter writer,
                   TargetPoseWriter::Create(stream->target_, stream->target_map_));
  stream->writer_.emplace(std::move(writer));
  if (effective.plant_feet) {
    ASSIGN_OR_RETURN(FootPlanter planter,
                     FootPlanter::Create(stream->source_rest_, stream->target_, stream->target_map_,
                                         effective.fps, effective.planting));
    stream->planter_.emplace(std::move(planter));
  }
  return stream;
}

RetargetStream::RetargetStream(std::shared_ptr<const RetargetModel> model,
                               ConformedSkeleton source, ConformedSkeleton target,
                               const RetargetStreamOptions& options, const RootScale& scale)
    : model_(std::move(model)),
      source_side_(std::move(source)),
      target_side_(std::move(target)),
      source_(source_side_.skeleton()),
      source_map_(source_side_.map()),
      target_(target_side_.skeleton()),
      target_map_(target_side_.map()),
      options_(options),
      scale_(scale),
      features_(FeatureOptions{options.fps, options.facing_time_constant_s}),
      same_name_(source_, target_, target_map_) {
  source_rest_ = CanonicalRestTransforms(source_, source_map_);
  if (model_->fps() > 0.0) velocity_scale_ = static_cast<float>(model_->fps() / options_.fps);
  state_ = HostState(model_->InitialState(1));
  output_ = RestMotion(target_side_.original(), 1, options_.fps);
  conformed_output_ = RestMotion(target_, 1, options_.fps);
  conformed_input_ = RestMotion(source_, 1, options_.fps);
}

void RetargetStream::Reset() {
  features_.Reset();
  state_ = HostState(model_->InitialState(1));
  root_.Reset(RootPose());
  if (planter_.has_value()) planter_->Reset();
  pending_.reset();
  output_ = RestMotion(target_side_.original(), 1, options_.fps);
  conformed_output_ = RestMotion(target_, 1, options_.fps);
  frames_done_ = 0;
  frames_skipped_ = 0;
  root_started_ = false;
}

absl::Status RetargetStream::Prepare(const Motion& source, int frame) {
  if (pending_.has_value()) {
    return absl::FailedPreconditionError(
        "RetargetStream::Prepare: the previous input has not been stepped yet");
  }
  if (source.joint_count != source_.size()) {
    return absl::InvalidArgumentError(
        absl::StrFormat("source frame has %d joints, the stream's source skeleton has %d",
                        source.joint_count, source_.size()));
  }
  const size_t expected = static_cast<size_t>(source.frame_count()) * source.joint_count;
  if (source.translations.size() != expected || source.rotations.size() != expected ||
      (!source.scales.empty() && source.scales.size() != expected)) {
    return absl::InvalidArgumentError("source motion: translations/rotations/scales sizes differ");
  }
  if (frame < 0 || frame >= source.frame_count()) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "source frame %d out of range (the motion has %d frames)", frame, source.frame_count()));
  }
  if (source_side_.identity()) {
    FrameWorld(source_, source, frame, &world_scratch_);
  } else {
    source_side_.ConformFrame(source, frame, &conformed_input_, 0);
    FrameWorld(source_, conformed_input_, 0, &world_scratch_);
  }
  std::array<Transform, kCanonicalJointCount> canonical;
  CanonicalFromWorld(source_map_, world_scratch_, canonical.data());
  ASSIGN_OR_RETURN(const FeatureFrame features, features_.Push(canonical.data()));
  Pending pending;
  pending.x = features.x;
  for (int i = kPoseFeatureSize; i < kFrameFeatureSize; ++i) pending.x[i] *= velocity_scale_;
  if (model_->config().residual()) {
    pending.copy_rotations = CopyLocalRotations(canonical.data(), source_rest_, features.facing);
  }
  pending.facing = features.facing;
  pending.root = features.root;
  if (planter_.has_value()) pending.source_canonical = canonical;
  pending_ = std::move(pending);
  return absl::OkStatus();
}

RootPose RetargetStream::AdvanceRoot(const Pending& pending, const float* velocity) {
  if (!root_started_) {
    // The target starts where copy would put it: the source's first-frame hips
    // (horizontal, scaled by the hip-height ratio) and facing. v_0 is 0 by
    // definition of the features (backward differences), so the first frame's
    // velocity is not integrated: frame 0 sits at the start.
    RootPose start;
    start.position = scale_.ratio * glm::dvec3(pending.root.x, 0.0, pending.root.z);
    start.facing = pending.facing;
    root_.Reset(start);
    root_started_ = true;
    return root_.pose();
  }
  return root_.Push(velocity);
}

absl::Status RetargetStream::SkipPending() {
  if (!pending_.has_value()) {
    return absl::FailedPreconditionError("RetargetStream::SkipPending: no prepared input");
  }
  // Copy's v_t: the source's (in the model's rate in x) back in the stream's
  // rate, its travel times the hip-height ratio.
  float velocity[kVelocityFeatureSize];
  for (int i = 0; i < kVelocityFeatureSize; ++i) {
    velocity[i] = pending_->x[kPoseFeatureSize + i] / velocity_scale_;
    if (i < 3) velocity[i] = static_cast<float>(velocity[i] * scale_.ratio);
  }
  AdvanceRoot(*pending_, velocity);
  pending_.reset();
  ++frames_skipped_;
  return absl::OkStatus();
}

void RetargetStream::Finish(const StepRow& row) {
  const Pending& pending = *pending_;
  float velocity[kVelocityFeatureSize];
  for (int i = 0; i < kVelocityFeatureSize; ++i) velocity[i] = row.velocity[i] / velocity_scale_;
  const RootPose root = AdvanceRoot(pending, velocity);

  CanonicalPose pose;
  pose.hips_position =
      glm::dvec3(root.position.x, static_cast<double>(row.height), root.position.z);
  const glm::dquat facing = glm::angleAxis(root.facing, glm::dvec3(0.0, 1.0, 0.0));
  std::array<glm::dquat, kCanonicalJointCount> chain;
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    const float* q = row.rotations + 4 * c;
    const glm::dquat local = glm::normalize(glm::dquat(q[0], q[1], q[2], q[3]));
    const int parent = kCanonicalParents[c];
    chain[c] = parent < 0 ? local : chain[parent] * local;
    pose.world_delta[c] = glm::normalize(facing * chain[c]);
  }
  const std::vector<std::optional<glm::dquat>>* others = nullptr;
  if (same_name_.any()) {
    same_name_.Deltas(world_scratch_, &other_deltas_);  // still Prepare's frame
    others = &other_deltas_;
  }
  // The identity side writes straight into output_ (bit for bit as before).
  Motion* out = target_side_.identity() ? &output_ : &conformed_output_;
  writer_->Write(pose, others, 0, out);
  if (planter_.has_value()) planter_->Step(pending.source_canonical.data(), 0, out);
  if (out != &output_) target_side_.RestoreFrame(*out, 0, &output_, 0);
  pending_.reset();
  ++frames_done_;
}

absl::StatusOr<const Motion*> RetargetStream::Push(const Motion& source, int frame) {
  RETURN_IF_ERROR(Prepare(source, frame));
  RetargetStream* self = this;
  const absl::Status status = StepStreams(*model_, absl::MakeConstSpan(&self, 1));
  if (!status.ok()) {
    pending_.reset();
    return status;
  }
  return &output_;
}

absl::Status StepStreams(const RetargetModel& model, absl::Span<RetargetStream* const> streams) {
  if (streams.empty()) return absl::OkStatus();
  // Sorted addresses find a stream given twice; inline up to a server's batch
  // (no allocation a step).
  absl::InlinedVector<const RetargetStream*, 64> sorted(streams.begin(), streams.end());
  std::sort(sorted.begin(), sorted.end());
  for (size_t i = 0; i < streams.size(); ++i) {
    const RetargetStream* stream = streams[i];
    if (stream == nullptr) {
      return absl::InvalidArgumentError(absl::StrFormat("StepStreams: stream %d is null", i));
    }
    const auto same = std::equal_range(sorted.begin(), sorted.end(), stream);
    if (same.second - same.first > 1) {
      return absl::InvalidArgumentError(
          absl::StrFormat("StepStreams: stream %d appears more than once", i));
    }
    if (!stream->pending_.has_value()) {
      return absl::InvalidArgumentError(
          absl::StrFormat("StepStreams: stream %d has no prepared input (call Prepare)", i));
    }
    if (&stream->model() != &model) {
      return absl::InvalidArgumentError(
          absl::StrFormat("StepStreams: stream %d uses another model version", i));
    }
  }
  const int64_t batch = static_cast<int64_t>(streams.size());
  const bool residual = model.config().residual();
  torch::Tensor rotations, velocity, height;
  try {
    torch::NoGradGuard no_grad;
    torch::Tensor x = torch::empty({batch, kFrameFeatureSize}, torch::kFloat32);
    torch::Tensor copy_rotations;
    if (residual) copy_rotations = torch::empty({batch, kCanonicalJointCount, 4}, torch::kFloat32);
    float* x_data = x.data_ptr<float>();
    std::vector<const Conditioning*> conditionings;
    std::vector<RecurrentState> states;
    conditionings.reserve(streams.size());
    states.reserve(streams.size());
    for (int64_t i = 0; i < batch; ++i) {
      const RetargetStream& stream = *streams[i];
      std::memcpy(x_data + i * kFrameFeatureSize, stream.pending_->x.data(),
                  sizeof(float) * kFrameFeatureSize);
      conditionings.push_back(&stream.conditioning_);
      if (residual) {
        std::memcpy(copy_rotations.data_ptr<float>() + i * kCopyRotationSize,
                    stream.pending_->copy_rotations.data(), sizeof(float) * kCopyRotationSize);
      }
      states.push_back(stream.state_);
    }
    // The streams' rows, gathered on the CPU, then moved as a batch.
    const torch::Device device = model.device();
    RecurrentState state = StackStates(states);
    for (torch::Tensor RecurrentState::*field :
         {&RecurrentState::encoder_hidden, &RecurrentState::decoder_hidden,
          &RecurrentState::previous_output}) {
      state.*field = (state.*field).to(device);
    }
    Conditioning conditioning = StackConditionings(conditionings);
    for (torch::Tensor Conditioning::*field : kConditioningFields) {
      if ((conditioning.*field).defined()) conditioning.*field = (conditioning.*field).to(device);
    }
    StepResult result = model.Step(x.to(device), conditioning, state,
                                   residual ? copy_rotations.to(device) : torch::Tensor());
    rotations = result.rotations.to(torch::kCPU, torch::kFloat32).contiguous();
    velocity = result.velocity.to(torch::kCPU, torch::kFloat32).contiguous();
    height = result.height.to(torch::kCPU, torch::kFloat32).contiguous();
    // Each stream's next state into its own rows.
    std::vector<torch::Tensor*> rows(streams.size());
    auto scatter = [&](torch::Tensor RecurrentState::*field, int64_t dim) {
      for (size_t i = 0; i < streams.size(); ++i) rows[i] = &(streams[i]->state_.*field);
      ScatterRows(result.state.*field, dim, rows);
    };
    scatter(&RecurrentState::encoder_hidden, 1);
    scatter(&RecurrentState::decoder_hidden, 1);
    scatter(&RecurrentState::previous_output, 0);
  } catch (const c10::Error& e) {
    return absl::InternalError(std::string("StepStreams: network step failed: ") +
                               e.what_without_backtrace());
  }
  const float* rot = rotations.data_ptr<float>();
  const float* vel = velocity.data_ptr<float>();
  const float* hgt = height.data_ptr<float>();
  for (int64_t i = 0; i < batch; ++i) {
    RetargetStream& stream = *streams[i];
    stream.Finish(RetargetStream::StepRow{rot + i * kCanonicalJointCount * 4,
                                          vel + i * kVelocityFeatureSize, hgt[i]});
  }
  return absl::OkStatus();
}

absl::StatusOr<Motion> RetargetClipWithModel(std::shared_ptr<const RetargetModel> model,
                                             const Animation& source, const JointMap& source_map,
                                             const Skeleton& target, const JointMap& target_map,
                                             PairTrust* trust) {
  RETURN_IF_ERROR(source.motion.Validate(source.skeleton));
  RetargetStreamOptions options;
  options.fps = source.motion.fps;
  ASSIGN_OR_RETURN(std::unique_ptr<RetargetStream> stream,
                   RetargetStream::Create(std::move(model), source.skeleton, source_map, target,
                                          target_map, options));
  if (trust != nullptr) *trust = stream->trust();
  const int frames = source.motion.frame_count();
  Motion out = RestMotion(target, frames, source.motion.fps);
  const size_t joints = static_cast<size_t>(target.size());
  for (int f = 0; f < frames; ++f) {
    ASSIGN_OR_RETURN(const Motion* frame, stream->Push(source.motion, f));
    std::copy(frame->rotations.begin(), frame->rotations.begin() + joints,
              out.rotations.begin() + f * joints);
    std::copy(frame->translations.begin(), frame->translations.begin() + joints,
              out.translations.begin() + f * joints);
  }
  return out;
}

}  // namespace retarget
