// The retarget-server process (server_main.cc): SIGTERM drains and exits 0,
// however early it comes; its threads' scheduling policies.
#include <signal.h>
#include <sys/wait.h>

#include <chrono>
#include <cstdint>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>
#include <string>
#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "server/thread_policy.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/run_binary.h"
#include "tests/server/server_test_util.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;

class ServerMainTest : public testing::ServerTest {};

// "exited 0", or what happened instead.
std::string DescribeExit(int status) {
  if (status == -1) return "still running";
  if (WIFEXITED(status)) return "exited " + std::to_string(WEXITSTATUS(status));
  if (WIFSIGNALED(status)) return "killed by signal " + std::to_string(WTERMSIG(status));
  return "status " + std::to_string(status);
}

// Whether `pid` holds SIGTERM off (blocked, or caught by a handler), from the
// SigBlk and SigCgt masks of /proc/PID/status; false when unreadable.
bool HoldsSigterm(pid_t pid) {
  std::ifstream status("/proc/" + std::to_string(pid) + "/status");
  const uint64_t sigterm = uint64_t{1} << (SIGTERM - 1);
  uint64_t held = 0;
  for (std::string line; std::getline(status, line);) {
    if (line.rfind("SigBlk:", 0) == 0 || line.rfind("SigCgt:", 0) == 0) {
      held |= std::stoull(line.substr(7), nullptr, 16);
    }
  }
  return (held & sigterm) != 0;
}

// The policies of `pid`'s threads by thread name ("other", "batch", or the
// error /proc gave).
std::map<std::string, std::set<std::string>> PoliciesByThreadName(pid_t pid) {
  std::map<std::string, std::set<std::string>> policies;
  const std::filesystem::path tasks = "/proc/" + std::to_string(pid) + "/task";
  for (const auto& task : std::filesystem::directory_iterator(tasks)) {
    std::string name;
    std::getline(std::ifstream(task.path() / "comm"), name);
    const absl::StatusOr<ThreadPolicy> policy =
        ThreadPolicyOf(std::stoi(task.path().filename().string()));
    policies[name].insert(policy.ok() ? ThreadPolicyName(*policy)
                                      : std::string(policy.status().message()));
  }
  return policies;
}

// By default gRPC's threads (and the opener's and the loader's) run
// SCHED_BATCH, so a frame's arrival does not preempt the step, and the
// inference thread SCHED_OTHER; --transport-policy other leaves every thread
// SCHED_OTHER; anything else is refused naming the value.
TEST_F(ServerMainTest, ServerProcessRunsItsTransportUnderTheChosenPolicyAndItsStepUnderOther) {
  // Threads the server's own code or gRPC's start; libraries' threads from
  // before main keep the policy they started with.
  const std::set<std::string> transport = {"default-executo", "event_engine", "stream-opener",
                                           "model-loader"};
  for (const std::string policy : {"batch", "other"}) {
    testing::ServerProcess process(
        models_dir_, policy == "batch" ? std::vector<std::string>{}
                                       : std::vector<std::string>{"--transport-policy", policy});
    channel_ = grpc::CreateChannel(process.address(), grpc::InsecureChannelCredentials());
    stub_ = v1::Retargeter::NewStub(channel_);
    ASSERT_TRUE(WaitServing(std::chrono::seconds(20))) << process.Log();
    const std::map<std::string, std::set<std::string>> policies =
        PoliciesByThreadName(process.pid());
    ASSERT_TRUE(policies.count("inference")) << "no thread named 'inference'";
    EXPECT_EQ(policies.at("inference"), std::set<std::string>{"other"});
    for (const std::string& name : transport) {
      ASSERT_TRUE(policies.count(name)) << "no thread named '" << name << "'";
      EXPECT_EQ(policies.at(name), std::set<std::string>{policy}) << name;
    }
    EXPECT_THAT(process.Log(), HasSubstr("transport threads SCHED_" +
                                         std::string(policy == "batch" ? "BATCH" : "OTHER")));
  }
  const testing::RunResult run =
      testing::RunBinary("retarget-server", {"--models", models_dir_, "--transport-policy", "fifo",
                                             "--listen", "127.0.0.1:0", "--metrics-listen", ""});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("--transport-policy: 'fifo' is not a thread policy"));
}

// A bad --precision is refused with its name before anything starts.
TEST_F(ServerMainTest, ServerProcessRefusesAnUnknownPrecision) {
  const testing::RunResult run = testing::RunBinary(
      "retarget-server", {"--models", models_dir_, "--precision", "fp16", "--listen",
                          "127.0.0.1:0", "--metrics-listen", ""});
  EXPECT_NE(run.exit_code, 0);
  EXPECT_THAT(run.output, HasSubstr("--precision: precision 'fp16'"));
}

// Timeouts are positive seconds; anything else is refused naming the flag and the value.
TEST_F(ServerMainTest, ServerProcessRefusesBadTimeouts) {
  for (const char* flag : {"--idle-timeout-s", "--write-timeout-s"}) {
    for (const char* value : {"0", "-1", "soon"}) {
      const testing::RunResult run = testing::RunBinary(
          "retarget-server", {"--models", models_dir_, flag, value, "--listen", "127.0.0.1:0",
                              "--metrics-listen", ""});
      EXPECT_EQ(run.exit_code, 2) << flag << " " << value;
      EXPECT_THAT(run.output, HasSubstr(std::string(flag) + ": bad value '" + value + "'"));
    }
  }
}

TEST_F(ServerMainTest, ServerProcessDrainsOnSigtermAndExitsZero) {
  testing::ServerProcess process(models_dir_, {"--grace-s", "5"});
  channel_ = grpc::CreateChannel(process.address(), grpc::InsecureChannelCredentials());
  stub_ = v1::Retargeter::NewStub(channel_);
  ASSERT_TRUE(WaitServing(std::chrono::seconds(20))) << process.Log();

  const testing::WalkJob walk = testing::AverageWalkOntoTall(20);
  const Motion& source = walk.source.motion;
  const v1::OpenSession& open = walk.open;
  testing::ClientStream stream(stub_.get(), open);
  ASSERT_TRUE(stream.is_open());
  ASSERT_TRUE(stream.SendAndReceive(source, 0, 5));
  const Clock::time_point term = Clock::now();
  ASSERT_TRUE(process.Signal(SIGTERM));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_FALSE(WaitServing(std::chrono::milliseconds(100)));
  // New streams are refused; the open one finishes.
  EXPECT_EQ(testing::RunStream(stub_.get(), open, source, 1).status.error_code(),
            grpc::StatusCode::UNAVAILABLE);
  std::vector<v1::RetargetedFrame> answers;
  EXPECT_TRUE(stream.SendAndReceive(source, 5, 20, &answers));
  ASSERT_EQ(answers.size(), 15u);
  for (int i = 0; i < 15; ++i) EXPECT_EQ(answers[i].input_index(), 5 + i);
  EXPECT_TRUE(stream.Finish().ok());
  const int status = process.WaitExit(std::chrono::seconds(20));
  EXPECT_EQ(DescribeExit(status), "exited 0") << process.Log();
  EXPECT_THAT(process.Log(), HasSubstr("stopped (0 streams cancelled at the deadline)"));
  std::cout << "[ SIGTERM to exit: " << std::chrono::duration<double>(Clock::now() - term).count()
            << " s ]\n";
}

// SIGTERM while the process is still starting (the dynamic loader relocating
// LibTorch, its static initialisers, flag parsing, the first model load) must
// not kill it with 143: the launcher blocks the signal across the exec, the
// handler goes in from .preinit_array, and main drains once it is up. Only
// the launcher's own first instant is left uncovered (libc's start-up to its
// first call, well under a millisecond after its exec on an idle machine, but
// as long as the scheduler keeps it waiting on a busy one: a fixed 2 ms failed
// under ctest -j2), so each signal goes once the process holds SIGTERM
// (/proc: blocked or caught) and no earlier than its delay after the exec.
TEST_F(ServerMainTest, ServerProcessExitsZeroOnAVeryEarlySigterm) {
  for (const int delay_ms : {0, 2, 10, 30, 100, 200}) {
    testing::ServerProcess process(models_dir_, {"--grace-s", "5"});
    const Clock::time_point started = Clock::now();  // retarget-server was exec'd
    const Clock::time_point give_up = started + std::chrono::seconds(10);
    while (!HoldsSigterm(process.pid()) && Clock::now() < give_up) {
      std::this_thread::sleep_for(std::chrono::microseconds(50));
    }
    ASSERT_TRUE(HoldsSigterm(process.pid()))
        << "retarget-server never blocked or caught SIGTERM within 10 s of its exec";
    const double held_s = std::chrono::duration<double>(Clock::now() - started).count();
    std::this_thread::sleep_until(started + std::chrono::milliseconds(delay_ms));
    ASSERT_TRUE(process.Signal(SIGTERM)) << delay_ms << " ms";
    const int status = process.WaitExit(std::chrono::seconds(30));
    const double exit_s = std::chrono::duration<double>(Clock::now() - started).count();
    EXPECT_EQ(DescribeExit(status), "exited 0")
        << "SIGTERM " << delay_ms << " ms after the exec; log:\n"
        << process.Log();
    EXPECT_THAT(process.Log(), HasSubstr("stopped (0 streams cancelled"));
    std::cout << "[ SIGTERM " << delay_ms << " ms after the exec (held from " << held_s * 1e3
              << " ms): exited after " << exit_s << " s ]\n";
  }
  // And while the first model is loading: just after "listening" is logged
  // (the load runs on the repository's thread from then on).
  testing::ServerProcess process(models_dir_, {"--grace-s", "5"});
  const Clock::time_point deadline = Clock::now() + std::chrono::seconds(20);
  while (process.Log().find("listening") == std::string::npos && Clock::now() < deadline) {
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  ASSERT_TRUE(process.Signal(SIGTERM));
  const int status = process.WaitExit(std::chrono::seconds(30));
  EXPECT_EQ(DescribeExit(status), "exited 0") << process.Log();
}

}  // namespace
}  // namespace retarget
