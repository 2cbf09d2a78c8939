#include "client/load_generator.h"

#include <algorithm>
#include <chrono>
#include <functional>
#include <memory>
#include <queue>
#include <utility>
#include <vector>

#include <grpcpp/grpcpp.h>

#include "absl/strings/str_cat.h"
#include "client/stream_recorder.h"
#include "proto/convert/proto_convert.h"

namespace retarget {
namespace {

enum class Op { kStart, kWrite, kRead, kFinish };

class CallBase;
struct Tag {
  CallBase* call;
  Op op;
};

// What a call's events change beyond the call: the frames coming due, the
// calls still running.
struct Loop;

// One call's state; every field is touched by the event-loop thread only.
class CallBase {
 public:
  virtual ~CallBase() = default;
  virtual void Start(grpc::CompletionQueue* queue) = 0;
  virtual void Handle(Op op, bool ok, Loop* loop) = 0;
  // Its next frame's capture time has come.
  virtual void Due(Loop* loop) = 0;

  Tag start{this, Op::kStart}, write{this, Op::kWrite}, read{this, Op::kRead},
      finish{this, Op::kFinish};
};

using Due = std::pair<SteadyClock::time_point, CallBase*>;

struct Loop {
  // When each opened call's next frame comes due, earliest first.
  std::priority_queue<Due, std::vector<Due>, std::greater<Due>> timers;
  int live = 0;
};

// The Stream RPC: one performer a call.
struct StreamCallWire {
  using Request = v1::StreamRequest;
  using Response = v1::StreamResponse;
  static constexpr const char* kRpc = "Stream";

  static Request Open(const v1::OpenSession& open, int /*performers*/) {
    Request request;
    *request.mutable_open() = open;
    return request;
  }
  static std::unique_ptr<grpc::ClientAsyncReaderWriter<Request, Response>> Prepare(
      const RetargetClient& client, grpc::ClientContext* context, grpc::CompletionQueue* queue,
      double timeout_s) {
    return client.PrepareAsyncStream(context, queue, timeout_s);
  }
  static Request Frame(const Motion& motion, int frame, int64_t capture_us, int /*performers*/) {
    Request request;
    *request.mutable_frame() = FrameToProto(motion, frame, frame, capture_us);
    return request;
  }
  static bool IsOpened(const Response& response) { return response.has_opened(); }
  static const v1::SessionOpened& Opened(const Response& response, int /*performer*/) {
    return response.opened();
  }
  static int Answers(const Response& response) { return response.has_frame() ? 1 : 0; }
  static const v1::RetargetedFrame& AnswerAt(const Response& response, int /*performer*/) {
    return response.frame();
  }
};

// The StreamStage RPC: every performer's frame of a tick in one message.
struct StageCallWire {
  using Request = v1::StageRequest;
  using Response = v1::StageResponse;
  static constexpr const char* kRpc = "StreamStage";

  static Request Open(const v1::OpenSession& open, int performers) {
    Request request;
    for (int p = 0; p < performers; ++p) *request.mutable_open()->add_performers() = open;
    return request;
  }
  static std::unique_ptr<grpc::ClientAsyncReaderWriter<Request, Response>> Prepare(
      const RetargetClient& client, grpc::ClientContext* context, grpc::CompletionQueue* queue,
      double timeout_s) {
    return client.PrepareAsyncStage(context, queue, timeout_s);
  }
  static Request Frame(const Motion& motion, int frame, int64_t capture_us, int performers) {
    Request request;
    v1::StageFrame* tick = request.mutable_frame();
    *tick->add_performers() = FrameToProto(motion, frame, frame, capture_us);
    for (int p = 1; p < performers; ++p) *tick->add_performers() = tick->performers(0);
    return request;
  }
  static bool IsOpened(const Response& response) { return response.has_opened(); }
  static const v1::SessionOpened& Opened(const Response& response, int performer) {
    return response.opened().performers(performer);
  }
  static int Answers(const Response& response) {
    return response.has_frame() ? response.frame().performers_size() : 0;
  }
  static const v1::RetargetedFrame& AnswerAt(const Response& response, int performer) {
    return response.frame().performers(performer);
  }
};

template <typename Wire>
class Call final : public CallBase {
 public:
  using Request = typename Wire::Request;
  using Response = typename Wire::Response;

  // `open`: one performer's open; `reports`: one per performer (outliving the
  // call); `keep_frames`: performer 0 keeps its answers.
  Call(std::shared_ptr<RetargetClient> client, const StreamOptions& options,
       const v1::OpenSession& open, std::vector<StreamReport*> reports, bool keep_frames,
       double timeout_s)
      : client_(std::move(client)),
        options_(options),
        open_(Wire::Open(open, static_cast<int>(reports.size()))),
        reports_(std::move(reports)),
        timeout_s_(timeout_s) {
    // Filled before the recorders take references to its elements.
    for (size_t p = 0; p < reports_.size(); ++p) {
      performer_options_.push_back(options);
      performer_options_.back().keep_frames = keep_frames && p == 0;
    }
    for (size_t p = 0; p < reports_.size(); ++p) {
      recorders_.push_back(std::make_unique<StreamRecorder>(performer_options_[p], reports_[p]));
    }
  }

  void Start(grpc::CompletionQueue* queue) override {
    rpc_ = Wire::Prepare(*client_, &context_, queue, timeout_s_);
    open_start_ = SteadyClock::now();
    rpc_->StartCall(&start);
  }

  void Handle(Op op, bool ok, Loop* loop) override {
    switch (op) {
      case Op::kStart:
        if (!ok) {
          reads_done_ = true;
          break;
        }
        Write(open_);
        rpc_->Read(&response_, &read);
        break;
      case Op::kWrite:
        writing_ = false;
        if (!ok) {
          write_failed_ = true;
          PostDeferredRead();  // it ends with the call's status
        }
        SendDue();
        break;
      case Op::kRead:
        if (!ok) {
          reads_done_ = true;
          break;
        }
        if (!Read(loop)) return;  // the next read waits for the next write
        rpc_->Read(&response_, &read);
        break;
      case Op::kFinish:
        End();
        --loop->live;
        return;
    }
    FinishWhenIdle();
  }

  void Due(Loop* loop) override {
    ++due_;
    if (due_ < frames() && !write_failed_) {
      loop->timers.emplace(recorders_.front()->schedule().CaptureTime(due_), this);
    }
    SendDue();
  }

 private:
  int frames() const { return options_.source_motion.frame_count(); }
  int performers() const { return static_cast<int>(reports_.size()); }

  void Write(Request next) {
    request_ = std::move(next);
    writing_ = true;
    rpc_->Write(request_, &write);
    PostDeferredRead();
  }
  // gRPC answers a posted read with a flow-control update (HTTP/2
  // WINDOW_UPDATE) for the bytes the last message took; posted beside a
  // write, the update goes out with that frame instead of in a packet of its
  // own that wakes the server once more per frame (docs/BENCHMARKS.md).
  void PostDeferredRead() {
    if (!read_deferred_) return;
    read_deferred_ = false;
    rpc_->Read(&response_, &read);
  }
  // Writes the next due frame (one write in flight at a time), or half-closes
  // once every frame is written.
  void SendDue() {
    if (writing_ || write_failed_ || writes_done_ || !opened_ || reads_done_) return;
    if (sent_ < due_) {
      const int64_t capture_us = SteadyMicros(recorders_.front()->schedule().CaptureTime(sent_));
      Write(Wire::Frame(options_.source_motion, sent_, capture_us, performers()));
      ++sent_;
    } else if (sent_ == frames()) {
      writes_done_ = true;
      writing_ = true;  // WritesDone completes on the write tag
      rpc_->WritesDone(&write);
      PostDeferredRead();
    }
  }
  // The answer just read; false when the next read is deferred.
  bool Read(Loop* loop) {
    const SteadyClock::time_point now = SteadyClock::now();
    if (!opened_ && open_error_.ok()) {
      if (!Wire::IsOpened(response_)) {
        open_error_ = absl::InternalError(
            absl::StrCat(client_->options().address, " answered the open with a frame first"));
        context_.TryCancel();
        return true;
      }
      for (int p = 0; p < performers() && open_error_.ok(); ++p) {
        const absl::StatusOr<Skeleton> target =
            client_->AnswerTarget(options_.session, Wire::Opened(response_, p));
        if (target.ok()) {
          recorders_[p]->Opened(Wire::Opened(response_, p), *target, open_start_, now);
        } else {
          open_error_ = target.status();
        }
      }
      if (!open_error_.ok()) {
        context_.TryCancel();
        return true;
      }
      opened_ = true;
      if (frames() > 0) loop->timers.emplace(recorders_.front()->schedule().CaptureTime(0), this);
      SendDue();
      return true;
    }
    if (!opened_ || Wire::Answers(response_) == 0) return true;
    if (Wire::Answers(response_) != performers()) {
      answer_error_ = absl::InternalError(
          absl::StrCat(client_->options().address, " answered a tick with ",
                       Wire::Answers(response_), " frames for ", performers(), " performers"));
      context_.TryCancel();
      return true;
    }
    bool kept = true;
    for (int p = 0; p < performers(); ++p) {
      kept = recorders_[p]->Answer(Wire::AnswerAt(response_, p), now) && kept;
    }
    if (!kept) {
      context_.TryCancel();
    } else if (Wire::AnswerAt(response_, 0).input_index() == sent_ - 1 && !writes_done_ &&
               !write_failed_) {
      read_deferred_ = true;  // nothing outstanding until the next frame
      return false;
    }
    return true;
  }
  // Finish once nothing is in flight but the reads, and they have ended.
  void FinishWhenIdle() {
    if (reads_done_ && !writing_ && !finishing_) {
      finishing_ = true;
      rpc_->Finish(&status_, &finish);
    }
  }
  void End() {
    absl::Status status = client_->FromGrpc(status_, Wire::kRpc);
    if (!answer_error_.ok()) status = answer_error_;
    for (int p = 0; p < performers(); ++p) {
      if (opened_) {
        recorders_[p]->End(status, sent_, open_start_, client_->options().address);
      } else if (!open_error_.ok()) {
        reports_[p]->status = open_error_;
      } else {
        reports_[p]->status = status.ok() ? ClosedBeforeOpened(client_->options().address) : status;
      }
    }
  }

  std::shared_ptr<RetargetClient> client_;  // this call's connection, maybe shared
  const StreamOptions& options_;
  const Request open_;
  std::vector<StreamReport*> reports_;
  std::vector<StreamOptions> performer_options_;  // only performer 0 keeps its answers
  std::vector<std::unique_ptr<StreamRecorder>> recorders_;
  const double timeout_s_;
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientAsyncReaderWriter<Request, Response>> rpc_;
  Request request_;  // the write in flight (kept until it completes)
  Response response_;
  grpc::Status status_;
  absl::Status open_error_;    // why the sessions could not be used, once known
  absl::Status answer_error_;  // an answer that does not fit the call
  SteadyClock::time_point open_start_;
  bool opened_ = false;
  bool writing_ = false;
  bool write_failed_ = false;
  bool writes_done_ = false;
  bool reads_done_ = false;
  bool finishing_ = false;
  // The next read waits for the next write (PostDeferredRead): every frame
  // written so far is answered.
  bool read_deferred_ = false;
  int due_ = 0;   // frames whose capture time has come
  int sent_ = 0;  // frames written
};

}  // namespace

std::vector<StreamReport> RunConcurrentStreams(const ClientOptions& options,
                                               const StreamOptions& stream, int streams,
                                               int connections, bool stage) {
  std::vector<StreamReport> reports(std::max(streams, 0));
  if (reports.empty()) return reports;
  const absl::StatusOr<v1::StreamRequest> open = StreamOpenRequest(stream);
  if (!open.ok()) {
    for (StreamReport& report : reports) report.status = open.status();
    return reports;
  }

  if (stage) connections = 1;
  if (connections <= 0 || connections > streams) connections = streams;
  // One client (channel) per connection, connected before any stream starts.
  std::vector<absl::StatusOr<std::shared_ptr<RetargetClient>>> clients;
  for (int c = 0; c < connections; ++c) {
    ClientOptions own = options;
    own.connection_id = options.connection_id * 1000 + c;
    absl::StatusOr<std::unique_ptr<RetargetClient>> client = RetargetClient::Create(own);
    const absl::Status connected = client.ok() ? (*client)->Connect() : client.status();
    if (connected.ok()) {
      clients.emplace_back(std::move(*client));
    } else {
      clients.emplace_back(connected);
    }
  }

  const double timeout_s = StreamTimeoutS(options, stream);
  std::vector<std::unique_ptr<CallBase>> calls;
  if (stage) {
    std::vector<StreamReport*> performers;
    for (StreamReport& report : reports) performers.push_back(&report);
    if (!clients[0].ok()) {
      for (StreamReport& report : reports) report.status = clients[0].status();
    } else {
      calls.push_back(std::make_unique<Call<StageCallWire>>(
          *clients[0], stream, open->open(), std::move(performers), stream.keep_frames, timeout_s));
    }
  } else {
    for (int i = 0; i < streams; ++i) {
      const absl::StatusOr<std::shared_ptr<RetargetClient>>& client = clients[i % connections];
      if (!client.ok()) {
        reports[i].status = client.status();
        continue;
      }
      calls.push_back(std::make_unique<Call<StreamCallWire>>(
          *client, stream, open->open(), std::vector<StreamReport*>{&reports[i]},
          stream.keep_frames && i == 0, timeout_s));
    }
  }
  grpc::CompletionQueue queue;
  Loop loop;
  for (const std::unique_ptr<CallBase>& call : calls) {
    call->Start(&queue);
    ++loop.live;
  }

  while (loop.live > 0) {
    const SteadyClock::time_point wake = loop.timers.empty()
                                             ? SteadyClock::now() + std::chrono::seconds(1)
                                             : loop.timers.top().first;
    void* tag = nullptr;
    bool ok = false;
    // gRPC takes system-clock deadlines; the schedule is on the steady clock.
    const auto wait = std::max(wake - SteadyClock::now(), SteadyClock::duration::zero());
    const grpc::CompletionQueue::NextStatus next = queue.AsyncNext(
        &tag, &ok,
        std::chrono::system_clock::now() +
            std::chrono::duration_cast<std::chrono::system_clock::duration>(wait));
    if (next == grpc::CompletionQueue::SHUTDOWN) break;
    if (next == grpc::CompletionQueue::GOT_EVENT) {
      const Tag* event = static_cast<const Tag*>(tag);
      event->call->Handle(event->op, ok, &loop);
    }
    const SteadyClock::time_point now = SteadyClock::now();
    while (!loop.timers.empty() && loop.timers.top().first <= now) {
      CallBase* call = loop.timers.top().second;
      loop.timers.pop();
      call->Due(&loop);
    }
  }
  queue.Shutdown();
  void* tag = nullptr;
  bool ok = false;
  while (queue.Next(&tag, &ok)) {
  }
  return reports;
}

}  // namespace retarget
