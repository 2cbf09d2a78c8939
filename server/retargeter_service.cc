#include "server/retargeter_service.h"

#include <deque>
#include <memory>
#include <utility>
#include <vector>

#include "absl/strings/str_cat.h"
#include "google/protobuf/arena.h"
#include "model/core/body_ratios.h"
#include "model/core/motion.h"
#include "model/nn/retarget_model.h"
#include "model/nn/stream_retargeter.h"
#include "proto/convert/proto_convert.h"
#include "server/metrics.h"
#include "server/model_repository.h"
#include "server/queue_policy.h"
#include "server/session.h"
#include "server/step_batcher.h"

namespace retarget {

using Clock = std::chrono::steady_clock;

namespace {

// How long one slice of a RetargetClip may hold the inference thread before
// the streams' waiting frames get their turn (at least one frame per slice).
constexpr std::chrono::microseconds kClipSliceBudget{2000};

// A stream's read arena: blocks of 16 to 64 KiB, so that filling it to
// kReadArenaBytes takes a few blocks, not one allocation per message.
google::protobuf::ArenaOptions ReadArenaOptions() {
  google::protobuf::ArenaOptions options;
  options.start_block_size = 16 << 10;
  options.max_block_size = 64 << 10;
  return options;
}

grpc::Status ToGrpc(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

// A RetargetClip between its slices: the frames decoded so far, then stepped.
struct ClipProgress {
  Motion source;
  int decoded = 0;
  int stepped = 0;
};

int64_t MicrosSince(Clock::time_point start) {
  return std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - start).count();
}

}  // namespace

// One live stream. Frames are read ahead of their steps into `waiting_` (up to
// kMaxWaitingFrames, then reading pauses and flow control holds the client),
// so the stream's turn sees how long its frames have waited: the overload
// policy (queue_policy.h) skips all but the newest when the oldest could not
// be answered by its deadline. One frame at a time is prepared, stepped and written
// (`busy_`); the next is taken when its answer's write is done. Errors found
// while reading (a bad frame, a second open) queue behind the frames before
// them, so those are answered first. Finish is only called while no step is in
// flight (the batcher holds the stream then and OnDone would delete it).
class StreamReactor final : public grpc::ServerBidiReactor<v1::StreamRequest, v1::StreamResponse> {
 public:
  StreamReactor(RetargeterService* service, grpc::CallbackServerContext* context)
      : service_(service), context_(context) {}

  // `admitted`: OK to start reading, else the call ends with it at once.
  void Begin(const grpc::Status& admitted) {
    if (!admitted.ok()) {
      End(admitted);
      return;
    }
    StartReading();
  }

  void OnReadDone(bool ok) override {
    {
      std::lock_guard<std::mutex> lock(mu_);
      reading_ = false;
      if (finished_) return;
      last_activity_ = Clock::now();
      // The client half-closed (or cancelled): what waits is answered, then OK.
      if (!ok) half_closed_ = true;
    }
    if (!ok) {
      Pump();
      return;
    }
    switch (request_->message_case()) {
      case v1::StreamRequest::kOpen:
        HandleOpen();
        return;
      case v1::StreamRequest::kFrame:
        Enqueue(ReadFrame());
        return;
      case v1::StreamRequest::kReset: {
        Waiting reset;
        reset.reset = true;
        if (session_.stream == nullptr) {
          reset.error = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                     "reset: sent before the open message");
        }
        Enqueue(std::move(reset));
        return;
      }
      default: {
        Waiting empty;
        empty.error = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                   "message: empty StreamRequest (set open, frame or reset)");
        Enqueue(std::move(empty));
        return;
      }
    }
  }

  void OnWriteDone(bool ok) override {
    if (!ok) {
      Fail(grpc::Status(grpc::StatusCode::CANCELLED, "write failed"));
      return;
    }
    const bool answered = response_.has_frame();
    if (answered) service_->metrics_->frames_out.fetch_add(1);
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (answered) {
        answer_time_ = UpdateAnswerTime(
            answer_time_,
            std::chrono::duration_cast<std::chrono::microseconds>(Clock::now() - submitted_));
      }
      writing_ = false;
      busy_ = false;
    }
    Pump();
  }

  void OnCancel() override { cancelled_ = true; }

  void OnDone() override {
    service_->Unregister(this);
    if (session_.model != nullptr) service_->batcher_->RemoveStream(session_.model.get());
    delete this;
  }

  // The sweeper's check: claims the finish of a stream idle in a read (nothing
  // of it waiting or in flight).
  bool ClaimIdle(Clock::time_point now, std::chrono::milliseconds timeout) {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_ || !reading_ || read_starting_ || busy_ || !waiting_.empty() ||
        now - last_activity_ < timeout) {
      return false;
    }
    finished_ = true;
    return true;
  }
  void FinishClaimed(const grpc::Status& status) { Finish(status); }

  // The sweeper's other check: claims the finish of a stream whose answer has
  // waited in a write for `timeout` (the client does not read). No step is in
  // flight during a write.
  bool ClaimStalled(Clock::time_point now, std::chrono::milliseconds timeout) {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_ || !writing_ || now - write_started_ < timeout) return false;
    finished_ = true;
    return true;
  }
  // The write waits on flow control and the status would queue behind it, so
  // the call is cancelled first (the write then fails; OnDone follows Finish).
  void CancelClaimed(const grpc::Status& status) {
    context_->TryCancel();
    Finish(status);
  }

 private:
  // Frames read but not yet stepped: a stream may be this far ahead of its
  // steps before reading pauses (the client's further frames then wait in
  // flow control, as every frame did before read-ahead). At 120 fps, 32
  // frames are 0.27 s; the skip policy keeps far fewer.
  static constexpr size_t kMaxWaitingFrames = 32;

  // A message read and waiting for its turn: a frame, a reset, or an error
  // found while reading (the call ends with it at its turn).
  struct Waiting {
    Motion motion;  // one frame on the session's source
    int64_t index = 0;
    int64_t capture_time_us = 0;
    Clock::time_point received;
    bool reset = false;
    grpc::Status error;
  };

  void StartReading() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      reading_ = true;
      read_starting_ = true;
      last_activity_ = Clock::now();
    }
    // No read is in flight here, so nothing points into the arena.
    if (read_arena_.SpaceUsed() > kReadArenaBytes) {
      read_arena_.Reset();
      request_ = google::protobuf::Arena::CreateMessage<v1::StreamRequest>(&read_arena_);
    }
    StartRead(request_);
    std::lock_guard<std::mutex> lock(mu_);
    read_starting_ = false;
  }

  // Only while busy_ (the response buffer is the pipeline's).
  void Write() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      writing_ = true;
      write_started_ = Clock::now();
    }
    StartWrite(&response_);
  }

  // Ends the call; only while not busy_ (nothing of it in the batcher).
  void End(const grpc::Status& status) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      finished_ = true;
    }
    Finish(status);
  }

  // The pipeline's own end: its step or write is over.
  void Fail(const grpc::Status& status) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      busy_ = false;
      writing_ = false;
    }
    End(status);
  }

  void HandleOpen() {
    if (session_.stream != nullptr) {
      Waiting again;
      again.error = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "open: session already open");
      Enqueue(std::move(again));
      return;
    }
    // On the opener thread, below the inference and gRPC threads' priority
    // (background_worker.h). Until Open starts the next read no read or write
    // of this call is in flight and nothing of it is in the batcher, so
    // neither the sweeper (it claims calls waiting in a read or a write) nor
    // OnDone (it follows Finish) can end it meanwhile; request_ stays as read.
    // Open's own last step must then be the one that can end it (its write).
    service_->opener_.Post([this] { Open(); });
  }

  // The open message in request_: the session, its answer, the first read.
  void Open() {
    absl::StatusOr<Session> session = OpenRetargetSession(*service_->repository_, request_->open(),
                                                          "open", service_->options_.max_joints);
    if (!session.ok()) {
      End(ToGrpc(session.status()));
      return;
    }
    session_ = *std::move(session);
    answer_deadline_ = AnswerDeadline(session_.queue_policy, session_.fps,
                                      service_->options_.answer_deadline_periods);
    session_.opened.set_answer_deadline_us(answer_deadline_.count());
    service_->batcher_->AddStream(session_.model.get());
    {
      std::lock_guard<std::mutex> lock(mu_);
      busy_ = true;  // the SessionOpened write goes first
    }
    response_.Clear();
    *response_.mutable_opened() = session_.opened;
    // The read first and the write last: this runs outside any reaction, so
    // once the write is started it may fail, finish the call and delete the
    // reactor (the chaos test's cancelled clients did) before a later line
    // ran. A read done meanwhile cannot end it: Pump waits while busy_.
    StartReading();
    Write();
  }

  // The frame just read, decoded on this (gRPC) thread.
  Waiting ReadFrame() {
    Waiting waiting;
    waiting.received = Clock::now();
    if (session_.stream == nullptr) {
      waiting.error = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                   "frame: sent before the open message");
      return waiting;
    }
    service_->metrics_->frames_in.fetch_add(1);
    const v1::Frame& frame = request_->frame();
    waiting.index = frame.index();
    waiting.capture_time_us = frame.capture_time_us();
    waiting.motion = SpareMotion();
    waiting.motion.fps = session_.fps;
    waiting.error = ToGrpc(FrameFromProto(
        frame, session_.source, &waiting.motion,
        [&frame] { return absl::StrCat("frame[index ", frame.index(), "]"); },
        kUnitQuaternionTolerance));
    return waiting;
  }

  // An empty Motion (no frames), with the storage of a frame already prepared
  // when there is one: a stream reads frames without allocating for each.
  Motion SpareMotion() {
    Motion motion;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (spare_motions_.empty()) return motion;
      motion = std::move(spare_motions_.back());
      spare_motions_.pop_back();
    }
    motion.translations.clear();
    motion.rotations.clear();
    motion.scales.clear();
    return motion;
  }
  void KeepSpare(Motion motion) {
    std::lock_guard<std::mutex> lock(mu_);
    if (spare_motions_.size() < kMaxWaitingFrames) spare_motions_.push_back(std::move(motion));
  }

  // Queues what was read, reads on unless the queue is full or the call will
  // end at `waiting`'s error, and lets the stream take its turn.
  void Enqueue(Waiting waiting) {
    const bool ends = !waiting.error.ok();
    bool read_more = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      waiting_.push_back(std::move(waiting));
      read_more = !ends && !ending_ && waiting_.size() < kMaxWaitingFrames;
      read_paused_ = !read_more && !ends && !ending_;
      ending_ = ending_ || ends;
    }
    if (read_more) StartReading();
    Pump();
  }

  // The stream's turn, when nothing of it is in flight: skips per the policy,
  // then prepares and submits the next frame (or applies a reset, or ends).
  void Pump() {
    for (;;) {
      std::vector<Waiting> skip;
      Waiting next;
      bool took = false;  // this call holds busy_ now
      bool resume_reading = false;
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (finished_ || busy_) return;
        if (waiting_.empty() && !half_closed_ && !cancelled_) return;
        if (!waiting_.empty() && !cancelled_) {
          busy_ = took = true;
          // The frames up to a reset or an error (those are never skipped over).
          size_t frames = 0;
          while (frames < waiting_.size() && !waiting_[frames].reset &&
                 waiting_[frames].error.ok()) {
            ++frames;
          }
          const size_t skips = FramesToSkip(frames, waiting_.front().received, Clock::now(),
                                            answer_deadline_, answer_time_);
          for (size_t i = 0; i < skips; ++i) {
            skip.push_back(std::move(waiting_.front()));
            waiting_.pop_front();
          }
          next = std::move(waiting_.front());
          waiting_.pop_front();
          if (read_paused_ && waiting_.size() < kMaxWaitingFrames) {
            read_paused_ = false;
            resume_reading = true;
          }
        }
      }
      if (!took) {  // nothing waits: half-closed (answered all) or cancelled
        End(cancelled_ ? grpc::Status(grpc::StatusCode::CANCELLED, "cancelled")
                       : grpc::Status::OK);
        return;
      }
      if (resume_reading) StartReading();
      // Features on this (gRPC) thread, so the inference thread only steps;
      // a frame that cannot be prepared ends the call naming it. Prepared, the
      // features hold what the step needs: the frame's storage is kept for the
      // next read.
      const auto prepare = [this](Waiting& w) {
        const absl::Status prepared = session_.stream->Prepare(w.motion, 0);
        KeepSpare(std::move(w.motion));
        if (!prepared.ok()) Fail(ToGrpc(prepared));
        return prepared.ok();
      };
      for (Waiting& w : skip) {
        if (!prepare(w)) return;
        session_.stream->SkipPending().IgnoreError();  // just prepared
        skipped_.push_back(w.index);
        service_->metrics_->frames_skipped.fetch_add(1);
      }
      if (!next.error.ok()) {
        Fail(next.error);
        return;
      }
      if (next.reset) {
        session_.stream->Reset();
        std::lock_guard<std::mutex> lock(mu_);
        busy_ = false;
        continue;
      }
      if (!prepare(next)) return;
      // The stream is the batcher's until the step completes.
      input_index_ = next.index;
      capture_time_us_ = next.capture_time_us;
      received_ = next.received;
      submitted_ = Clock::now();
      service_->batcher_->Submit(session_.stream.get(),
                                 [this](absl::Status status) { OnStepped(status); });
      return;
    }
  }

  // On the inference thread.
  void OnStepped(const absl::Status& status) {
    if (cancelled_) {
      Fail(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled"));
      return;
    }
    if (!status.ok()) {
      Fail(ToGrpc(status));
      return;
    }
    // Into the previous answer's message (not response_.Clear(), which frees
    // the frame of the oneof): its rotations are reused.
    v1::RetargetedFrame* out = response_.mutable_frame();
    RetargetedFrameToProto(session_.stream->output(), 0, input_index_, capture_time_us_, out);
    out->set_server_latency_us(MicrosSince(received_));
    for (int64_t index : skipped_) out->add_skipped_input_indices(index);
    skipped_.clear();
    Write();
  }

  RetargeterService* const service_;
  grpc::CallbackServerContext* const context_;
  // Requests are parsed on an arena: each parse of a frame replaces the
  // request's oneof member, which off an arena frees the frame and its
  // rotation messages and allocates them again (~150 allocations a frame for
  // a 74-joint character); on the arena they are left behind and the arena is
  // reset once it holds kReadArenaBytes (every ~15 such frames).
  static constexpr size_t kReadArenaBytes = 64 << 10;
  google::protobuf::Arena read_arena_{ReadArenaOptions()};
  v1::StreamRequest* request_ =
      google::protobuf::Arena::CreateMessage<v1::StreamRequest>(&read_arena_);
  v1::StreamResponse response_;
  Session session_;
  std::chrono::microseconds answer_deadline_{0};  // 0: never skip
  Clock::time_point submitted_;  // the pipeline's frame went to the batcher

  // The frame in the pipeline (owned by whoever holds busy_).
  Clock::time_point received_;
  int64_t input_index_ = 0;
  int64_t capture_time_us_ = 0;
  std::vector<int64_t> skipped_;  // since the last answer
  std::atomic<bool> cancelled_{false};

  std::mutex mu_;
  std::deque<Waiting> waiting_;  // guarded by mu_
  std::vector<Motion> spare_motions_;  // storage of frames already prepared, guarded by mu_
  // Submit to answer written, recently (UpdateAnswerTime), guarded by mu_.
  std::chrono::microseconds answer_time_{0};
  bool busy_ = false;         // a frame (or the open) is being prepared, stepped or written
  bool half_closed_ = false;  // the client sends no more
  bool ending_ = false;       // an error waits in waiting_: read no more
  bool read_paused_ = false;  // waiting_ was full: no read outstanding
  bool finished_ = false;
  bool reading_ = false;
  bool read_starting_ = false;
  bool writing_ = false;
  Clock::time_point last_activity_ = Clock::now();
  Clock::time_point write_started_;
};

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
  if (!options_.token.empty()) {
    const auto& metadata = context->client_metadata();
    auto it = metadata.find("authorization");
    const std::string expected = "Bearer " + options_.token;
    // Constant time in the token's content: a wrong guess takes as long
    // whichever byte is wrong (only the length may differ in timing).
    bool same = it != metadata.end() && it->second.size() == expected.size();
    if (same) {
      unsigned char diff = 0;
      for (size_t i = 0; i < expected.size(); ++i) {
        diff |= static_cast<unsigned char>(it->second.data()[i] ^ expected[i]);
      }
      same = diff == 0;
    }
    if (!same) {
      return grpc::Status(grpc::StatusCode::UNAUTHENTICATED,
                          "authorization: missing or wrong bearer token");
    }
  }
  if (!accepting_) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "server is shutting down");
  return grpc::Status::OK;
}

void RetargeterService::Register(StreamReactor* reactor) {
  std::lock_guard<std::mutex> lock(mu_);
  reactors_.insert(reactor);
}

void RetargeterService::Unregister(StreamReactor* reactor) {
  {
    // Under mu_, so WaitForStreams cannot miss the wake-up.
    std::lock_guard<std::mutex> lock(mu_);
    reactors_.erase(reactor);
    open_streams_.fetch_sub(1);
  }
  metrics_->open_streams.fetch_sub(1);
  cv_.notify_all();
}

void RetargeterService::SweepIdle() {
  std::vector<StreamReactor*> idle, stalled;
  {
    const Clock::time_point now = Clock::now();
    std::lock_guard<std::mutex> lock(mu_);
    for (StreamReactor* reactor : reactors_) {
      if (reactor->ClaimIdle(now, options_.idle_timeout)) {
        idle.push_back(reactor);
      } else if (reactor->ClaimStalled(now, options_.write_timeout)) {
        stalled.push_back(reactor);
      }
    }
  }
  // A claimed reactor cannot reach OnDone before its Finish, so it is alive.
  for (StreamReactor* reactor : idle) {
    reactor->FinishClaimed(grpc::Status(
        grpc::StatusCode::DEADLINE_EXCEEDED,
        absl::StrCat("stream idle for more than ", options_.idle_timeout.count(), " ms")));
  }
  for (StreamReactor* reactor : stalled) {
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

grpc::ServerBidiReactor<v1::StreamRequest, v1::StreamResponse>* RetargeterService::Stream(
    grpc::CallbackServerContext* context) {
  auto* reactor = new StreamReactor(this, context);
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

grpc::ServerUnaryReactor* RetargeterService::RetargetClip(grpc::CallbackServerContext* context,
                                                          const v1::RetargetClipRequest* request,
                                                          v1::RetargetClipResponse* response) {
  grpc::ServerUnaryReactor* reactor = context->DefaultReactor();
  const Clock::time_point received = Clock::now();
  if (grpc::Status admitted = Admit(context); !admitted.ok()) {
    reactor->Finish(admitted);
    return reactor;
  }
  // From here on the clip is open work (Shutdown's drain waits for it) until
  // `finish` has run, exactly once, on every path.
  const int clips = open_clips_.fetch_add(1) + 1;
  const ClipFinish finish = [this, reactor](const grpc::Status& status) {
    reactor->Finish(status);
    ClipDone();
  };
  if (clips > options_.max_clips) {
    finish(grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("too many clips in progress (limit ", options_.max_clips, ", --max-clips)")));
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
                             request->frames(f).capture_time_us(), response->add_frames());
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
