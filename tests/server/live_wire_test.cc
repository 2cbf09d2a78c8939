// StreamStage (server/live_wire.h): a stage's performers answered as their own
// streams would be, its limits and its errors.
#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>
#include <memory>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <grpcpp/grpcpp.h>

#include "model/core/motion_io.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/server/server_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

class StageTest : public testing::ServerTest {};

// Three performers on different bodies, onto different characters.
struct Cast {
  std::vector<Animation> sources;
  std::vector<v1::OpenSession> opens;
};
Cast ThreePerformers(const std::string& model, int frames) {
  Cast cast;
  const char* const bodies[3][2] = {
      {"average", "tall"}, {"short_legs", "average"}, {"child", "long_arms"}};
  for (const auto& body : bodies) {
    cast.sources.push_back(testing::ProceduralClip(body[0], "walk", frames));
    const Skeleton target = testing::ProceduralClip(body[1], "walk", 1).skeleton;
    cast.opens.push_back(testing::MakeOpen(model, cast.sources.back(), target));
  }
  return cast;
}

v1::StageRequest OpenStageRequest(const std::vector<v1::OpenSession>& opens) {
  v1::StageRequest request;
  request.mutable_open();  // set even with no performers
  for (const v1::OpenSession& open : opens) *request.mutable_open()->add_performers() = open;
  return request;
}

v1::StageRequest TickRequest(const std::vector<Animation>& sources, int frame) {
  v1::StageRequest request;
  for (const Animation& source : sources) {
    *request.mutable_frame()->add_performers() = testing::MakeFrame(source.motion, frame);
  }
  return request;
}

struct StageResult {
  grpc::Status status;
  std::vector<v1::StageResponse> responses;  // the opened answer first
};

// Writes `requests`, half-closes, reads every answer.
StageResult RunStage(v1::Retargeter::Stub* stub, const std::vector<v1::StageRequest>& requests) {
  StageResult result;
  grpc::ClientContext context;
  auto stage = stub->StreamStage(&context);
  std::thread reader([&] {
    v1::StageResponse response;
    while (stage->Read(&response)) result.responses.push_back(response);
  });
  for (const v1::StageRequest& request : requests) {
    if (!stage->Write(request)) break;
  }
  stage->WritesDone();
  reader.join();
  result.status = stage->Finish();
  return result;
}

// Each performer's answers are the ones its own Stream gets: bit for bit for a
// stage of one (the same batch of one), and within float32 rounding for three
// (their steps one batch of three, a stream's alone a batch of one: the GEMMs
// may sum in another order: 2e-6 over 40 frames measured for the contractive
// network on another path, 0 here on a Zen 5; a wrong pose or another
// performer's frame would be ~1e-1).
TEST_F(StageTest, EachPerformerIsAnsweredAsItsOwnStreamWouldBe) {
  ASSERT_TRUE(testing::SaveTinyModel(models_dir_, "calm", 7, 1, testing::kCalmWeightNoise).ok());
  StartServer();
  constexpr int kFrames = 30;
  const Cast cast = ThreePerformers("calm", kFrames);
  std::vector<testing::StreamResult> alone;
  for (int p = 0; p < 3; ++p) {
    alone.push_back(
        testing::RunStream(stub_.get(), cast.opens[p], cast.sources[p].motion, kFrames));
    ASSERT_TRUE(alone.back().status.ok()) << alone.back().status.error_message();
  }
  for (const int performers : {1, 3}) {
    SCOPED_TRACE(performers);
    const std::vector<v1::OpenSession> opens(cast.opens.begin(), cast.opens.begin() + performers);
    const std::vector<Animation> sources(cast.sources.begin(), cast.sources.begin() + performers);
    std::vector<v1::StageRequest> requests = {OpenStageRequest(opens)};
    for (int f = 0; f < kFrames; ++f) requests.push_back(TickRequest(sources, f));
    const StageResult stage = RunStage(stub_.get(), requests);
    ASSERT_TRUE(stage.status.ok()) << stage.status.error_message();
    ASSERT_EQ(stage.responses.size(), 1u + kFrames);
    ASSERT_TRUE(stage.responses[0].has_opened());
    ASSERT_EQ(stage.responses[0].opened().performers_size(), performers);
    double worst = 0.0;
    for (int p = 0; p < performers; ++p) {
      const v1::SessionOpened& opened = stage.responses[0].opened().performers(p);
      EXPECT_EQ(opened.target().SerializeAsString(), alone[p].opened.target().SerializeAsString());
      EXPECT_EQ(opened.answer_deadline_us(), alone[p].opened.answer_deadline_us());
      for (int f = 0; f < kFrames; ++f) {
        const v1::RetargetedStageFrame& tick = stage.responses[1 + f].frame();
        ASSERT_EQ(tick.performers_size(), performers);
        const v1::RetargetedFrame& got = tick.performers(p);
        const v1::RetargetedFrame& want = alone[p].frames[f];
        EXPECT_EQ(got.input_index(), f);
        EXPECT_EQ(got.capture_time_us(), want.capture_time_us());
        ASSERT_EQ(got.rotations_size(), want.rotations_size());
        for (int j = 0; j < got.rotations_size(); ++j) {
          const v1::Quat& q = want.rotations(j);
          const double d =
              testing::QuatDistance(got.rotations(j), glm::dquat(q.w(), q.x(), q.y(), q.z()));
          worst = std::max(worst, d);
          if (performers == 1) {
            EXPECT_EQ(got.rotations(j).SerializeAsString(), q.SerializeAsString());
          }
        }
        if (performers == 1) {
          EXPECT_EQ(got.root_translation().SerializeAsString(),
                    want.root_translation().SerializeAsString());
        }
      }
    }
    EXPECT_LT(worst, 1e-5);
    std::cout << "[ a stage of " << performers << " vs each performer's own stream: max " << worst
              << " ]\n";
  }
  EXPECT_TRUE(WaitNoOpenStreams());
}

TEST_F(StageTest, BadOpensAndFramesAreRefusedNamingThem) {
  ServerOptions options;
  options.max_streams = 4;
  StartServer(options);
  const Cast cast = ThreePerformers("tiny", 3);
  auto expect_error = [&](const std::vector<v1::StageRequest>& requests, grpc::StatusCode code,
                          const std::string& text) {
    const StageResult result = RunStage(stub_.get(), requests);
    EXPECT_EQ(result.status.error_code(), code) << result.status.error_message();
    EXPECT_THAT(result.status.error_message(), HasSubstr(text));
    return result;
  };
  const v1::StageRequest open = OpenStageRequest(cast.opens);

  expect_error({v1::StageRequest()}, grpc::StatusCode::INVALID_ARGUMENT,
               "empty StageRequest (set open, frame or reset)");
  expect_error({OpenStageRequest({})}, grpc::StatusCode::INVALID_ARGUMENT,
               "open.performers: empty stage");
  expect_error({TickRequest(cast.sources, 0)}, grpc::StatusCode::INVALID_ARGUMENT,
               "frame: sent before the open message");

  v1::StageRequest other_fps = open;
  other_fps.mutable_open()->mutable_performers(2)->set_fps(60);
  expect_error({other_fps}, grpc::StatusCode::INVALID_ARGUMENT,
               "open.performers[2].fps: 60, performers[0] has 30");
  v1::StageRequest other_policy = open;
  other_policy.mutable_open()->mutable_performers(1)->set_queue_policy(v1::QUEUE_POLICY_ANSWER_ALL);
  expect_error({other_policy}, grpc::StatusCode::INVALID_ARGUMENT,
               "open.performers[1].queue_policy: QUEUE_POLICY_ANSWER_ALL");
  v1::StageRequest unknown = open;
  unknown.mutable_open()->mutable_performers(1)->set_model("nope");
  expect_error({unknown}, grpc::StatusCode::NOT_FOUND, "open.performers[1].model: ");
  expect_error({unknown}, grpc::StatusCode::NOT_FOUND, "nope");
  v1::StageRequest no_target = open;
  no_target.mutable_open()->mutable_performers(2)->clear_target();
  expect_error({no_target}, grpc::StatusCode::INVALID_ARGUMENT, "open.performers[2].target");

  // Each performer is a stream of --max-streams (4).
  v1::StageRequest five = open;
  for (int p = 0; p < 2; ++p) *five.mutable_open()->add_performers() = cast.opens[p];
  expect_error({five}, grpc::StatusCode::RESOURCE_EXHAUSTED,
               "5 performers, more than the server's limit of 4 streams");

  // The places are checked before any performer is opened: with one place
  // held, a 4-performer stage is refused for its places, not for the unknown
  // model of its last performer (which an open would have found).
  {
    testing::ClientStream held(stub_.get(), cast.opens[0] /* a Stream's open */);
    ASSERT_TRUE(held.is_open());
    v1::StageRequest four = open;
    *four.mutable_open()->add_performers() = cast.opens[0];
    four.mutable_open()->mutable_performers(3)->set_model("nope");
    expect_error({four}, grpc::StatusCode::RESOURCE_EXHAUSTED, "the stage's 4 performers");
  }

  // The answers before a bad tick come first.
  v1::StageRequest short_tick = TickRequest(cast.sources, 1);
  short_tick.mutable_frame()->mutable_performers()->RemoveLast();
  StageResult result = expect_error({open, TickRequest(cast.sources, 0), short_tick},
                                    grpc::StatusCode::INVALID_ARGUMENT,
                                    "frame.performers: 2 frames, the stage has 3");
  ASSERT_EQ(result.responses.size(), 2u);
  EXPECT_EQ(result.responses[1].frame().performers_size(), 3);

  v1::StageRequest bad_rotation = TickRequest(cast.sources, 2);
  bad_rotation.mutable_frame()->mutable_performers(1)->mutable_rotations(4)->set_w(1.7f);
  expect_error({open, bad_rotation}, grpc::StatusCode::INVALID_ARGUMENT,
               "frame.performers[1][index 2].rotations[4]");
  expect_error({open, open}, grpc::StatusCode::INVALID_ARGUMENT, "open: stage already open");

  // A reset starts every performer afresh: the first tick again answers as at first.
  v1::StageRequest reset;
  reset.mutable_reset();
  result = RunStage(stub_.get(), {open, TickRequest(cast.sources, 0), TickRequest(cast.sources, 1),
                                  reset, TickRequest(cast.sources, 0)});
  ASSERT_TRUE(result.status.ok()) << result.status.error_message();
  ASSERT_EQ(result.responses.size(), 4u);
  for (int p = 0; p < 3; ++p) {
    v1::RetargetedFrame first = result.responses[1].frame().performers(p);
    v1::RetargetedFrame again = result.responses[3].frame().performers(p);
    first.clear_server_latency_us();
    again.clear_server_latency_us();
    EXPECT_EQ(again.SerializeAsString(), first.SerializeAsString()) << "performer " << p;
  }

  // A stage of three holds three of the four streams while it is open: one
  // Stream more fits, a second does not; closed, it frees all three.
  EXPECT_TRUE(WaitNoOpenStreams());
  grpc::ClientContext context;
  auto stage = stub_->StreamStage(&context);
  ASSERT_TRUE(stage->Write(open));
  v1::StageResponse opened;
  ASSERT_TRUE(stage->Read(&opened));
  ASSERT_TRUE(opened.has_opened());
  testing::ClientStream fourth(stub_.get(), cast.opens[0]);
  EXPECT_TRUE(fourth.is_open());
  testing::ClientStream fifth(stub_.get(), cast.opens[0]);
  EXPECT_FALSE(fifth.is_open());
  EXPECT_EQ(fifth.Finish().error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_TRUE(fourth.Finish().ok());
  stage->WritesDone();
  EXPECT_FALSE(stage->Read(&opened));
  EXPECT_TRUE(stage->Finish().ok());
  EXPECT_TRUE(WaitNoOpenStreams());
  // Opened while a stream holds one of the four, a stage of four is refused.
  testing::ClientStream one(stub_.get(), cast.opens[0]);
  ASSERT_TRUE(one.is_open());
  v1::StageRequest four = open;
  *four.mutable_open()->add_performers() = cast.opens[0];
  expect_error({four}, grpc::StatusCode::RESOURCE_EXHAUSTED,
               "too many open streams (limit 4): the stage's 4 performers");
  EXPECT_TRUE(one.Finish().ok());
  EXPECT_TRUE(WaitNoOpenStreams());
}

// `retarget-client stream --stage`: N performers over one StreamStage call,
// each reported as a stream, every frame answered; performer 0 writes OUT.
TEST_F(StageTest, TheClientStreamsAStageOverOneCall) {
  StartServer();
  std::string log;
  const std::string data = testing::GeneratedClipsDir(&log);
  ASSERT_FALSE(data.empty()) << log;
  const std::string bin = testing::BinDir();
  const std::string command =
      bin + "/retarget-client --server 127.0.0.1:" + std::to_string(server_->port()) +
      " stream --model tiny --source " + data + "/average/walk.bvh --target " + data +
      "/tall/squat.bvh --fps 120 --streams 3 --stage --out " + data + "/out.bvh";
  ASSERT_EQ(testing::RunShell(command, &log), 0) << log;
  EXPECT_THAT(log, HasSubstr("as a stage of 3 performers"));
  // stream frames answered late skipped missing ...: every row 40 sent, 40 answered.
  for (const std::string row : {"\n0 ", "\n1 ", "\n2 "}) {
    const size_t at = log.find(row);
    ASSERT_NE(at, std::string::npos) << log;
    std::istringstream fields(log.substr(at + 1));
    std::string name;
    int sent = 0, answered = 0;
    fields >> name >> sent >> answered;
    EXPECT_EQ(sent, 40) << log;
    EXPECT_EQ(answered, 40) << log;
  }
  EXPECT_THAT(log, HasSubstr("OK"));
  absl::StatusOr<Animation> out = ReadMotionFile(data + "/out.bvh");
  ASSERT_TRUE(out.ok()) << out.status();
  EXPECT_EQ(out->motion.frame_count(), 40);
  // --connections has no meaning for one call.
  EXPECT_NE(testing::RunShell(command + " --connections 2", &log), 0);
  EXPECT_THAT(log, HasSubstr("--stage sends every performer over one call"));
  std::filesystem::remove_all(data);
  EXPECT_TRUE(WaitNoOpenStreams());
}

// Overloaded (every tick sent at once onto a 33 us deadline), a stage skips
// whole ticks: each performer's answers name the same skipped indices, every
// tick is answered or named once, and the newest is answered.
TEST_F(StageTest, AnOverloadedStageSkipsWholeTicks) {
  ServerOptions options;
  options.answer_deadline_periods = 1e-3;
  StartServer(options);
  constexpr int kTicks = 60;
  const Cast cast = ThreePerformers("tiny", kTicks);
  std::vector<v1::StageRequest> requests = {OpenStageRequest(cast.opens)};
  for (int f = 0; f < kTicks; ++f) requests.push_back(TickRequest(cast.sources, f));
  const StageResult stage = RunStage(stub_.get(), requests);
  ASSERT_TRUE(stage.status.ok()) << stage.status.error_message();
  std::vector<int> seen(kTicks, 0);
  int skipped = 0;
  for (size_t r = 1; r < stage.responses.size(); ++r) {
    const v1::RetargetedStageFrame& tick = stage.responses[r].frame();
    ASSERT_EQ(tick.performers_size(), 3);
    for (int p = 1; p < 3; ++p) {
      EXPECT_EQ(tick.performers(p).input_index(), tick.performers(0).input_index());
      EXPECT_EQ(std::vector<int64_t>(tick.performers(p).skipped_input_indices().begin(),
                                     tick.performers(p).skipped_input_indices().end()),
                std::vector<int64_t>(tick.performers(0).skipped_input_indices().begin(),
                                     tick.performers(0).skipped_input_indices().end()));
    }
    for (const int64_t index : tick.performers(0).skipped_input_indices()) {
      ++seen.at(index);
      ++skipped;
    }
    ++seen.at(tick.performers(0).input_index());
  }
  EXPECT_EQ(std::count(seen.begin(), seen.end(), 1), kTicks);
  EXPECT_EQ(stage.responses.back().frame().performers(0).input_index(), kTicks - 1);
  EXPECT_GT(skipped, 0);
  std::cout << "[ " << skipped << " of " << kTicks << " ticks skipped ]\n";
}

}  // namespace
}  // namespace retarget
