// End-to-end tests of client/retarget_client.cc against the fake service over
// loopback (tests/client/fake_retargeter.h).
#include "client/load_generator.h"
#include "client/retarget_client.h"

#include <chrono>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/procedural.h"
#include "tests/client/fake_retargeter.h"
#include "tests/float_bounds.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

std::unique_ptr<RetargetClient> MakeClient(const std::string& address,
                                           const std::string& token = "") {
  ClientOptions options;
  options.address = address;
  options.token = token;
  options.connect_timeout_s = 5;
  options.rpc_timeout_s = 30;
  auto client = RetargetClient::Create(options);
  EXPECT_TRUE(client.ok()) << client.status();
  return std::move(*client);
}

struct Inputs {
  SessionSpec spec;
  Motion motion;
};

Inputs MakeInputs(int frames) {
  Inputs inputs;
  inputs.spec.model = "echo";
  inputs.spec.source = MakeHumanoid(HumanoidProportions());
  HumanoidProportions tall;
  tall.scale = 1.2;
  Skeleton target = MakeHumanoid(tall);
  target.joints.pop_back();  // the target differs in joint count too
  inputs.spec.target = target;
  inputs.motion = *MakeProceduralMotion(inputs.spec.source, "walk", frames, 30.0);
  return inputs;
}

// What the wire does to an echoed value: float32 rounding on the way to the fake, none
// on the way back (it returns the float32 it received, exactly representable in double).
// A root translation is then within u|x| per component, so its error's length within
// u|x| (bounded by 2u|x|). A rotation is normalised in double on each side: its dot with
// the sent one differs from 1 by second order in u (about 1e-14); 4u, the first-order
// bound of its four components' rounding, is a generous bound.
double WireTranslationBound(const glm::dvec3& sent) {
  return testing::OpsBound(2, glm::length(sent));
}
constexpr double kWireRotationBound = 4 * testing::kFloat32Roundoff;

// The fake copies rotations by joint name: target joint j has source joint j's.
void ExpectEchoed(const Motion& source, const Motion& answer, const Skeleton& target) {
  ASSERT_EQ(answer.frame_count(), source.frame_count());
  ASSERT_EQ(answer.joint_count, target.size());
  for (int f = 0; f < answer.frame_count(); ++f) {
    EXPECT_LE(glm::length(answer.translation(f, 0) - source.translation(f, 0)),
              WireTranslationBound(source.translation(f, 0)));
    for (int j = 0; j < target.size(); ++j) {
      EXPECT_NEAR(std::abs(glm::dot(answer.rotation(f, j), source.rotation(f, j))), 1.0,
                  kWireRotationBound);
    }
  }
}

TEST(ClientEndToEnd, Models) {
  testing::FakeServer server;
  auto client = MakeClient(server.address());
  ASSERT_TRUE(client->Connect().ok());
  auto models = client->Models();
  ASSERT_TRUE(models.ok()) << models.status();
  ASSERT_EQ(models->models_size(), 1);
  EXPECT_EQ(models->models(0).name(), "echo");
}

TEST(ClientEndToEnd, HealthWithHealthService) {
  testing::FakeServer server;
  auto health = MakeClient(server.address())->Health();
  ASSERT_TRUE(health.ok()) << health.status();
  EXPECT_TRUE(health->serving);
  EXPECT_EQ(health->status, "SERVING");
  EXPECT_EQ(health->checked_with, "grpc.health.v1");
  EXPECT_EQ(health->models, 1);
  EXPECT_EQ(health->ready_versions, 1);
}

TEST(ClientEndToEnd, HealthFallsBackToListModels) {
  testing::FakeOptions options;
  options.health_service = false;
  testing::FakeServer server(options);
  auto health = MakeClient(server.address())->Health();
  ASSERT_TRUE(health.ok()) << health.status();
  EXPECT_TRUE(health->serving);
  EXPECT_EQ(health->checked_with, "ListModels");
}

TEST(ClientEndToEnd, Clip) {
  testing::FakeServer server;
  const Inputs inputs = MakeInputs(20);
  auto result = MakeClient(server.address())->Clip(inputs.spec, inputs.motion, 30.0);
  ASSERT_TRUE(result.ok()) << result.status();
  EXPECT_EQ(result->session.device(), "fake");
  EXPECT_EQ(result->target.size(), inputs.spec.target->size());
  EXPECT_EQ(result->motion.fps, 30.0);
  ExpectEchoed(inputs.motion, result->motion, result->target);
}

TEST(ClientEndToEnd, TokenIsSentAsBearerMetadata) {
  testing::FakeOptions options;
  options.required_token = "s3cret";
  testing::FakeServer server(options);
  auto denied = MakeClient(server.address())->Models();
  ASSERT_FALSE(denied.ok());
  EXPECT_EQ(denied.status().code(), absl::StatusCode::kUnauthenticated);
  EXPECT_THAT(std::string(denied.status().message()), HasSubstr(server.address()));
  EXPECT_TRUE(MakeClient(server.address(), "s3cret")->Models().ok());
  EXPECT_EQ(server.service().last_auth_ok, 1);
  const Inputs inputs = MakeInputs(3);
  StreamOptions stream;
  stream.session = inputs.spec;
  stream.source_motion = inputs.motion;
  stream.fps = 300;
  auto report = MakeClient(server.address(), "s3cret")->Stream(stream);
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_TRUE(report->status.ok()) << report->status;
  auto refused = MakeClient(server.address(), "wrong")->Stream(stream);
  EXPECT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kUnauthenticated);
}

TEST(ClientEndToEnd, Stream) {
  testing::FakeServer server;
  const Inputs inputs = MakeInputs(30);
  StreamOptions options;
  options.session = inputs.spec;
  options.source_motion = inputs.motion;
  options.fps = 120;
  auto client = MakeClient(server.address());
  const auto start = std::chrono::steady_clock::now();
  auto report = client->Stream(options);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  ASSERT_TRUE(report.ok()) << report.status();
  EXPECT_TRUE(report->status.ok()) << report->status;
  EXPECT_EQ(report->frames_sent, 30);
  EXPECT_EQ(report->answered, 30);
  EXPECT_EQ(report->missing, 0);
  EXPECT_EQ(report->out_of_order, 0);
  EXPECT_EQ(report->latency_ms.count(), 30);
  EXPECT_GE(seconds, 29 / 120.0);  // paced, not sent at once
  EXPECT_EQ(report->result.motion.fps, 120.0);
  ExpectEchoed(inputs.motion, report->result.motion, report->result.target);
}

// A stream of `inputs` at `fps`.
StreamOptions StreamOf(const Inputs& inputs, double fps) {
  StreamOptions options;
  options.session = inputs.spec;
  options.source_motion = inputs.motion;
  options.fps = fps;
  return options;
}

// A stream of `inputs` at 100 fps whose answers are late after 3 periods
// (30 ms), every latency recorded.
StreamOptions LateCountingStream(const Inputs& inputs) {
  StreamOptions options = StreamOf(inputs, 100);
  options.late_periods = 3;
  options.keep_latencies = true;
  return options;
}

// Every one of `frames` answers came 40 ms (the fake's delay) after capture.
void ExpectEveryAnswerLate(const StreamReport& report, int frames) {
  EXPECT_EQ(report.answered, frames);
  EXPECT_EQ(report.late, frames);
  EXPECT_EQ(report.dropped(), frames);
  EXPECT_EQ(report.out_of_order, 0);
  // sleep_for sleeps at least the fake's 40 ms; the server's figure is whole microseconds
  // truncated (39: room for that), the client's counts from the capture slot, earlier.
  EXPECT_GE(report.latency_ms.Percentile(50), 40.0);
  EXPECT_GE(report.server_latency_ms.Percentile(50), 39.0);
  // keep_latencies: one entry per frame index, the same samples as latency_ms.
  ASSERT_EQ(report.frame_latency_ms.size(), static_cast<size_t>(frames));
  for (double ms : report.frame_latency_ms) EXPECT_GE(ms, 40.0);
}

// Frames the server names as skipped are counted as such (not missing, not
// out of order), and the kept result holds the answer before each, so it
// still has one frame per input frame. Both clients: the one-stream client and
// the load generator; the queue policy asked for reaches the server.
TEST(ClientEndToEnd, SkippedFramesAreCountedAndHoldThePreviousAnswer) {
  testing::FakeOptions fake;
  fake.skip_period = 3;  // frames 1, 4, 7, ...
  testing::FakeServer server(fake);
  const Inputs inputs = MakeInputs(12);
  StreamOptions options = StreamOf(inputs, 120);
  options.keep_latencies = true;
  options.skip_late = true;
  auto one = MakeClient(server.address())->Stream(options);
  ASSERT_TRUE(one.ok()) << one.status();
  EXPECT_EQ(server.service().last_queue_policy, v1::QUEUE_POLICY_SKIP_LATE);
  ClientOptions client_options;
  client_options.address = server.address();
  options.skip_late = false;
  const std::vector<StreamReport> many = RunConcurrentStreams(client_options, options, 2);
  EXPECT_EQ(server.service().last_queue_policy, v1::QUEUE_POLICY_ANSWER_ALL);
  const StreamReport* reports[] = {&*one, &many.at(0), &many.at(1)};
  for (const StreamReport* report : reports) {
    EXPECT_TRUE(report->status.ok()) << report->status;
    EXPECT_EQ(report->frames_sent, 12);
    EXPECT_EQ(report->answered, 8);
    EXPECT_EQ(report->skipped, 4);
    EXPECT_EQ(report->missing, 0);
    EXPECT_EQ(report->out_of_order, 0);
    EXPECT_EQ(report->dropped(), report->late + 4);
    ASSERT_EQ(report->frame_latency_ms.size(), 12u);
    for (int f = 0; f < 12; ++f) {
      if (f % 3 == 1) {
        EXPECT_EQ(report->frame_latency_ms[f], -2.0) << f;
      } else {
        EXPECT_GE(report->frame_latency_ms[f], 0.0) << f;
      }
    }
  }
  for (const StreamReport* report : {reports[0], reports[1]}) {
    const Motion& result = report->result.motion;
    ASSERT_EQ(result.frame_count(), 12);
    for (int f = 0; f < 12; ++f) {
      const int held = f % 3 == 1 ? f - 1 : f;  // the fake echoes frame `held`
      EXPECT_LE(glm::length(result.translation(f, 0) - inputs.motion.translation(held, 0)),
                WireTranslationBound(inputs.motion.translation(held, 0)))
          << f;
    }
  }
  EXPECT_THAT(FormatStreamTable(many), HasSubstr("skipped"));
}

TEST(ClientEndToEnd, SlowAnswersCountAsLate) {
  testing::FakeOptions fake;
  fake.answer_delay_ms = 40;  // > 3 periods of 10 ms
  testing::FakeServer server(fake);
  auto report = MakeClient(server.address())->Stream(LateCountingStream(MakeInputs(5)));
  ASSERT_TRUE(report.ok()) << report.status();
  ExpectEveryAnswerLate(*report, 5);
  EXPECT_LE(report->schedule_start, std::chrono::steady_clock::now());
}

TEST(ClientEndToEnd, ConcurrentStreams) {
  testing::FakeServer server;
  ClientOptions client_options;
  client_options.address = server.address();
  const auto reports = RunConcurrentStreams(client_options, StreamOf(MakeInputs(12), 120), 4);
  ASSERT_EQ(reports.size(), 4u);
  for (const StreamReport& report : reports) {
    EXPECT_TRUE(report.status.ok()) << report.status;
    EXPECT_EQ(report.answered, 12);
  }
  EXPECT_EQ(reports[0].result.motion.frame_count(), 12);
  EXPECT_EQ(reports[1].result.motion.frame_count(), 0);  // only stream 0 keeps frames
  EXPECT_EQ(server.service().streams_opened, 4);
  EXPECT_EQ(server.service().stream_peers().size(), 4u) << "each stream on its own connection";
  const std::string table = FormatStreamTable(reports);
  EXPECT_THAT(table, HasSubstr("p95_ms"));
  EXPECT_THAT(table, HasSubstr("\nall "));
  EXPECT_THAT(table, HasSubstr("\n3 "));
}

// A stage's performers over fewer connections than streams: stream i on
// connection i % C, every stream whole, and only C client addresses seen.
TEST(ClientEndToEnd, ConcurrentStreamsShareConnections) {
  for (const auto& [connections, peers] : std::vector<std::pair<int, size_t>>{{1, 1}, {2, 2}}) {
    testing::FakeServer server;
    ClientOptions client_options;
    client_options.address = server.address();
    const auto reports =
        RunConcurrentStreams(client_options, StreamOf(MakeInputs(8), 120), 5, connections);
    ASSERT_EQ(reports.size(), 5u);
    for (const StreamReport& report : reports) {
      EXPECT_TRUE(report.status.ok()) << report.status;
      EXPECT_EQ(report.answered, 8);
      EXPECT_EQ(report.out_of_order, 0);
    }
    EXPECT_EQ(reports[0].result.motion.frame_count(), 8);
    EXPECT_EQ(server.service().streams_opened, 5);
    EXPECT_EQ(server.service().stream_peers().size(), peers) << connections << " connections";
  }
}

// The load generator's event loop keeps each stream's accounting apart: every
// answer of every stream is late.
TEST(ClientEndToEnd, ConcurrentStreamsCountLateAnswersPerStream) {
  testing::FakeOptions fake;
  fake.answer_delay_ms = 40;
  testing::FakeServer server(fake);
  ClientOptions client_options;
  client_options.address = server.address();
  const auto reports = RunConcurrentStreams(client_options, LateCountingStream(MakeInputs(6)), 3);
  ASSERT_EQ(reports.size(), 3u);
  for (const StreamReport& report : reports) {
    ASSERT_TRUE(report.status.ok()) << report.status;
    EXPECT_EQ(report.frames_sent, 6);
    ExpectEveryAnswerLate(report, 6);
  }
}

// A session the server refuses ends each stream with the server's error (the
// event loop's open path), and nothing is sent.
TEST(ClientEndToEnd, ConcurrentStreamsReportTheServersRefusal) {
  testing::FakeOptions fake;
  fake.required_token = "secret";
  testing::FakeServer server(fake);
  ClientOptions client_options;
  client_options.address = server.address();
  client_options.token = "wrong";
  const auto reports = RunConcurrentStreams(client_options, StreamOf(MakeInputs(4), 120), 2);
  ASSERT_EQ(reports.size(), 2u);
  for (const StreamReport& report : reports) {
    EXPECT_EQ(report.status.code(), absl::StatusCode::kUnauthenticated) << report.status;
    EXPECT_EQ(report.frames_sent, 0);
  }
}

// A stream that cannot be paced is refused before anything is sent, by the
// one-stream client and by the load generator alike (StreamOpenRequest).
TEST(ClientEndToEnd, ZeroFpsIsRefusedBeforeSending) {
  testing::FakeServer server;
  const StreamOptions options = StreamOf(MakeInputs(3), 0.0);
  auto one = MakeClient(server.address())->Stream(options);
  EXPECT_EQ(one.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(one.status().message()), HasSubstr("stream fps must be positive"));
  ClientOptions client_options;
  client_options.address = server.address();
  for (const StreamReport& report : RunConcurrentStreams(client_options, options, 2)) {
    EXPECT_EQ(report.status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(report.status.message()), HasSubstr("stream fps must be positive"));
    EXPECT_EQ(report.frames_sent, 0);
  }
  EXPECT_EQ(server.service().streams_opened, 0);
}

TEST(ClientEndToEnd, NoModelIsRefusedBeforeSending) {
  testing::FakeServer server;
  const Inputs inputs = MakeInputs(2);
  StreamOptions options;
  options.session = inputs.spec;
  options.session.model = "";
  options.source_motion = inputs.motion;
  auto report = MakeClient(server.address())->Stream(options);
  ASSERT_FALSE(report.ok());
  EXPECT_THAT(std::string(report.status().message()), HasSubstr("no model named"));
  EXPECT_EQ(server.service().streams_opened, 0);
}

TEST(ClientEndToEnd, UnreachableServer) {
  ClientOptions options;
  options.address = "127.0.0.1:1";
  options.connect_timeout_s = 2;
  auto client = RetargetClient::Create(options);
  ASSERT_TRUE(client.ok());
  const auto start = std::chrono::steady_clock::now();
  const absl::Status status = (*client)->Connect();
  // The 2 s connect timeout plus a second for a loaded machine.
  EXPECT_LT(std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), 3.0);
  EXPECT_EQ(status.code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(status.message()), HasSubstr("127.0.0.1:1"));
}

}  // namespace
}  // namespace retarget
