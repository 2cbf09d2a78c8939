#include "server/retargeter_service.h"

#include <deque>
#include <memory>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "model/core/body_ratios.h"
#include "model/core/motion.h"
#include "model/nn/retarget_model.h"
#include "model/nn/stream_retargeter.h"
#include "proto/convert/proto_convert.h"
#include "server/clip_call.h"
#include "server/live_reactor.h"
#include "server/metrics.h"
#include "server/model_repository.h"
#include "server/queue_policy.h"
#include "server/session.h"
#include "server/step_batcher.h"
#include "server/token_check.h"

namespace retarget {

using Clock = std::chrono::steady_clock;

namespace {

// How long one slice of a RetargetClip may hold the inference thread before
// the streams' waiting frames get their turn (at least one frame per slice).
constexpr std::chrono::microseconds kClipSliceBudget{2000};

using live_internal::MicrosSince;
using live_internal::ToGrpc;

// A RetargetClip between its slices: the frames decoded so far, then stepped.
struct ClipProgress {
  Motion source;
  int decoded = 0;
  int stepped = 0;
};

}  // namespace

RetargeterService::RetargeterService(ModelRepository* repository, StepBatcher* batcher,
                                     Metrics* metrics, ServiceOptions options)
    : repository_(repository),
      batcher_(batcher),
      metrics_(metrics),
      options_(std::move(options)),
      opener_("stream-opener", options_.opener_nice) {
  sweeper_ = std::thread([this] {
    std::unique_lock<std::mutex> lock(mu_);
    while (!stop_) {
      cv_.wait_for(lock, std::chrono::milliseconds(100));
      if (stop_) break;
      lock.unlock();
      SweepIdle();
      lock.lock();
    }
  });
}

RetargeterService::~RetargeterService() {
  {
    std::lock_guard<std::mutex> lock(mu_);
    stop_ = true;
  }
  cv_.notify_all();
  sweeper_.join();
}

grpc::Status RetargeterService::Admit(const grpc::CallbackServerContext* context) const {
  // Checked before the call's first message by the server's credentials
  // (token_check.h); again here, for a service served without them.
  if (!options_.token.empty()) {
    const auto& metadata = context->client_metadata();
    auto it = metadata.find("authorization");
    if (it == metadata.end() ||
        !BearerTokenMatches(absl::string_view(it->second.data(), it->second.size()),
                            options_.token)) {
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED, kBearerTokenError);
    }
  }
  if (!accepting_) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down");
  return grpc::Status::OK;
}

void RetargeterService::Register(LiveCall* reactor) {
  std::lock_guard<std::mutex> lock(mu_);
  reactors_.insert(reactor);
}

void RetargeterService::Unregister(LiveCall* reactor) {
  std::lock_guard<std::mutex> lock(mu_);
  reactors_.erase(reactor);
}

void RetargeterService::FreeStreams(int streams) {
  {
    // Under mu_, so WaitForStreams cannot miss the wake-up.
    std::lock_guard<std::mutex> lock(mu_);
    open_streams_.fetch_sub(streams);
  }
  metrics_->open_streams.fetch_sub(streams);
  cv_.notify_all();
}

bool RetargeterService::ReserveStreams(int more) {
  if (open_streams_.fetch_add(more) + more > options_.max_streams) {
    open_streams_.fetch_sub(more);
    return false;
  }
  metrics_->open_streams.fetch_add(more);
  metrics_->streams_total.fetch_add(more);
  return true;
}

void RetargeterService::SweepIdle() {
  std::vector<LiveCall*> idle, stalled;
  {
    const Clock::time_point now = Clock::now();
    std::lock_guard<std::mutex> lock(mu_);
    for (LiveCall* reactor : reactors_) {
      if (reactor->ClaimIdle(now, options_.idle_timeout)) {
        idle.push_back(reactor);
      } else if (reactor->ClaimStalled(now, options_.write_timeout)) {
        stalled.push_back(reactor);
      }
    }
  }
  // A claimed reactor cannot reach OnDone before its Finish, so it is alive.
  for (LiveCall* reactor : idle) {
    reactor->FinishClaimed(grpc::Status(
        grpc::StatusCode::DEADLINE_EXCEEDED,
        absl::StrCat("stream idle for more than ", options_.idle_timeout.count(), " ms")));
  }
  for (LiveCall* reactor : stalled) {
    metrics_->streams_stalled.fetch_add(1);
    reactor->CancelClaimed(
        grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                     absl::StrCat("the client read no answer for ", options_.write_timeout.count(),
                                  " ms (--write-timeout-s)")));
  }
}

bool RetargeterService::WaitForStreams(Clock::time_point deadline) {
  std::unique_lock<std::mutex> lock(mu_);
  return cv_.wait_until(lock, deadline,
                        [this] { return open_streams_.load() == 0 && open_clips_.load() == 0; });
}

void RetargeterService::ClipDone() {
  open_clips_.fetch_sub(1);
  std::lock_guard<std::mutex> lock(mu_);
  cv_.notify_all();
}

template <typename Wire>
LiveReactor<Wire>* RetargeterService::StartLive(grpc::CallbackServerContext* context) {
  auto* reactor = new LiveReactor<Wire>(this, context);
  const int open = open_streams_.fetch_add(1) + 1;
  metrics_->open_streams.fetch_add(1);
  metrics_->streams_total.fetch_add(1);
  Register(reactor);
  grpc::Status admitted = Admit(context);
  if (admitted.ok() && open > options_.max_streams) {
    admitted =
        grpc::Status(grpc::StatusCode::RESOURCE_EXHAUSTED,
                     absl::StrCat("too many open streams (limit ", options_.max_streams, ")"));
  }
  reactor->Begin(admitted);
  return reactor;
}

grpc::ServerBidiReactor<v1::StreamRequest, v1::StreamResponse>* RetargeterService::Stream(
    grpc::CallbackServerContext* context) {
  return StartLive<StreamWire>(context);
}

grpc::ServerBidiReactor<v1::StageRequest, v1::StageResponse>* RetargeterService::StreamStage(
    grpc::CallbackServerContext* context) {
  return StartLive<StageWire>(context);
}

grpc::ServerUnaryReactor* RetargeterService::RetargetClip(grpc::CallbackServerContext* context,
                                                          const v1::RetargetClipRequest* request,
                                                          v1::RetargetClipResponse* response) {
  const Clock::time_point received = Clock::now();
  if (grpc::Status admitted = Admit(context); !admitted.ok()) {
    grpc::ServerUnaryReactor* refused = context->DefaultReactor();
    refused->Finish(admitted);
    return refused;
  }
  // From here on the clip is open work (Shutdown's drain waits for it) and
  // holds its --max-clips place until `finish` has run (exactly once, on
  // every path: a client that has read its answer can send the next clip in
  // its place). Its answer, once finished, waits to be taken in one of
  // 2 x --max-clips answer places until the call is done (ClipCall: the
  // sweeper cancels an answer not taken within --write-timeout-s), so clients
  // that do not read hold a bounded number of answers, for a bounded time.
  const int clips = open_clips_.fetch_add(1) + 1;
  const int answers = unsent_answers_.fetch_add(1) + 1;
  auto* reactor = new ClipCall(context, [this](ClipCall* call) {
    Unregister(call);
    unsent_answers_.fetch_sub(1);
  });
  Register(reactor);
  const ClipFinish finish = [this, reactor](const grpc::Status& status) {
    reactor->FinishWith(status);
    ClipDone();
  };
  if (clips > options_.max_clips) {
    finish(grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("too many clips in progress (limit ", options_.max_clips, ", --max-clips)")));
    return reactor;
  }
  if (answers > 2 * options_.max_clips) {
    finish(grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("too many clip answers not yet taken by their clients (limit ",
                     2 * options_.max_clips, ", twice --max-clips)")));
    return reactor;
  }
  const int frames = request->frames_size();
  if (frames == 0) {
    finish(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "frames: empty clip"));
    return reactor;
  }
  if (frames > options_.max_clip_frames) {
    finish(grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("frames: ", frames, " frames, more than the limit of ",
                                     options_.max_clip_frames)));
    return reactor;
  }
  // The open (the skeletons' checks, joint maps, the network's conditioning:
  // ~1.5 ms for two Mixamo characters) runs on the opener thread, as a
  // stream's does: on this gRPC thread it would hold every stream's reads.
  opener_.Post([this, context, request, response, finish, frames, received] {
    StartClip(context, request, response, finish, frames, received);
  });
  return reactor;
}

void RetargeterService::StartClip(grpc::CallbackServerContext* context,
                                  const v1::RetargetClipRequest* request,
                                  v1::RetargetClipResponse* response, const ClipFinish& finish,
                                  int frames, Clock::time_point received) {
  if (context->IsCancelled()) {
    finish(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled"));
    return;
  }
  absl::StatusOr<Session> opened =
      OpenRetargetSession(*repository_, request->session(), "session", options_.max_joints);
  if (!opened.ok()) {
    finish(ToGrpc(opened.status()));
    return;
  }
  // The answer's size is known now (frames x target joints): refuse what gRPC
  // could not send before stepping a single frame.
  const int64_t answer_bytes =
      ClipResponseBytesBound(opened->opened, frames, opened->target.size());
  if (answer_bytes > options_.max_response_bytes) {
    finish(grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("the answer would be up to ", answer_bytes, " bytes (", frames, " frames x ",
                     opened->target.size(), " target joints), more than the limit of ",
                     options_.max_response_bytes,
                     " (--max-message-bytes): send the clip in shorter pieces")));
    return;
  }
  auto session = std::make_shared<Session>(*std::move(opened));
  // Decoding the frames and stepping them both run on the inference thread, in
  // slices of about kClipSliceBudget: work that grows with the request must not
  // hold a thread the streams need (the gRPC threads carry every stream's reads
  // and writes, the opener their opens), and a cancel or the drain is seen
  // between slices. The clip runs through the
  // stream path (Push = Prepare + a batch-of-one step), so it equals streaming the
  // frames; open streams' batches run between its slices.
  auto clip = std::make_shared<ClipProgress>();
  clip->source.fps = session->fps;
  *response->mutable_session() = session->opened;
  batcher_->PostSliced([this, context, finish, request, response, session, clip, frames, received] {
    if (context->IsCancelled()) {
      finish(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled"));
      return true;
    }
    const Clock::time_point slice_end = Clock::now() + kClipSliceBudget;
    int done = 0;  // frames decoded or stepped in this slice (at least one)
    auto slice_left = [&] { return done == 0 || Clock::now() < slice_end; };
    // Every frame is decoded and checked before the first is stepped, so a bad
    // frame anywhere costs no step.
    if (clip->decoded < frames) {
      for (; clip->decoded < frames && slice_left(); ++clip->decoded, ++done) {
        const int f = clip->decoded;
        const absl::Status converted =
            FrameFromProto(request->frames(f), session->source, &clip->source,
                           [f] { return absl::StrCat("frames[", f, "]"); },
                           kUnitQuaternionTolerance);
        if (!converted.ok()) {
          finish(ToGrpc(converted));
          return true;
        }
      }
      if (clip->decoded < frames) return false;
      metrics_->frames_in.fetch_add(frames);
      response->mutable_frames()->Reserve(frames);
    }
    for (; clip->stepped < frames && slice_left(); ++clip->stepped, ++done) {
      const int f = clip->stepped;
      absl::StatusOr<const Motion*> out = session->stream->Push(clip->source, f);
      if (!out.ok()) {
        finish(ToGrpc(out.status()));
        return true;
      }
      RetargetedFrameToProto(**out, 0, request->frames(f).index(),
                             request->frames(f).capture_time_us(), response->add_frames(),
                             &session->stream->target());
    }
    if (clip->stepped < frames) return false;
    const int64_t latency = MicrosSince(received);
    for (v1::RetargetedFrame& frame : *response->mutable_frames()) {
      frame.set_server_latency_us(latency);
    }
    metrics_->frames_out.fetch_add(frames);
    finish(grpc::Status::OK);
    return true;
  });
}

grpc::ServerUnaryReactor* RetargeterService::ListModels(grpc::CallbackServerContext* context,
                                                        const v1::ListModelsRequest* /*request*/,
                                                        v1::ListModelsResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  if (grpc::Status admitted = Admit(context);
      !admitted.ok() && admitted.error_code() == grpc::StatusCode::UNAUTHENTICATED) {
    reactor->Finish(admitted);
    return reactor;
  }
  response->set_models_dir_error(repository_->scan_error());
  for (const ModelInfo& model : repository_->List()) {
    v1::ModelInfo* info = response->add_models();
    info->set_name(model.name);
    for (const VersionInfo& version : model.versions) {
      v1::ModelVersion* out = info->add_versions();
      out->set_version(version.version);
      switch (version.state) {
        case VersionState::kLoading:
          out->set_state(v1::ModelVersion::LOADING);
          break;
        case VersionState::kReady:
          out->set_state(v1::ModelVersion::READY);
          break;
        case VersionState::kFailed:
          out->set_state(v1::ModelVersion::FAILED);
          break;
      }
      out->set_failure_reason(version.failure_reason);
      out->set_source_skeleton(version.source_skeleton);
      out->set_target_skeleton(version.target_skeleton);
      out->set_device(repository_->device_name());
      out->set_training_step(version.training_step);
      if (version.trust_region) {
        v1::TrainingBodies* bodies = out->mutable_training_bodies();
        for (int i = 0; i < kBodyRatioCount; ++i) {
          bodies->add_ratios(std::string(kBodyRatioNames[i]));
          bodies->add_min(version.trust_region->span.min[i]);
          bodies->add_max(version.trust_region->span.max[i]);
        }
        bodies->set_inside(version.trust_region->inside);
        bodies->set_beyond(version.trust_region->beyond);
      }
    }
  }
  reactor->Finish(grpc::Status::OK);
  return reactor;
}

}  // namespace retarget
