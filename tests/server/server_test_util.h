// Helpers of the server tests: an in-process server on a loopback port over a
// temporary MODELS_DIR with tiny random models (ServerTest), the real
// retarget-server process (ServerProcess), and synchronous client streams.
#pragma once

#include <sys/types.h>

#include <chrono>
#include <memory>
#include <string>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include <glm/gtc/quaternion.hpp>

#include "model/core/animation.h"
#include "retarget/v1/retarget.grpc.pb.h"
#include "server/server.h"
#include "tests/model/nn/stream_test_util.h"  // kCalmWeightNoise

namespace retarget::testing {

// Procedural source/target clips as wire messages.
v1::OpenSession MakeOpen(const std::string& model, const Animation& source, const Skeleton& target);
v1::Frame MakeFrame(const Motion& motion, int frame);
v1::StreamRequest OpenRequest(const v1::OpenSession& open);

// The tests' usual job: the procedural "average" walk (`frames` frames) onto
// the "tall" character with the model "tiny".
struct WalkJob {
  Animation source;
  Skeleton target;
  v1::OpenSession open;
};
WalkJob AverageWalkOntoTall(int frames);
v1::StreamRequest FrameRequest(const v1::Frame& frame);

// This process's resident set (VmRSS, kB): the in-process server's memory.
long ResidentKb();

// The value of metric `name` in a /metrics page `text`; -1 when absent.
double MetricValue(const std::string& text, const std::string& name);
// Metric `name` as the server's /metrics on loopback `port` says now; -1 when
// the page or the metric is missing.
double ScrapeMetric(int port, const std::string& name);

// One synchronous client stream, opened on construction: the open message is
// sent and the SessionOpened answer read (is_open() says whether both went
// through). Then frames, one at a time or many. The destructor cancels a
// stream that was not finished.
class ClientStream {
 public:
  // A positive `deadline` is the call's deadline from now (DEADLINE_EXCEEDED after it).
  ClientStream(v1::Retargeter::Stub* stub, const v1::OpenSession& open,
               std::chrono::milliseconds deadline = std::chrono::milliseconds(0));
  ~ClientStream();
  ClientStream(const ClientStream&) = delete;
  ClientStream& operator=(const ClientStream&) = delete;

  bool is_open() const { return is_open_; }
  const v1::SessionOpened& opened() const { return opened_; }
  grpc::ClientContext* context() { return &context_; }

  // Sends frame `frame` of `motion` (index `frame`) without waiting.
  bool Send(const Motion& motion, int frame);
  bool Send(const v1::StreamRequest& request);
  // With `options` (set_buffer_hint(): gRPC may hold it to send with the next).
  bool Send(const v1::StreamRequest& request, grpc::WriteOptions options);
  // Reads the next answer; false when the stream ended.
  bool Receive(v1::RetargetedFrame* frame);
  // Sends frames [first, last) of `motion`, each after the answer to the one
  // before, sleeping `pause_ms` after each answer. Appends the answers to
  // *answers (when given); false at the first failed send or read.
  bool SendAndReceive(const Motion& motion, int first, int last,
                      std::vector<v1::RetargetedFrame>* answers = nullptr, int pause_ms = 0);
  // Half-closes, reads what is left (appended to *answers when given) and
  // returns the call's status.
  grpc::Status Finish(std::vector<v1::RetargetedFrame>* answers = nullptr);

 private:
  grpc::ClientContext context_;
  std::unique_ptr<grpc::ClientReaderWriter<v1::StreamRequest, v1::StreamResponse>> stream_;
  v1::SessionOpened opened_;
  bool is_open_ = false;
  bool finished_ = false;
};

struct StreamResult {
  grpc::Status status;
  v1::SessionOpened opened;
  std::vector<v1::RetargetedFrame> frames;
};

// Opens a stream, sends `frames` frames of `source` one by one (waiting for
// each answer), then closes. `pause_ms` between frames.
StreamResult RunStream(v1::Retargeter::Stub* stub, const v1::OpenSession& open,
                       const Motion& source, int frames, int pause_ms = 0);

// The largest component difference between two unit quaternions, up to sign.
double QuatDistance(const v1::Quat& a, const glm::dquat& b);

// How far answers [0, frames.size()) are from frames of the offline result
// `offline` (`retarget apply`'s BVH): the largest of the rotations'
// QuatDistance and the root translations' difference (relative above 1 unit).
// *worst_rotation (when given) gets the rotations' part alone.
double MaxDifferenceFromOffline(const std::vector<v1::RetargetedFrame>& frames,
                                const Motion& offline, double* worst_rotation = nullptr);
// Bound for MaxDifferenceFromOffline: `apply` writes BVH, whose ZXY Euler
// angles come from float32 quaternions; near gimbal lock the middle angle
// asin(v) of a float32 v is off by up to sqrt(2 * 2^-24) = 3.5e-4 rad (the other
// two compensate, so the rotation is kept, but its read-back components can
// move that much); 1e-3 is that with a factor ~3. The stream's own rounding
// (float32 on the wire, batched vs single-row GEMMs) is far below: 2e-6 over
// 40 frames, measured. That holds for a contractive network only (SaveTinyModel
// with weight_noise 0.05, kCalmWeightNoise): a chaotic one amplifies rounding
// past any bound. A server that differed from the offline path would be far above.
inline constexpr double kOfflineBvhTolerance = 1e-3;

// Polls grpc.health.v1 on `channel` until SERVING or `timeout`.
bool WaitServing(const std::shared_ptr<grpc::Channel>& channel, std::chrono::milliseconds timeout);

// Copies a version folder into MODELS_DIR/<name>/<version> atomically (a
// temporary sibling renamed into place).
void CopyVersionInto(const std::string& version_dir, const std::string& models_dir,
                     const std::string& name, int64_t version);

// Copies the version folder `version_dir` (manifest version `from`) as version
// `to` of `name` under `dir`, its weights garbled and its manifest renumbered
// so that only the weights are bad (the load check says DATA_LOSS); returns the
// new folder.
std::string StageCorruptVersion(const std::string& version_dir, const std::string& dir,
                                const std::string& name, int64_t from, int64_t to);

// Runs `command` with /bin/sh, stdout and stderr into *output; the exit code,
// or -1 when it could not run or was killed.
int RunShell(const std::string& command, std::string* output);
// A fresh temporary folder holding `retarget generate --frames 40`'s clips
// (its log appended to *log); "" when the command failed.
std::string GeneratedClipsDir(std::string* log);

// A free loopback TCP port (bound once, then released).
int FreePort();

// The real build/bin/retarget-server as a child process, stderr to a log
// file; killed (SIGKILL) and reaped by the destructor if still running.
class ServerProcess {
 public:
  // Starts `retarget-server --models MODELS_DIR --listen 127.0.0.1:<free>
  // --device cpu --metrics-listen "" ARGS...` and returns once the child has
  // exec'd it.
  ServerProcess(const std::string& models_dir, const std::vector<std::string>& args);
  ~ServerProcess();
  ServerProcess(const ServerProcess&) = delete;
  ServerProcess& operator=(const ServerProcess&) = delete;

  pid_t pid() const { return pid_; }
  const std::string& address() const { return address_; }
  // Sends `signal_number`; false when the process is gone.
  bool Signal(int signal_number);
  // Waits up to `timeout` for the exit; the waitpid status, or -1 on timeout
  // (the process is then left running for the destructor).
  int WaitExit(std::chrono::milliseconds timeout);
  // What the server wrote to stderr so far.
  std::string Log() const;

 private:
  pid_t pid_ = -1;
  bool reaped_ = false;
  std::string address_;
  std::string log_path_;
};

// An in-process server on a loopback port over a temporary MODELS_DIR holding
// the tiny model "tiny" version 1 (seed 7).
class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override;
  void TearDown() override;

  // Starts the server with `options` (models_dir, listen, device, metrics and
  // poll interval are the test's), connects channel_ and stub_ in plaintext
  // and, when `wait_until_serving`, waits until it is SERVING.
  void StartServer(ServerOptions options = ServerOptions(), bool wait_until_serving = true);
  bool WaitServing(std::chrono::milliseconds timeout) {
    return testing::WaitServing(channel_, timeout);
  }
  // The client sees a call end before the server's reactor is done.
  bool WaitNoOpenStreams();

  std::string models_dir_;
  std::unique_ptr<RetargetServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Retargeter::Stub> stub_;
};

}  // namespace retarget::testing
