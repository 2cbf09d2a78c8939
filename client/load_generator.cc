#include "client/load_generator.h"

#include <algorithm>
#include <chrono>
#include <functional>
#include <memory>
#include <queue>
#include <utility>

#include <grpcpp/grpcpp.h>

#include "client/stream_recorder.h"
#include "proto/convert/proto_convert.h"

namespace retarget {
namespace {

enum class Op { kStart, kWrite, kRead, kFinish };

struct Call;
struct Tag {
  Call* call;
  Op op;
};

// One stream's state; every field is touched by the event-loop thread only.
struct Call {
  explicit Call(StreamReport* report) : report(report) {}

  std::shared_ptr<RetargetClient> client;  // this stream's connection, maybe shared
  StreamOptions options;
  StreamReport* report;
  std::unique_ptr<StreamRecorder> recorder;
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientAsyncReaderWriter<v1::StreamRequest, v1::StreamResponse>> rpc;
  v1::StreamRequest request;  // the write in flight (kept until it completes)
  v1::StreamResponse response;
  grpc::Status status;
  absl::Status open_error;  // why the session could not be used, once known
  SteadyClock::time_point open_start;
  bool opened = false;
  bool writing = false;
  bool write_failed = false;
  bool writes_done = false;
  bool reads_done = false;
  bool finishing = false;
  // The next read waits for the next write (PostDeferredRead): every frame
  // written so far is answered.
  bool read_deferred = false;
  int due = 0;   // frames whose capture time has come
  int sent = 0;  // frames written
  Tag start{this, Op::kStart}, write{this, Op::kWrite}, read{this, Op::kRead},
      finish{this, Op::kFinish};

  int frames() const { return options.source_motion.frame_count(); }

  void Write(v1::StreamRequest next) {
    request = std::move(next);
    writing = true;
    rpc->Write(request, &write);
    PostDeferredRead();
  }
  // gRPC answers a posted read with a flow-control update (HTTP/2
  // WINDOW_UPDATE) for the bytes the last message took; posted beside a
  // write, the update goes out with that frame instead of in a packet of its
  // own that wakes the server once more per frame (docs/BENCHMARKS.md).
  void PostDeferredRead() {
    if (!read_deferred) return;
    read_deferred = false;
    rpc->Read(&response, &read);
  }
  // Writes the next due frame (one write in flight at a time), or half-closes
  // once every frame is written.
  void SendDue() {
    if (writing || write_failed || writes_done || !opened || reads_done) return;
    if (sent < due) {
      v1::StreamRequest next;
      *next.mutable_frame() = FrameToProto(options.source_motion, sent, sent,
                                           SteadyMicros(recorder->schedule().CaptureTime(sent)));
      ++sent;
      Write(std::move(next));
    } else if (sent == frames()) {
      writes_done = true;
      writing = true;  // WritesDone completes on the write tag
      rpc->WritesDone(&write);
      PostDeferredRead();
    }
  }
  // Finish once nothing is in flight but the reads, and they have ended.
  void FinishWhenIdle() {
    if (reads_done && !writing && !finishing) {
      finishing = true;
      rpc->Finish(&status, &finish);
    }
  }
};

using Due = std::pair<SteadyClock::time_point, Call*>;

}  // namespace

std::vector<StreamReport> RunConcurrentStreams(const ClientOptions& options,
                                               const StreamOptions& stream, int streams,
                                               int connections) {
  std::vector<StreamReport> reports(std::max(streams, 0));
  if (reports.empty()) return reports;
  const absl::StatusOr<v1::StreamRequest> open = StreamOpenRequest(stream);
  if (!open.ok()) {
    for (StreamReport& report : reports) report.status = open.status();
    return reports;
  }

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

  grpc::CompletionQueue queue;
  std::vector<std::unique_ptr<Call>> calls;
  int live = 0;
  for (int i = 0; i < streams; ++i) {
    auto call = std::make_unique<Call>(&reports[i]);
    const absl::StatusOr<std::shared_ptr<RetargetClient>>& client = clients[i % connections];
    if (!client.ok()) {
      reports[i].status = client.status();
      continue;
    }
    call->client = *client;
    call->options = stream;
    call->options.keep_frames = stream.keep_frames && i == 0;
    call->recorder = std::make_unique<StreamRecorder>(call->options, call->report);
    calls.push_back(std::move(call));
  }
  for (const std::unique_ptr<Call>& call : calls) {
    call->rpc = call->client->PrepareAsyncStream(&call->context, &queue,
                                                 StreamTimeoutS(options, call->options));
    call->open_start = SteadyClock::now();
    call->rpc->StartCall(&call->start);
    ++live;
  }

  // When each opened stream's next frame comes due, earliest first.
  std::priority_queue<Due, std::vector<Due>, std::greater<Due>> timers;
  auto handle = [&](Call& call, Op op, bool ok) {
    switch (op) {
      case Op::kStart:
        if (!ok) {
          call.reads_done = true;
          break;
        }
        call.Write(*open);
        call.rpc->Read(&call.response, &call.read);
        break;
      case Op::kWrite:
        call.writing = false;
        if (!ok) {
          call.write_failed = true;
          call.PostDeferredRead();  // it ends with the call's status
        }
        call.SendDue();
        break;
      case Op::kRead: {
        if (!ok) {
          call.reads_done = true;
          break;
        }
        const SteadyClock::time_point now = SteadyClock::now();
        if (!call.opened && call.open_error.ok()) {
          const absl::StatusOr<Skeleton> target =
              call.client->AnswerTarget(call.options.session, call.response);
          if (target.ok()) {
            call.recorder->Opened(call.response.opened(), *target, call.open_start, now);
            call.opened = true;
            if (call.frames() > 0) timers.emplace(call.recorder->schedule().CaptureTime(0), &call);
            call.SendDue();
          } else {
            call.open_error = target.status();
            call.context.TryCancel();
          }
        } else if (call.opened && call.response.has_frame()) {
          if (!call.recorder->Answer(call.response.frame(), now)) {
            call.context.TryCancel();
          } else if (call.response.frame().input_index() == call.sent - 1 && !call.writes_done &&
                     !call.write_failed) {
            call.read_deferred = true;  // nothing outstanding until the next frame
            break;
          }
        }
        call.rpc->Read(&call.response, &call.read);
        break;
      }
      case Op::kFinish: {
        absl::Status status = call.client->FromGrpc(call.status, "Stream");
        if (call.opened) {
          call.recorder->End(std::move(status), call.sent, call.open_start, options.address);
        } else if (!call.open_error.ok()) {
          call.report->status = call.open_error;
        } else {
          call.report->status = status.ok() ? ClosedBeforeOpened(options.address) : status;
        }
        --live;
        return;
      }
    }
    call.FinishWhenIdle();
  };

  while (live > 0) {
    const SteadyClock::time_point wake =
        timers.empty() ? SteadyClock::now() + std::chrono::seconds(1) : timers.top().first;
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
      handle(*event->call, event->op, ok);
    }
    const SteadyClock::time_point now = SteadyClock::now();
    while (!timers.empty() && timers.top().first <= now) {
      Call* call = timers.top().second;
      timers.pop();
      ++call->due;
      if (call->due < call->frames() && !call->write_failed) {
        timers.emplace(call->recorder->schedule().CaptureTime(call->due), call);
      }
      call->SendDue();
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
