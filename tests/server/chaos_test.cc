// Chaos over the real server (ctest label `chaos`; CI runs it under ASan +
// UBSan): 1,000 streams from 12 client threads, each one of: undisturbed,
// a whole clip, cancelled mid-stream, past its deadline, a bad frame after
// good ones, a reader that stops reading (flow control), or a
// `retarget-client` child process killed with SIGKILL mid-stream; meanwhile
// two hot reloads and one corrupt version. Expected: health SERVING
// throughout, every stream ends with its own status, every undisturbed answer
// equals the offline result of the version it was served by, no stream left
// open, the memory held back within 10 % of its level before the storm (HeldKb),
// and (ASan) no leak at exit.
#include <fcntl.h>
#include <malloc.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <iostream>
#include <map>
#include <memory>
#include <mutex>
#include <random>
#include <string>
#include <thread>
#include <vector>

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>

#include "health.grpc.pb.h"
#include "model/core/motion_io.h"
#include "proto/convert/proto_convert.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/server/server_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using Clock = std::chrono::steady_clock;
using std::chrono::milliseconds;

enum class Kind { kUndisturbed, kClip, kCancel, kDeadline, kBadFrame, kSlowReader, kKilled };
constexpr int kKinds = 7;
const char* const kKindNames[kKinds] = {"undisturbed", "clip",        "cancel", "deadline",
                                        "bad frame",   "slow reader", "killed client"};
// Shares out of 100: most traffic is ordinary, every disturbance is frequent.
constexpr int kKindShare[kKinds] = {35, 10, 15, 12, 13, 7, 8};

// The storm's model: tiny networks whose weights are perturbed little enough
// to keep them contractive (testing::kCalmWeightNoise), so that a batched
// stream's rounding stays rounding and its answers can be held to the offline
// ones over whole clips.
constexpr char kModel[] = "calm";

// What one stream of the storm did, checked after the storm.
struct Outcome {
  Kind kind = Kind::kUndisturbed;
  grpc::StatusCode code = grpc::StatusCode::OK;
  std::string message;
  int64_t version = 0;   // the version that served it (0: unknown)
  int good_frames = 0;   // frames it sent that should be answered
  int answered = 0;      // answers it got to them
  double off_offline = -1.0;  // MaxDifferenceFromOffline of the answers (-1: none)
};

// Starts `argv` with stdout and stderr to /dev/null; the child's pid or -1.
pid_t Spawn(const std::vector<std::string>& argv) {
  std::vector<char*> pointers;
  for (const std::string& arg : argv) pointers.push_back(const_cast<char*>(arg.c_str()));
  pointers.push_back(nullptr);
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_addopen(&actions, 1, "/dev/null", O_WRONLY, 0);
  posix_spawn_file_actions_addopen(&actions, 2, "/dev/null", O_WRONLY, 0);
  pid_t pid = -1;
  const int error = posix_spawn(&pid, pointers[0], &actions, nullptr, pointers.data(), environ);
  posix_spawn_file_actions_destroy(&actions);
  return error == 0 ? pid : -1;
}

#if defined(__SANITIZE_ADDRESS__)
extern "C" size_t __sanitizer_get_current_allocated_bytes();
#endif

// What the process holds, kB. Without ASan: the resident set after glibc hands
// its arenas' free pages back (an arena per client and server thread keeps
// freed chunks that RSS would count: measured +4 MB of free space per 1,000
// streams, in-use flat). Under ASan: the bytes its allocator has handed out,
// because its resident set also holds shadow memory, size-class regions and
// fake stacks that it never returns (measured: RSS +10 % per 1,000 streams
// while the allocated bytes moved 0.4 %), so RSS there cannot tell a leak.
long HeldKb() {
#if defined(__SANITIZE_ADDRESS__)
  return static_cast<long>(__sanitizer_get_current_allocated_bytes() / 1024);
#else
  malloc_trim(0);
  return testing::ResidentKb();
#endif
}

class ChaosTest : public testing::ServerTest {
 protected:
  // One stream of `kind`; `rng` draws its lengths and moments.
  Outcome RunOne(Kind kind, std::mt19937* rng) {
    Outcome outcome;
    outcome.kind = kind;
    std::vector<v1::RetargetedFrame> answers;
    const int frames = source_.motion.frame_count();
    auto draw = [rng](int low, int high) {
      return std::uniform_int_distribution<int>(low, high)(*rng);
    };
    auto finish = [&outcome](testing::ClientStream* stream) {
      const grpc::Status status = stream->Finish();
      outcome.code = status.error_code();
      outcome.message = status.error_message();
    };
    switch (kind) {
      case Kind::kUndisturbed: {
        testing::ClientStream stream(stub_.get(), open_);
        outcome.good_frames = draw(5, frames);
        if (stream.is_open()) {
          outcome.version = stream.opened().version();
          stream.SendAndReceive(source_.motion, 0, outcome.good_frames, &answers);
        }
        finish(&stream);
        break;
      }
      case Kind::kClip: {
        v1::RetargetClipRequest request;
        *request.mutable_session() = open_;
        outcome.good_frames = draw(5, frames);
        for (int f = 0; f < outcome.good_frames; ++f) {
          *request.add_frames() = testing::MakeFrame(source_.motion, f);
        }
        v1::RetargetClipResponse response;
        grpc::ClientContext context;
        const grpc::Status status = stub_->RetargetClip(&context, request, &response);
        outcome.code = status.error_code();
        outcome.message = status.error_message();
        outcome.version = response.session().version();
        answers.assign(response.frames().begin(), response.frames().end());
        break;
      }
      case Kind::kCancel: {
        testing::ClientStream stream(stub_.get(), open_);
        if (stream.is_open()) {
          stream.SendAndReceive(source_.motion, 0, draw(0, frames - 1));
          stream.Send(source_.motion, 0);  // left in flight
        }
        stream.context()->TryCancel();
        finish(&stream);
        break;
      }
      case Kind::kDeadline: {
        testing::ClientStream stream(stub_.get(), open_, milliseconds(draw(20, 300)));
        // Frames (the clip again and again) until the deadline ends the call.
        for (int f = 0; stream.is_open() && f < 100000; ++f) {
          if (!stream.SendAndReceive(source_.motion, f % frames, f % frames + 1, nullptr, 2)) break;
        }
        finish(&stream);
        break;
      }
      case Kind::kBadFrame: {
        testing::ClientStream stream(stub_.get(), open_);
        outcome.good_frames = draw(1, frames - 1);
        if (stream.is_open()) {
          outcome.version = stream.opened().version();
          stream.SendAndReceive(source_.motion, 0, outcome.good_frames, &answers);
          v1::Frame bad = testing::MakeFrame(source_.motion, outcome.good_frames);
          switch (draw(0, 2)) {
            case 0: bad.mutable_root_translation()->set_x(std::nanf("")); break;
            case 1: bad.mutable_rotations()->RemoveLast(); break;
            default: bad.mutable_rotations(1)->set_w(3.0f); break;
          }
          stream.Send(testing::FrameRequest(bad));
        }
        finish(&stream);
        break;
      }
      case Kind::kSlowReader: {
        testing::ClientStream stream(narrow_stub_.get(), open_);
        // Writes go through until the server's answers fill the window, then
        // block until the server gives up on the stream (--write-timeout-s).
        const Clock::time_point start = Clock::now();
        for (int f = 0; stream.is_open() && Clock::now() - start < std::chrono::seconds(60); ++f) {
          if (!stream.Send(source_.motion, f % frames)) break;
        }
        finish(&stream);
        break;
      }
      case Kind::kKilled: {
        const pid_t pid = Spawn({testing::BinDir() + "/retarget-client", "--server",
                                 "127.0.0.1:" + std::to_string(server_->port()), "stream",
                                 "--model", kModel, "--source", source_path_, "--target",
                                 target_path_});
        if (pid < 0) {
          outcome.code = grpc::StatusCode::INTERNAL;
          outcome.message = "could not start retarget-client";
          break;
        }
        std::this_thread::sleep_for(milliseconds(draw(50, 600)));
        kill(pid, SIGKILL);
        int status = 0;
        waitpid(pid, &status, 0);
        outcome.code = WIFSIGNALED(status) && WTERMSIG(status) == SIGKILL
                           ? grpc::StatusCode::OK
                           : grpc::StatusCode::UNKNOWN;  // it ended before the kill
        outcome.message = "exit status " + std::to_string(status);
        break;
      }
    }
    // Judged here, so that the storm does not hold its answers (the
    // resident-set check would count them).
    outcome.answered = static_cast<int>(answers.size());
    const auto reference = offline_.find(outcome.version);
    if (!answers.empty()) {
      outcome.off_offline = reference == offline_.end()
                                ? 1e9
                                : testing::MaxDifferenceFromOffline(answers, reference->second);
    }
    return outcome;
  }

  // Runs `count` streams of kinds drawn with kKindShare from 12 threads; before
  // the stream numbered in `events`, that event runs first (once).
  std::vector<Outcome> Storm(int count, unsigned seed,
                             const std::map<int, std::function<void()>>& events = {}) {
    std::mt19937 schedule_rng(seed);
    std::discrete_distribution<int> pick(std::begin(kKindShare), std::end(kKindShare));
    std::vector<Kind> kinds(count);
    for (Kind& kind : kinds) kind = static_cast<Kind>(pick(schedule_rng));
    std::vector<Outcome> outcomes(count);
    std::atomic<int> next{0};
    std::vector<std::thread> threads;
    for (int t = 0; t < 12; ++t) {
      threads.emplace_back([&, t] {
        std::mt19937 rng(seed * 100 + t);
        for (int i = next++; i < count; i = next++) {
          const auto event = events.find(i);
          if (event != events.end()) event->second();
          outcomes[i] = RunOne(kinds[i], &rng);
        }
      });
    }
    for (std::thread& thread : threads) thread.join();
    return outcomes;
  }

  // Writes version `version` of "calm" (seed `seed`) into staging_ and returns its folder.
  std::string StageVersion(unsigned seed, int64_t version) {
    absl::StatusOr<std::string> folder =
        testing::SaveTinyModel(staging_, kModel, seed, version, testing::kCalmWeightNoise);
    EXPECT_TRUE(folder.ok()) << folder.status();
    return folder.ok() ? *folder : std::string();
  }

  // `retarget apply` of the source onto the target with the version at `model_dir`.
  Motion Offline(const std::string& model_dir) {
    const std::string out = data_ + "/offline-" + std::to_string(offline_count_++) + ".bvh";
    std::string log;
    EXPECT_EQ(testing::RunShell(testing::BinDir() + "/retarget apply --model " + model_dir +
                                    " --source " + source_path_ + " --target " + target_path_ +
                                    " --out " + out + " --device cpu",
                                &log),
              0)
        << log;
    absl::StatusOr<Animation> offline = ReadMotionFile(out);
    EXPECT_TRUE(offline.ok()) << offline.status();
    return offline.ok() ? offline->motion : Motion();
  }

  void SetUpJob() {
    data_ = testing::MakeTempDir();
    staging_ = data_ + "/staging";
    fs::create_directories(staging_);
    std::string log;
    ASSERT_EQ(testing::RunShell(testing::BinDir() + "/retarget generate --out " + data_ +
                                    " --frames 40",
                                &log),
              0)
        << log;
    source_path_ = data_ + "/average/walk.bvh";
    target_path_ = data_ + "/tall/squat.bvh";
    absl::StatusOr<Animation> source = ReadMotionFile(source_path_);
    absl::StatusOr<Animation> target = ReadMotionFile(target_path_);
    ASSERT_TRUE(source.ok() && target.ok());
    source_ = *source;
    open_ = testing::MakeOpen(kModel, source_, target->skeleton);
  }

  void ConnectNarrowChannel() {
    // The slow readers' channel announces a 1 KiB window and no BDP growth, so
    // a reader that stops reading blocks the server's writes after a few answers.
    grpc::ChannelArguments args;
    args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
    args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 1024);
    narrow_stub_ = v1::Retargeter::NewStub(grpc::CreateCustomChannel(
        "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials(), args));
  }

  std::string data_, staging_, source_path_, target_path_;
  Animation source_;
  v1::OpenSession open_;
  std::unique_ptr<v1::Retargeter::Stub> narrow_stub_;
  int offline_count_ = 0;
  std::map<int64_t, Motion> offline_;  // version -> `retarget apply`'s result
};

TEST_F(ChaosTest, ChaosThousandStreamsWithKillsReloadsAndBadInputs) {
  SetUpJob();
  if (HasFatalFailure()) return;
  const std::string version1 = StageVersion(7, 1);
  const std::string version2 = StageVersion(11, 2);
  const std::string version4 = StageVersion(12, 4);
  const std::string version3 = testing::StageCorruptVersion(version2, staging_, kModel, 2, 3);
  offline_[1] = Offline(version1);
  offline_[2] = Offline(version2);
  offline_[4] = Offline(version4);
  // The comparison can tell the versions apart.
  std::vector<v1::RetargetedFrame> version1_as_answers;
  for (int f = 0; f < offline_[1].frame_count(); ++f) {
    version1_as_answers.push_back(RetargetedFrameToProto(offline_[1], f, f, 0));
  }
  EXPECT_GT(testing::MaxDifferenceFromOffline(version1_as_answers, offline_[2]),
            100 * testing::kOfflineBvhTolerance);
  testing::CopyVersionInto(version1, models_dir_, kModel, 1);

  ServerOptions options;
  options.write_timeout = milliseconds(500);  // the slow readers are cut after this
  options.idle_timeout = milliseconds(5000);  // killed clients' streams end sooner anyway
  StartServer(options);
  ConnectNarrowChannel();

  // Health, polled throughout: any answer but SERVING is counted.
  std::atomic<bool> polling{true};
  std::atomic<int> polls{0}, not_serving{0};
  std::thread health_poller([&] {
    auto health = grpc::health::v1::Health::NewStub(channel_);
    while (polling) {
      grpc::ClientContext context;
      context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(5));
      grpc::health::v1::HealthCheckResponse response;
      const grpc::Status status =
          health->Check(&context, grpc::health::v1::HealthCheckRequest(), &response);
      ++polls;
      if (!status.ok() || response.status() != grpc::health::v1::HealthCheckResponse::SERVING) {
        ++not_serving;
      }
      std::this_thread::sleep_for(milliseconds(20));
    }
  });

  // A warm-up of every kind sets the allocator's and the channels' working
  // set; the level after it is the reference for the storm.
  const std::vector<Outcome> warm_up = Storm(200, 1);
  ASSERT_TRUE(WaitNoOpenStreams());
  const long before_kb = HeldKb();

  const Clock::time_point start = Clock::now();
  const std::map<int, std::function<void()>> reloads = {
      {250, [&] { testing::CopyVersionInto(version2, models_dir_, kModel, 2); }},
      {500, [&] { testing::CopyVersionInto(version3, models_dir_, kModel, 3); }},
      {750, [&] { testing::CopyVersionInto(version4, models_dir_, kModel, 4); }}};
  const std::vector<Outcome> storm = Storm(1000, 2, reloads);
  const double storm_s = std::chrono::duration<double>(Clock::now() - start).count();
  EXPECT_TRUE(WaitNoOpenStreams());
  // The killed clients' streams end when the server sees the connection go.
  const long after_kb = HeldKb();
  polling = false;
  health_poller.join();

  // Every stream ended as its kind must, and undisturbed answers are the
  // offline ones of the version that served them.
  int counts[kKinds] = {}, wrong_end[kKinds] = {};
  int compared = 0, off_offline = 0;
  double worst = 0.0;
  std::map<int64_t, int> served;
  for (const std::vector<Outcome>* outcomes : {&warm_up, &storm}) {
    for (const Outcome& outcome : *outcomes) {
      const int k = static_cast<int>(outcome.kind);
      ++counts[k];
      bool ended_right = false;
      switch (outcome.kind) {
        case Kind::kUndisturbed:
        case Kind::kClip:
          ended_right = outcome.code == grpc::StatusCode::OK &&
                        outcome.answered == outcome.good_frames;
          break;
        case Kind::kCancel: ended_right = outcome.code == grpc::StatusCode::CANCELLED; break;
        case Kind::kDeadline:
          ended_right = outcome.code == grpc::StatusCode::DEADLINE_EXCEEDED;
          break;
        case Kind::kBadFrame:
          ended_right = outcome.code == grpc::StatusCode::INVALID_ARGUMENT &&
                        outcome.answered == outcome.good_frames;
          break;
        case Kind::kSlowReader: ended_right = outcome.code != grpc::StatusCode::OK; break;
        case Kind::kKilled: ended_right = outcome.code == grpc::StatusCode::OK; break;
      }
      if (!ended_right) {
        ++wrong_end[k];
        ADD_FAILURE() << kKindNames[k] << " stream ended with code " << outcome.code << ": "
                      << outcome.message;
      }
      if (outcome.off_offline < 0.0) continue;
      ++served[outcome.version];
      worst = std::max(worst, outcome.off_offline);
      ++compared;
      if (outcome.off_offline >= testing::kOfflineBvhTolerance) ++off_offline;
    }
  }
  EXPECT_EQ(off_offline, 0) << "of " << compared << " streams, worst " << worst;
  EXPECT_EQ(not_serving, 0) << "of " << polls << " health checks";
  EXPECT_GT(polls, 10);
  // The storm spanned the reloads: streams were served by each good version,
  // version 4 (the last) serves now and the corrupt 3 is reported.
  EXPECT_GT(served[1], 0);
  EXPECT_GT(served[2], 0);
  EXPECT_GT(served[4], 0);
  EXPECT_EQ(served.count(3), 0u);
  EXPECT_EQ(testing::RunStream(stub_.get(), open_, source_.motion, 2).opened.version(), 4);
  v1::ListModelsResponse list;
  grpc::ClientContext list_context;
  ASSERT_TRUE(stub_->ListModels(&list_context, v1::ListModelsRequest(), &list).ok());
  bool three_failed = false;
  for (const v1::ModelInfo& model : list.models()) {
    for (const v1::ModelVersion& version : model.versions()) {
      three_failed |= model.name() == kModel && version.version() == 3 &&
                      version.state() == v1::ModelVersion::FAILED;
    }
  }
  EXPECT_TRUE(three_failed) << list.DebugString();
  // What the process holds: the warm-up's working set again, plus at most 10 %.
  EXPECT_LT(after_kb, before_kb + before_kb / 10) << before_kb << " kB -> " << after_kb << " kB";

  std::cout << "[ chaos: 1,000 streams in " << storm_s << " s (after 200 of warm-up):";
  for (int k = 0; k < kKinds; ++k) {
    std::cout << " " << kKindNames[k] << " " << counts[k] << " (" << wrong_end[k] << " wrong)";
  }
  std::cout << "; " << compared << " compared with offline, worst " << worst << "; served by v1 "
            << served[1] << ", v2 " << served[2] << ", v4 " << served[4] << "; health "
            << polls << " checks, " << not_serving << " not serving; held " << before_kb
            << " kB -> " << after_kb << " kB ]\n";
  fs::remove_all(data_);
}

}  // namespace
}  // namespace retarget
