// echo-server: the gRPC transport's floor under the streams benchmark. It
// speaks retarget-server's Stream protocol (an open answered with
// SessionOpened, each frame with a RetargetedFrame of one rotation per target
// joint, non-zero values so every field goes on the wire, frames read ahead and
// answered one write at a time, in order) and does nothing else: no model, no
// features, no step. What it costs per frame is what carrying the frame in and
// its answer out costs here; retarget-server's "outside the step" cost less
// this is the server's own work.
//   echo-server [--listen 127.0.0.1:0] [--metrics-listen 127.0.0.1:0]
//     (any other --flag VALUE is accepted and ignored, so that stream_bench
//     --server-bin can start it in retarget-server's place)
// Prints "listening on port N, metrics on port M" once serving; stops on
// SIGTERM or SIGINT.
#include <signal.h>

#include <cstdint>
#include <deque>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include "proto/grpc_runtime.h"
#include "retarget/v1/retarget.grpc.pb.h"
#include "server/metrics.h"

namespace retarget {
namespace {

class EchoReactor final : public grpc::ServerBidiReactor<v1::StreamRequest, v1::StreamResponse> {
 public:
  explicit EchoReactor(Metrics* metrics) : metrics_(metrics) { StartRead(&request_); }

  void OnReadDone(bool ok) override {
    bool read_more = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (!ok) {
        half_closed_ = true;
      } else {
        Answer answer;
        switch (request_.message_case()) {
          case v1::StreamRequest::kOpen: {
            const v1::OpenSession& open = request_.open();
            *answer.opened.mutable_target() =
                open.target().joints_size() > 0 ? open.target() : open.source();
            answer.opened.set_model(open.model());
            answer.opened.set_device("cpu");
            answer.is_open = true;
            target_joints_ = answer.opened.target().joints_size();
            break;
          }
          case v1::StreamRequest::kFrame:
            metrics_->frames_in.fetch_add(1);
            answer.index = request_.frame().index();
            answer.capture_time_us = request_.frame().capture_time_us();
            break;
          default:
            break;  // a reset: nothing to answer
        }
        if (answer.is_open || request_.has_frame()) answers_.push_back(std::move(answer));
        // As retarget-server: read ahead up to 32 frames, then let flow control hold the client.
        read_more = answers_.size() < kMaxWaiting;
        read_paused_ = !read_more;
      }
    }
    if (read_more) StartRead(&request_);
    WriteNext();
  }

  void OnWriteDone(bool ok) override {
    bool resume_reading = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      writing_ = false;
      if (!ok) {
        failed_ = true;
      } else if (response_.has_frame()) {
        metrics_->frames_out.fetch_add(1);
      }
      if (read_paused_ && !half_closed_ && answers_.size() < kMaxWaiting) {
        read_paused_ = false;
        resume_reading = true;
      }
    }
    if (resume_reading) StartRead(&request_);
    WriteNext();
  }

  void OnDone() override { delete this; }

 private:
  static constexpr size_t kMaxWaiting = 32;

  struct Answer {
    bool is_open = false;
    v1::SessionOpened opened;
    int64_t index = 0;
    int64_t capture_time_us = 0;
  };

  // Starts the next answer's write, or finishes once the client half-closed
  // and everything is answered (or a write failed).
  void WriteNext() {
    Answer next;
    bool finish = false, failed = false;
    {
      std::lock_guard<std::mutex> lock(mu_);
      if (writing_ || finished_) return;
      if (failed_ || (answers_.empty() && half_closed_)) {
        finished_ = finish = true;
        failed = failed_;
      } else if (answers_.empty()) {
        return;
      } else {
        next = std::move(answers_.front());
        answers_.pop_front();
        writing_ = true;
      }
    }
    if (finish) {
      Finish(failed ? grpc::Status(grpc::StatusCode::CANCELLED, "write failed") : grpc::Status::OK);
      return;
    }
    if (next.is_open) {
      *response_.mutable_opened() = std::move(next.opened);
    } else {
      // Kept between writes: the rotations' storage is reused.
      v1::RetargetedFrame* frame = response_.mutable_frame();
      frame->set_input_index(next.index);
      frame->set_capture_time_us(next.capture_time_us);
      frame->set_server_latency_us(1);
      v1::Vec3* root = frame->mutable_root_translation();
      root->set_x(1.5f);
      root->set_y(90.25f);
      root->set_z(-3.75f);
      while (frame->rotations_size() < target_joints_) {
        v1::Quat* q = frame->add_rotations();
        q->set_w(0.5f);
        q->set_x(0.5f);
        q->set_y(0.5f);
        q->set_z(0.5f);
      }
    }
    StartWrite(&response_);
  }

  Metrics* const metrics_;
  v1::StreamRequest request_;
  v1::StreamResponse response_;  // only while writing_ is the write's
  std::mutex mu_;
  std::deque<Answer> answers_;  // guarded by mu_
  int target_joints_ = 0;       // set by the open, read by the writes after it
  bool writing_ = false, half_closed_ = false, read_paused_ = false, failed_ = false,
       finished_ = false;  // guarded by mu_
};

class EchoService final : public v1::Retargeter::CallbackService {
 public:
  explicit EchoService(Metrics* metrics) : metrics_(metrics) {}
  grpc::ServerBidiReactor<v1::StreamRequest, v1::StreamResponse>* Stream(
      grpc::CallbackServerContext* /*context*/) override {
    return new EchoReactor(metrics_);
  }

 private:
  Metrics* const metrics_;
};

}  // namespace
}  // namespace retarget

int main(int argc, char** argv) {
  retarget::SetMutexDeadlockDetectionForBuild();
  std::map<std::string, std::string> flags = {{"listen", "127.0.0.1:0"},
                                              {"metrics-listen", "127.0.0.1:0"}};
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg.rfind("--", 0) != 0 || i + 1 >= argc) {
      std::cerr << "usage: echo-server [--listen ADDR] [--metrics-listen ADDR] [--flag VALUE...]\n";
      return 2;
    }
    flags[arg.substr(2)] = argv[++i];
  }
  // Blocked in every thread gRPC starts; main waits for them below.
  sigset_t stop_signals;
  sigemptyset(&stop_signals);
  sigaddset(&stop_signals, SIGTERM);
  sigaddset(&stop_signals, SIGINT);
  pthread_sigmask(SIG_BLOCK, &stop_signals, nullptr);

  retarget::Metrics metrics;
  retarget::EchoService service(&metrics);
  grpc::EnableDefaultHealthCheckService(true);  // the bench waits for SERVING
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(flags["listen"], grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (server == nullptr || port == 0) {
    std::cerr << "echo-server: cannot listen on " << flags["listen"] << "\n";
    return 1;
  }
  retarget::MetricsHttpServer http(&metrics);
  if (absl::Status status = http.Start(flags["metrics-listen"]); !status.ok()) {
    std::cerr << "echo-server: " << status.message() << "\n";
    return 1;
  }
  std::cerr << "echo-server: listening on port " << port << ", metrics on port " << http.port()
            << std::endl;
  int signal_number = 0;
  sigwait(&stop_signals, &signal_number);
  server->Shutdown();
  http.Stop();
  return 0;
}
