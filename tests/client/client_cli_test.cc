// Tests of the `retarget-client` binary (client/client_main.cc): usage errors,
// an unreachable server, and clip/stream/models/health against the fake
// service running in this test process.
#include <sys/wait.h>

#include <chrono>
#include <cstdio>
#include <fstream>
#include <initializer_list>
#include <sstream>
#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/motion_io.h"
#include "model/core/procedural.h"
#include "tests/client/fake_retargeter.h"
#include "tests/run_binary.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

using testing::RunResult;

RunResult Client(std::initializer_list<std::string> args) {
  return testing::RunBinary("retarget-client", args);
}

// A procedural walk (source) and a taller character (target) as BVH files.
struct Files {
  std::string dir, source, target;
};

Files WriteFiles(int frames) {
  Files files;
  files.dir = testing::MakeTempDir();
  files.source = files.dir + "/walk.bvh";
  files.target = files.dir + "/tall.bvh";
  Animation source;
  source.skeleton = MakeHumanoid(HumanoidProportions());
  source.motion = *MakeProceduralMotion(source.skeleton, "walk", frames, 30.0);
  EXPECT_TRUE(WriteMotionFile(source, files.source).ok());
  Animation target;
  target.skeleton = MakeHumanoid(*HumanoidPreset("tall"));
  target.motion = RestMotion(target.skeleton, 1, 30.0);
  EXPECT_TRUE(WriteMotionFile(target, files.target).ok());
  return files;
}

TEST(ClientCli, NoArgumentsPrintsUsage) {
  const RunResult run = Client({});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("usage: retarget-client"));
}

TEST(ClientCli, Help) {
  const RunResult run = Client({"--help"});
  EXPECT_EQ(run.exit_code, 0);
  EXPECT_THAT(run.output, HasSubstr("stream"));
}

TEST(ClientCli, UnknownCommand) {
  const RunResult run = Client({"--server", "localhost:1", "frobnicate"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("unknown command 'frobnicate'"));
}

TEST(ClientCli, MissingServer) {
  const RunResult run = Client({"models"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("missing required flag --server"));
}

TEST(ClientCli, UnknownFlag) {
  const RunResult run = Client({"--server", "localhost:1", "models", "--bogus", "1"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("unknown flag --bogus"));
}

TEST(ClientCli, ClipNeedsFlags) {
  const RunResult run = Client({"--server", "localhost:1", "clip", "--model", "m"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("missing required flag --"));
}

// A bad stream flag value is refused (exit 2) naming the flag, before connecting.
TEST(ClientCli, BadStreamFlagValues) {
  const Files files = WriteFiles(2);
  const struct {
    const char* flag;
    const char* value;
    const char* error;
  } cases[] = {
      {"--fps", "fast", "--fps expects a number"},
      {"--queue-policy", "drop", "--queue-policy must be skip-late or answer-all, not 'drop'"},
      {"--connections", "0", "--connections must be from 1 to --streams (1), not 0"},
      {"--connections", "2", "--connections must be from 1 to --streams (1), not 2"},
  };
  for (const auto& c : cases) {
    const RunResult run = Client({"--server", "localhost:1", "stream", "--model", "m", "--source",
                                  files.source, "--target", files.target, c.flag, c.value});
    EXPECT_EQ(run.exit_code, 2) << c.flag;
    EXPECT_THAT(run.output, HasSubstr(c.error));
  }
}

// A stream the server skips frames of: the table says how many, and OUT still
// has every frame (a skipped one holds the answer before it).
TEST(ClientCli, StreamWithSkippedFramesWritesEveryFrame) {
  testing::FakeOptions fake;
  fake.skip_period = 4;
  testing::FakeServer server(fake);
  const Files files = WriteFiles(24);
  const std::string out = files.dir + "/streamed.bvh";
  const RunResult run = Client({"--server", server.address(), "stream", "--model", "echo",
                                "--source", files.source, "--target", files.target, "--out", out,
                                "--fps", "120", "--queue-policy", "skip-late"});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  // The "all" row: frames, answered, late, skipped (1, 5, ..., 21), missing.
  const size_t all = run.output.find("\nall ");
  ASSERT_NE(all, std::string::npos) << run.output;
  std::istringstream row(run.output.substr(all + 5));
  int frames = 0, answered = 0, late = 0, skipped = 0, missing = 0;
  row >> frames >> answered >> late >> skipped >> missing;
  EXPECT_EQ(frames, 24);
  EXPECT_EQ(answered, 18);
  EXPECT_EQ(skipped, 6);
  EXPECT_EQ(missing, 0);
  EXPECT_EQ(server.service().last_queue_policy, v1::QUEUE_POLICY_SKIP_LATE);
  auto written = ReadMotionFile(out);
  ASSERT_TRUE(written.ok()) << written.status();
  EXPECT_EQ(written->motion.frame_count(), 24);
}

TEST(ClientCli, MissingTokenFile) {
  const RunResult run =
      Client({"--server", "localhost:1", "--token-file", "/nonexistent/token", "models"});
  EXPECT_EQ(run.exit_code, 2);
  EXPECT_THAT(run.output, HasSubstr("/nonexistent/token"));
}

TEST(ClientCli, UnreachableServerFailsQuickly) {
  const auto start = std::chrono::steady_clock::now();
  const RunResult run = Client({"--server", "127.0.0.1:1", "--connect-timeout", "3", "models"});
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_THAT(run.output, HasSubstr("UNAVAILABLE"));
  EXPECT_THAT(run.output, HasSubstr("cannot reach the retarget server at 127.0.0.1:1"));
  EXPECT_LT(seconds, 4.0);  // the 3 s --connect-timeout plus a process start
}

TEST(ClientCli, ModelsAndHealth) {
  testing::FakeServer server;
  RunResult run = Client({"--server", server.address(), "models"});
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("echo"));
  EXPECT_THAT(run.output, HasSubstr("READY"));
  run = Client({"--server", server.address(), "health"});
  EXPECT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("SERVING"));
}

TEST(ClientCli, TokenFile) {
  testing::FakeOptions options;
  options.required_token = "tok";
  testing::FakeServer server(options);
  const std::string token = testing::MakeTempDir() + "/token";
  std::ofstream(token) << "tok\n";
  RunResult run = Client({"--server", server.address(), "models"});
  EXPECT_EQ(run.exit_code, 1);
  EXPECT_THAT(run.output, HasSubstr("UNAUTHENTICATED"));
  run = Client({"--server", server.address(), "--token-file", token, "models"});
  EXPECT_EQ(run.exit_code, 0) << run.output;
}

TEST(ClientCli, ClipWritesTheTargetHierarchy) {
  testing::FakeServer server;
  const Files files = WriteFiles(15);
  const std::string out = files.dir + "/out.bvh";
  const RunResult run = Client({"--server", server.address(), "clip", "--model", "echo", "--source",
                                files.source, "--target", files.target, "--out", out});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  auto written = ReadMotionFile(out);
  ASSERT_TRUE(written.ok()) << written.status();
  EXPECT_EQ(written->motion.frame_count(), 15);
  auto ref = ReadMotionFile(files.target);  // REF's hierarchy, in REF's file order
  ASSERT_TRUE(ref.ok()) << ref.status();
  const Skeleton& tall = ref->skeleton;
  ASSERT_EQ(written->skeleton.size(), tall.size());
  for (int j = 0; j < tall.size(); ++j) {
    EXPECT_EQ(written->skeleton.joints[j].name, tall.joints[j].name);
    // The skeleton may travel as float32 (rounded once: under 6e-6 cm for offsets up to
    // ~60 cm) and is written exactly (shortest round-trip digits); 1e-4 cm is room for that.
    EXPECT_NEAR(
        glm::length(written->skeleton.joints[j].rest.translation - tall.joints[j].rest.translation),
        0.0, 1e-4);
  }
}

TEST(ClientCli, StreamReportsLatencies) {
  testing::FakeServer server;
  const Files files = WriteFiles(24);
  const std::string out = files.dir + "/streamed.bvh";
  const RunResult run = Client({"--server", server.address(), "stream", "--model", "echo",
                                "--source", files.source, "--target", files.target, "--out", out,
                                "--fps", "120", "--streams", "3", "--connections", "2"});
  ASSERT_EQ(run.exit_code, 0) << run.output;
  EXPECT_THAT(run.output, HasSubstr("on 3 streams over 2 connections to"));
  EXPECT_EQ(server.service().stream_peers().size(), 2u);
  EXPECT_THAT(run.output, HasSubstr("p50_ms"));
  EXPECT_THAT(run.output, HasSubstr("p99_ms"));
  EXPECT_THAT(run.output, HasSubstr("dropped"));
  EXPECT_THAT(run.output, HasSubstr("\n2 "));
  EXPECT_THAT(run.output, HasSubstr("\nall "));
  auto written = ReadMotionFile(out);
  ASSERT_TRUE(written.ok()) << written.status();
  EXPECT_EQ(written->motion.frame_count(), 24);
  // Frame Time is written exactly; 1 / (1 / 120) in double is within a few eps of 120.
  EXPECT_NEAR(written->motion.fps, 120.0, 1e-6);
}

}  // namespace
}  // namespace retarget
