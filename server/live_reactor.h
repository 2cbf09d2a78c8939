// The reactor of a live call: a Stream (one performer) or a StreamStage (a
// stage's performers, every performer's frame of a tick in one message), the
// difference being the Wire (server/live_wire.h). One reactor per call owns
// its sessions and deletes itself in OnDone; nothing blocks in a reaction:
// frames go to the StepBatcher's inference thread, whose completion starts
// the write.
//
// Messages are read ahead of their steps into `waiting_` (up to
// kMaxWaitingFrames, then reading pauses and flow control holds the client),
// so the call's turn sees how long its frames have waited: the overload
// policy (queue_policy.h) skips all but the newest when the oldest could not
// be answered by its deadline (a stage skips whole ticks), and holds a late
// newest frame of a client that sends ahead for its successor, a grpc::Alarm
// stepping it when none comes within a period. One message at a
// time is prepared, stepped (a stage's performers in the same batch) and
// written (`busy_`); the next is taken when its answer's write is done. Errors
// found while reading (a bad frame, a second open) queue behind the messages
// before them, so those are answered first. Finish is only called while no
// step is in flight (the batcher holds the streams then and OnDone would
// delete them); the reactor is deleted by the last of OnDone and a pending
// alarm's callback. Only server/retargeter_service.cc includes this.
#pragma once

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdint>
#include <deque>
#include <mutex>
#include <utility>
#include <vector>

#include <grpc/support/time.h>
#include <grpcpp/alarm.h>
#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "google/protobuf/arena.h"
#include "model/core/motion.h"
#include "model/nn/stream_retargeter.h"
#include "proto/convert/proto_convert.h"
#include "server/arrival_estimate.h"
#include "server/live_call.h"
#include "server/live_wire.h"
#include "server/metrics.h"
#include "server/queue_policy.h"
#include "server/retargeter_service.h"
#include "server/session.h"
#include "server/step_batcher.h"

namespace retarget {

namespace live_internal {

inline grpc::Status ToGrpc(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

inline int64_t MicrosSince(std::chrono::steady_clock::time_point start) {
  return std::chrono::duration_cast<std::chrono::microseconds>(std::chrono::steady_clock::now() -
                                                               start)
      .count();
}

// A call's read arena: blocks of 16 to 64 KiB, so that filling it to
// kReadArenaBytes takes a few blocks, not one allocation per message.
inline google::protobuf::ArenaOptions ReadArenaOptions() {
  google::protobuf::ArenaOptions options;
  options.start_block_size = 16 << 10;
  options.max_block_size = 64 << 10;
  return options;
}

}  // namespace live_internal

template <typename Wire>
class LiveReactor final
    : public grpc::ServerBidiReactor<typename Wire::Request, typename Wire::Response>,
      public LiveCall {
 public:
  using Request = typename Wire::Request;
  using Response = typename Wire::Response;

  LiveReactor(RetargeterService* service, grpc::CallbackServerContext* context)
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
    const LiveMessage kind = ok ? LiveMessageOf(*request_) : LiveMessage::kEmpty;
    // A reset of sessions already at their start (nothing read since the open
    // or the last reset) changes nothing: it is not stepped and is not
    // activity, so a flood of resets costs the server little and does not keep
    // an idle stream open.
    const bool needless_reset = kind == LiveMessage::kReset && at_start_;
    if (kind == LiveMessage::kFrame) at_start_ = false;
    if (kind == LiveMessage::kReset) at_start_ = true;
    {
      std::lock_guard<std::mutex> lock(mu_);
      reading_ = false;
      if (finished_) return;
      keep_idle_clock_ = needless_reset;
      if (!needless_reset) last_activity_ = Clock::now();
      // The client half-closed (or cancelled): what waits is answered, then OK.
      if (!ok) half_closed_ = true;
    }
    if (!ok) {
      Pump();
      return;
    }
    switch (LiveMessageOf(*request_)) {
      case LiveMessage::kOpen:
        HandleOpen();
        return;
      case LiveMessage::kFrame:
        Enqueue(ReadFrame());
        return;
      case LiveMessage::kReset: {
        Waiting reset;
        reset.reset = true;
        reset.needless = needless_reset;
        if (sessions_.empty()) {
          reset.error = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                     "reset: sent before the open message");
        }
        Enqueue(std::move(reset));
        return;
      }
      case LiveMessage::kEmpty: {
        Waiting empty;
        empty.error = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, Wire::kEmptyMessage);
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
    const int answered = Wire::Answers(response_);
    if (answered > 0) service_->metrics_->frames_out.fetch_add(answered);
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (answered > 0) {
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
    service_->Unregister(this);  // its streams were given back by FinishWith
    for (const Session& session : sessions_) service_->batcher_->RemoveStream(session.model.get());
    // A pending hold alarm runs its callback (cancelled) soon; unset, no-op.
    hold_alarm_.Cancel();
    Release();
  }

  bool ClaimIdle(Clock::time_point now, std::chrono::milliseconds timeout) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_ || !reading_ || read_starting_ || busy_ || !waiting_.empty() ||
        now - last_activity_ < timeout) {
      return false;
    }
    finished_ = true;
    return true;
  }
  void FinishClaimed(const grpc::Status& status) override { FinishWith(status); }

  // No step is in flight during a write.
  bool ClaimStalled(Clock::time_point now, std::chrono::milliseconds timeout) override {
    std::lock_guard<std::mutex> lock(mu_);
    if (finished_ || !writing_ || now - write_started_ < timeout) return false;
    finished_ = true;
    return true;
  }
  // The write waits on flow control and the status would queue behind it, so
  // the call is cancelled first (the write then fails; OnDone follows Finish).
  void CancelClaimed(const grpc::Status& status) override {
    context_->TryCancel();
    FinishWith(status);
  }

 private:
  // Every Finish of the call, run once (End and the sweeper's claims each
  // own it through finished_): the streams of --max-streams it holds are
  // given back before its status goes out, so a client that read the status
  // may open another call at once.
  void FinishWith(const grpc::Status& status) {
    service_->FreeStreams(1 + reserved_performers_);
    this->Finish(status);
  }

  // The reactor's own reference and a pending hold alarm's: the last deletes it.
  void Release() {
    if (references_.fetch_sub(1) == 1) delete this;
  }

  // Messages read but not yet stepped: a call may be this far ahead of its
  // steps before reading pauses (the client's further messages then wait in
  // flow control). At 120 fps, 32 frames are 0.27 s; the skip policy keeps
  // far fewer.
  static constexpr size_t kMaxWaitingFrames = 32;

  // One performer's frame of a message.
  struct PerformerFrame {
    Motion motion;  // one frame on the performer's source
    int64_t index = 0;
    int64_t capture_time_us = 0;
  };
  using Frames = std::vector<PerformerFrame>;  // one per performer, in order

  // A message read and waiting for its turn: a frame per performer, a reset,
  // or an error found while reading (the call ends with it at its turn).
  struct Waiting {
    Frames frames;
    Clock::time_point received;
    // When it arrived, for the overload policy: the read less the wait before
    // it, estimated from the capture times (arrival_estimate.h).
    Clock::time_point arrived;
    bool reset = false;
    bool needless = false;  // a reset of sessions already at their start
    grpc::Status error;
  };

  // The frame of a performer in the pipeline: what its answer echoes.
  struct Stepping {
    int64_t index = 0;
    int64_t capture_time_us = 0;
  };

  void StartReading() {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      reading_ = true;
      read_starting_ = true;
      if (!keep_idle_clock_) last_activity_ = Clock::now();
      keep_idle_clock_ = false;
    }
    // No read is in flight here, so nothing points into the arena.
    if (read_arena_.SpaceUsed() > kReadArenaBytes) {
      read_arena_.Reset();
      request_ = google::protobuf::Arena::CreateMessage<Request>(&read_arena_);
    }
    this->StartRead(request_);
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
    this->StartWrite(&response_);
  }

  // Ends the call; only while not busy_ (nothing of it in the batcher).
  void End(const grpc::Status& status) {
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      finished_ = true;
    }
    FinishWith(status);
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
    if (!sessions_.empty()) {
      Waiting again;
      again.error = grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                                 absl::StrCat("open: ", Wire::kOpened, " already open"));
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

  // The open message in request_: the sessions, their answer, the first read.
  void Open() {
    const ServiceOptions& options = service_->options_;
    // A call cancelled (or past its deadline) while its open waited for the
    // opener thread: its open is not done.
    if (context_->IsCancelled()) {
      End(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled before its open ran"));
      return;
    }
    // Each performer beyond the first takes one more of --max-streams,
    // reserved before any of them is opened: a stage that cannot have its
    // places costs no opens (FinishWith gives the reservation back).
    const int performers = Wire::Performers(*request_);
    const int more = performers - 1;
    if (more > 0 && performers <= options.max_streams && !service_->ReserveStreams(more)) {
      End(grpc::Status(
          grpc::StatusCode::RESOURCE_EXHAUSTED,
          absl::StrCat("too many open streams (limit ", options.max_streams, "): the stage's ",
                       performers, " performers are one stream each")));
      return;
    }
    if (more > 0 && performers <= options.max_streams) reserved_performers_ = more;
    absl::StatusOr<std::vector<Session>> sessions =
        Wire::Open(*service_->repository_, *request_, options.max_joints, options.max_streams);
    if (!sessions.ok()) {
      End(live_internal::ToGrpc(sessions.status()));
      return;
    }
    sessions_ = *std::move(sessions);
    answer_deadline_ = AnswerDeadline(sessions_.front().queue_policy, sessions_.front().fps,
                                      options.answer_deadline_periods);
    // A frame looks at most one deadline older than its read: one a wrong
    // client clock calls late is still answered when it is the newest, or
    // held once and replaced by the next (PlanTurn).
    arrival_ = ArrivalEstimate(answer_deadline_);
    if (sessions_.front().fps > 0.0) {
      frame_period_ = std::chrono::microseconds(std::llround(1e6 / sessions_.front().fps));
    }
    for (Session& session : sessions_) {
      session.opened.set_answer_deadline_us(answer_deadline_.count());
      service_->batcher_->AddStream(session.model.get());
      streams_.push_back(session.stream.get());
    }
    stepping_.resize(sessions_.size());
    skipped_.resize(sessions_.size());
    {
      std::lock_guard<std::mutex> lock(mu_);
      busy_ = true;  // the opened answer's write goes first
    }
    response_.Clear();
    Wire::SetOpened(sessions_, &response_);
    // The read first and the write last: this runs outside any reaction, so
    // once the write is started it may fail, finish the call and delete the
    // reactor (the chaos test's cancelled clients did) before a later line
    // ran. A read done meanwhile cannot end it: Pump waits while busy_.
    StartReading();
    Write();
  }

  // The frame message just read, decoded on this (gRPC) thread.
  Waiting ReadFrame() {
    Waiting waiting;
    waiting.received = waiting.arrived = Clock::now();
    if (sessions_.empty()) {
      waiting.error =
          grpc::Status(grpc::StatusCode::INVALID_ARGUMENT, "frame: sent before the open message");
      return waiting;
    }
    const int performers = static_cast<int>(sessions_.size());
    const int frames = Wire::Frames(*request_);
    if (frames != performers) {
      waiting.error = grpc::Status(
          grpc::StatusCode::INVALID_ARGUMENT,
          absl::StrCat("frame.performers: ", frames, " frames, the stage has ", performers,
                       " performers (one frame each, in the open's order)"));
      return waiting;
    }
    service_->metrics_->frames_in.fetch_add(frames);
    waiting.frames = SpareFrames();
    for (int p = 0; p < performers; ++p) {
      const v1::Frame& frame = Wire::FrameAt(*request_, p);
      PerformerFrame& into = waiting.frames[p];
      into.index = frame.index();
      into.capture_time_us = frame.capture_time_us();
      into.motion.fps = sessions_[p].fps;
      waiting.error = live_internal::ToGrpc(FrameFromProto(
          frame, sessions_[p].source, &into.motion,
          [&frame, p] { return Wire::FrameField(frame, p); }, kUnitQuaternionTolerance));
      if (!waiting.error.ok()) break;
    }
    // A stage's performers are captured at one tick: the first one's time.
    if (waiting.error.ok()) {
      waiting.arrived =
          arrival_.Arrived(waiting.received, Wire::FrameAt(*request_, 0).capture_time_us());
    }
    return waiting;
  }

  // A frame per performer with no frames in their motions, in the storage of
  // a message already prepared when there is one: a call reads messages
  // without allocating for each.
  Frames SpareFrames() {
    Frames frames;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!spare_frames_.empty()) {
        frames = std::move(spare_frames_.back());
        spare_frames_.pop_back();
      }
    }
    frames.resize(sessions_.size());
    for (PerformerFrame& frame : frames) {
      frame.motion.translations.clear();
      frame.motion.rotations.clear();
      frame.motion.scales.clear();
    }
    return frames;
  }
  void KeepSpare(Frames frames) {
    std::lock_guard<std::mutex> lock(mu_);
    if (spare_frames_.size() < kMaxWaitingFrames) spare_frames_.push_back(std::move(frames));
  }

  // Queues what was read, reads on unless the queue is full or the call will
  // end at `waiting`'s error, and lets the call take its turn.
  void Enqueue(Waiting waiting) {
    const bool ends = !waiting.error.ok();
    bool read_more = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (finished_) return;
      // A frame read before the answer to the one before it was started: the
      // client does not wait for answers (a client that does never sends
      // before the write, so never looks like this).
      if (!waiting.frames.empty() && (!waiting_.empty() || (busy_ && !writing_))) {
        sends_ahead_ = true;
      }
      waiting_.push_back(std::move(waiting));
      read_more = !ends && !ending_ && waiting_.size() < kMaxWaitingFrames;
      read_paused_ = !read_more && !ends && !ending_;
      ending_ = ending_ || ends;
    }
    if (read_more) StartReading();
    Pump();
  }

  // Features of every performer's frame of `w` on this (gRPC) thread, so the
  // inference thread only steps; `skip`: the message is skipped instead
  // (SkipPending) and named in the next answers. Prepared, the features hold
  // what the step needs: the frames' storage is kept for the next read. A frame
  // that cannot be prepared ends the call naming it (false).
  bool PrepareFrames(Waiting& w, bool skip) {
    absl::Status status;
    for (size_t p = 0; p < sessions_.size() && status.ok(); ++p) {
      const PerformerFrame& frame = w.frames[p];
      RetargetStream& stream = *sessions_[p].stream;
      status = stream.Prepare(frame.motion, 0);
      if (!status.ok()) break;
      if (skip) {
        stream.SkipPending().IgnoreError();  // just prepared
        skipped_[p].push_back(frame.index);
      } else {
        stepping_[p] = Stepping{frame.index, frame.capture_time_us};
      }
    }
    KeepSpare(std::move(w.frames));
    if (!status.ok()) {
      Fail(live_internal::ToGrpc(status));
      return false;
    }
    if (skip) service_->metrics_->frames_skipped.fetch_add(sessions_.size());
    return true;
  }

  // The call's turn, when nothing of it is in flight: skips per the policy,
  // then prepares and submits the next message (or applies a reset, or ends).
  void Pump() {
    for (;;) {
      std::vector<Waiting> skip;
      Waiting next;
      bool took = false;  // this call holds busy_ now
      bool hold = false;  // the newest waits for its successor; nothing is stepped
      bool resume_reading = false;
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (finished_ || busy_) return;
        if (waiting_.empty() && !half_closed_ && !cancelled_) return;
        if (!waiting_.empty() && !cancelled_) {
          // The messages up to a reset or an error (those are never skipped over).
          size_t frames = 0;
          while (frames < waiting_.size() && !waiting_[frames].reset &&
                 waiting_[frames].error.ok()) {
            ++frames;
          }
          // Only frames follow, and more may come.
          const bool open_ended = frames == waiting_.size() && !half_closed_;
          // The held frame waits on while nothing came after it.
          if (holding_ && !hold_expired_ && open_ended && frames == 1) return;
          busy_ = took = true;
          const TurnPlan plan =
              frames == 0 ? TurnPlan{}
                          : PlanTurn(frames, waiting_.front().arrived, waiting_[frames - 1].arrived,
                                     Clock::now(), answer_deadline_, answer_time_,
                                     sends_ahead_ && open_ended && !holding_ && !alarm_set_ &&
                                         frame_period_.count() > 0);
          for (size_t i = 0; i < plan.skip; ++i) {
            skip.push_back(std::move(waiting_.front()));
            waiting_.pop_front();
          }
          hold = plan.hold;
          if (hold) {
            holding_ = alarm_set_ = true;
          } else {
            holding_ = hold_expired_ = false;
            next = std::move(waiting_.front());
            waiting_.pop_front();
          }
          if (read_paused_ && waiting_.size() < kMaxWaitingFrames) {
            read_paused_ = false;
            resume_reading = true;
          }
        }
      }
      if (!took) {  // nothing waits: half-closed (answered all) or cancelled
        End(cancelled_ ? grpc::Status(grpc::StatusCode::CANCELLED, "cancelled") : grpc::Status::OK);
        return;
      }
      if (resume_reading) StartReading();
      for (Waiting& w : skip) {
        if (!PrepareFrames(w, /*skip=*/true)) return;
      }
      if (hold) {
        service_->metrics_->frames_held.fetch_add(sessions_.size());
        references_.fetch_add(1);  // the alarm's, released by its callback
        hold_alarm_.Set(gpr_time_add(gpr_now(GPR_CLOCK_MONOTONIC),
                                     gpr_time_from_micros(frame_period_.count(), GPR_TIMESPAN)),
                        [this](bool fired) { OnHoldAlarm(fired); });
        std::lock_guard<std::mutex> lock(mu_);
        busy_ = false;
        continue;  // what came meanwhile takes its turn
      }
      if (!next.error.ok()) {
        Fail(next.error);
        return;
      }
      if (next.reset) {
        if (!next.needless) {
          for (Session& session : sessions_) session.stream->Reset();
        }
        std::lock_guard<std::mutex> lock(mu_);
        busy_ = false;
        continue;
      }
      if (!PrepareFrames(next, /*skip=*/false)) return;
      // The streams are the batcher's until their steps complete; the last
      // completion may write the answer, end the call and delete this reactor
      // while the loop below is still in the batcher's Submit, so after it
      // the loop reads only its locals.
      received_ = next.received;
      submitted_ = Clock::now();
      StepBatcher* const batcher = service_->batcher_;
      RetargetStream* const* const streams = streams_.data();
      const size_t count = streams_.size();
      steps_left_.store(static_cast<int>(count));
      for (size_t p = 0; p < count; ++p) {
        batcher->Submit(streams[p], [this](absl::Status status) { OnPerformerStepped(status); });
      }
      return;
    }
  }

  // On gRPC's executor: a period after a hold (`fired`) or cancelled by
  // OnDone. Steps the held frame if nothing replaced it meanwhile.
  void OnHoldAlarm(bool fired) {
    if (fired) {
      {
        std::lock_guard<std::mutex> lock(mu_);
        if (holding_) hold_expired_ = true;
      }
      Pump();  // returns at once once the call is finished
    }
    {
      std::lock_guard<std::mutex> lock(mu_);
      alarm_set_ = false;
    }
    Release();
  }

  // On the inference thread: one performer's step is done; the last one's
  // completion answers the message (with the first error, if any).
  void OnPerformerStepped(const absl::Status& status) {
    if (!status.ok()) {
      std::lock_guard<std::mutex> lock(mu_);
      if (step_error_.ok()) step_error_ = status;
    }
    if (steps_left_.fetch_sub(1) != 1) return;
    absl::Status error;
    {
      std::lock_guard<std::mutex> lock(mu_);
      std::swap(error, step_error_);
    }
    OnStepped(error);
  }

  void OnStepped(const absl::Status& status) {
    if (cancelled_) {
      Fail(grpc::Status(grpc::StatusCode::CANCELLED, "cancelled"));
      return;
    }
    if (!status.ok()) {
      Fail(live_internal::ToGrpc(status));
      return;
    }
    const int performers = static_cast<int>(sessions_.size());
    const int64_t latency = live_internal::MicrosSince(received_);
    for (int p = 0; p < performers; ++p) {
      // Into the previous answer's message (not response_.Clear(), which frees
      // the frame of the oneof): its rotations are reused.
      v1::RetargetedFrame* out = Wire::AnswerAt(&response_, p, performers);
      RetargetedFrameToProto(sessions_[p].stream->output(), 0, stepping_[p].index,
                             stepping_[p].capture_time_us, out, &sessions_[p].stream->target());
      out->set_server_latency_us(latency);
      for (int64_t index : skipped_[p]) out->add_skipped_input_indices(index);
      skipped_[p].clear();
    }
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
  google::protobuf::Arena read_arena_{live_internal::ReadArenaOptions()};
  Request* request_ = google::protobuf::Arena::CreateMessage<Request>(&read_arena_);
  Response response_;
  // One per performer, set by Open (before the first read of a frame).
  std::vector<Session> sessions_;
  std::vector<RetargetStream*> streams_;          // sessions_[p].stream
  int reserved_performers_ = 0;                   // --max-streams slots beyond the call's own
  std::chrono::microseconds answer_deadline_{0};  // 0: never skip
  ArrivalEstimate arrival_{answer_deadline_};     // frames' arrivals; only ReadFrame's
  Clock::time_point submitted_;                   // the pipeline's message went to the batcher
  std::chrono::microseconds frame_period_{0};     // 1 / fps; 0: never hold
  grpc::Alarm hold_alarm_;                        // Set only while !alarm_set_
  std::atomic<int> references_{1};                // see Release

  // The message in the pipeline (owned by whoever holds busy_).
  Clock::time_point received_;
  std::vector<Stepping> stepping_;             // per performer
  std::vector<std::vector<int64_t>> skipped_;  // per performer, since its last answer
  std::atomic<int> steps_left_{0};             // performers whose step has not completed
  absl::Status step_error_;                    // the first failed step's, guarded by mu_
  std::atomic<bool> cancelled_{false};

  std::mutex mu_;
  std::deque<Waiting> waiting_;       // guarded by mu_
  std::vector<Frames> spare_frames_;  // storage of messages already prepared, guarded by mu_
  // Submit to answer written, recently (UpdateAnswerTime), guarded by mu_.
  std::chrono::microseconds answer_time_{0};
  bool busy_ = false;         // a message (or the open) is being prepared, stepped or written
  bool sends_ahead_ = false;  // the client sent a frame before the last one's answer
  bool holding_ = false;      // waiting_'s newest frame is held for its successor
  bool hold_expired_ = false;  // the hold's period passed: step the held frame
  bool alarm_set_ = false;     // hold_alarm_'s callback has not run yet
  bool half_closed_ = false;  // the client sends no more
  bool ending_ = false;       // an error waits in waiting_: read no more
  bool read_paused_ = false;  // waiting_ was full: no read outstanding
  bool finished_ = false;
  bool reading_ = false;
  bool read_starting_ = false;
  bool writing_ = false;
  Clock::time_point last_activity_ = Clock::now();
  // Read order only (the gRPC read callbacks): whether the sessions are at
  // their start, nothing read since the open or the last reset.
  bool at_start_ = true;
  bool keep_idle_clock_ = false;  // the next read does not restart the idle clock
  Clock::time_point write_started_;
};

}  // namespace retarget
