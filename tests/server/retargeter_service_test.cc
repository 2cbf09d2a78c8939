// The service's limits (open streams, message size) and its scheduling: a
// long RetargetClip is stepped in slices between the streams' batches.
#include <algorithm>
#include <cmath>
#include <iostream>
#include <atomic>
#include <chrono>
#include <filesystem>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <future>
#include <limits>

#include <grpcpp/grpcpp.h>

#include "server/metrics.h"
#include "server/model_repository.h"
#include "server/retargeter_service.h"
#include "server/session.h"
#include "server/session_request.h"
#include "server/step_batcher.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/server/server_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;

class RetargeterServiceTest : public testing::ServerTest {
 protected:
  bool WaitOpenStreams(int count) {
    for (int i = 0; i < 200 && server_->open_streams() != count; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return server_->open_streams() == count;
  }
};

v1::RetargetClipRequest ClipRequest(const v1::OpenSession& open, const Motion& motion) {
  v1::RetargetClipRequest request;
  *request.mutable_session() = open;
  for (int f = 0; f < motion.frame_count(); ++f) *request.add_frames() = testing::MakeFrame(motion, f);
  return request;
}

TEST_F(RetargeterServiceTest, ServerMaxStreamsGivesResourceExhaustedAndOthersGoOn) {
  ServerOptions options;
  options.max_streams = 2;
  StartServer(options);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(10);
  const Motion& source = walk.source.motion;
  const v1::OpenSession& open = walk.open;

  testing::ClientStream first(stub_.get(), open);
  testing::ClientStream second(stub_.get(), open);
  ASSERT_TRUE(first.is_open() && second.is_open());
  {
    testing::ClientStream third(stub_.get(), open);
    EXPECT_FALSE(third.is_open());
    const grpc::Status refused = third.Finish();
    EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(refused.error_message(), HasSubstr("too many open streams (limit 2)"));
  }
  // The open ones keep being served while the limit holds.
  EXPECT_TRUE(first.SendAndReceive(source, 0, 5));
  EXPECT_TRUE(second.SendAndReceive(source, 0, 5));
  // A closed stream frees its place.
  EXPECT_TRUE(first.Finish().ok());
  ASSERT_TRUE(WaitOpenStreams(1));
  testing::StreamResult next = testing::RunStream(stub_.get(), open, source, 3);
  EXPECT_TRUE(next.status.ok()) << next.status.error_message();
  EXPECT_EQ(next.frames.size(), 3u);
  EXPECT_TRUE(second.SendAndReceive(source, 5, 10));
  EXPECT_TRUE(second.Finish().ok());
}

// A client that has read one call's status may open the next in its place at
// once: the server gives a call's streams back before its status goes out, not
// in OnDone after it (a retry at the limit was refused now and then).
TEST_F(RetargeterServiceTest, ServerFreesACallsStreamBeforeItsStatusGoesOut) {
  ServerOptions options;
  options.max_streams = 1;
  StartServer(options);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(2);
  for (int call = 0; call < 100; ++call) {
    testing::ClientStream stream(stub_.get(), walk.open);
    ASSERT_TRUE(stream.is_open()) << "call " << call << ": " << stream.Finish().error_message();
    if (call % 2 == 0) {  // answered, then half-closed: OK
      ASSERT_TRUE(stream.SendAndReceive(walk.source.motion, 0, 1)) << "call " << call;
      ASSERT_TRUE(stream.Finish().ok()) << "call " << call;
    } else {  // ended by the server: an empty message
      ASSERT_TRUE(stream.Send(v1::StreamRequest()));
      ASSERT_EQ(stream.Finish().error_code(), grpc::StatusCode::INVALID_ARGUMENT)
          << "call " << call;
    }
  }
}

TEST_F(RetargeterServiceTest, ServerRefusesAMessageOverMaxMessageBytesAndKeepsServing) {
  ServerOptions options;
  options.max_message_bytes = 64 * 1024;
  StartServer(options);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(400);
  const Motion& source = walk.source.motion;
  const v1::OpenSession& open = walk.open;

  const v1::RetargetClipRequest big = ClipRequest(open, source);
  ASSERT_GT(big.ByteSizeLong(), 64u * 1024u);
  v1::RetargetClipResponse response;
  grpc::Status status;
  {
    grpc::ClientContext context;
    status = stub_->RetargetClip(&context, big, &response);
  }
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(status.error_message(), HasSubstr("larger than max"));
  std::cout << "[ clip of " << big.ByteSizeLong() << " bytes: " << status.error_message()
            << " ]\n";

  // On a stream: an open message with a huge skeleton ends that stream only.
  v1::OpenSession huge = open;
  for (int j = 0; j < 5000; ++j) {
    v1::Joint* joint = huge.mutable_source()->add_joints();
    joint->set_name("padding_joint_" + std::to_string(j));
    joint->set_parent(0);
  }
  ASSERT_GT(huge.ByteSizeLong(), 64u * 1024u);
  testing::ClientStream refused(stub_.get(), huge);
  EXPECT_FALSE(refused.is_open());
  status = refused.Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(status.error_message(), HasSubstr("larger than max"));

  testing::StreamResult ok = testing::RunStream(stub_.get(), open, source, 3);
  EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
  EXPECT_EQ(ok.frames.size(), 3u);
  v1::RetargetClipRequest small = big;
  small.mutable_frames()->DeleteSubrange(20, big.frames_size() - 20);
  grpc::ClientContext context;
  EXPECT_TRUE(stub_->RetargetClip(&context, small, &response).ok());
  EXPECT_EQ(response.frames_size(), 20);
  EXPECT_TRUE(WaitNoOpenStreams());
}

// Adds `count` leaf joints under the target's Head (a rig's face or cloth
// bones: they do not change the mapping, only the answer's size).
void AddTargetLeaves(v1::OpenSession* open, int count) {
  v1::Skeleton* target = open->mutable_target();
  int head = -1;
  for (int j = 0; j < target->joints_size(); ++j) {
    if (target->joints(j).name() == "Head") head = j;
  }
  ASSERT_GE(head, 0);
  for (int j = 0; j < count; ++j) {
    v1::Joint* joint = target->add_joints();
    joint->set_name("leaf_" + std::to_string(j));
    joint->set_parent(head);
    joint->mutable_rest_translation()->set_y(1.0f);
    joint->mutable_rest_rotation()->set_w(1.0f);
  }
}

// The answer's size (frames x target joints) is bounded before any work: a
// clip whose answer gRPC could not send is refused at once, without the
// server's memory moving, and the server goes on serving.
TEST_F(RetargeterServiceTest, ServerRefusesAClipWhoseAnswerWouldBeTooLargeBeforeStepping) {
  ServerOptions options;  // 16 MiB messages, 512 joints
  StartServer(options);
  testing::WalkJob walk = testing::AverageWalkOntoTall(20000);
  AddTargetLeaves(&walk.open, 480);
  const v1::RetargetClipRequest request = ClipRequest(walk.open, walk.source.motion);
  ASSERT_LT(request.ByteSizeLong(), static_cast<size_t>(options.max_message_bytes));
  const long rss_before = testing::ResidentKb();
  const Clock::time_point start = Clock::now();
  v1::RetargetClipResponse response;
  grpc::Status status;
  {
    grpc::ClientContext context;
    status = stub_->RetargetClip(&context, request, &response);
  }
  const double seconds = std::chrono::duration<double>(Clock::now() - start).count();
  const long rss_after = testing::ResidentKb();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(status.error_message(), HasSubstr("20000 frames x 502 target joints"));
  EXPECT_THAT(status.error_message(), HasSubstr("--max-message-bytes"));
  // The bound: refused before any frame is stepped, so a few ms here (a stepped
  // clip of this size took 78 s); 1 s holds under ASan and on a loaded machine.
  EXPECT_LT(seconds, 1.0);
#ifndef __SANITIZE_ADDRESS__
  // The server's and the client's copies of the request are in this process's
  // RSS; under ASan its redzones and quarantine inflate them (71 MB measured).
  EXPECT_LT(rss_after - rss_before, 50 * 1024) << "kB";
#endif
  std::cout << "[ refused in " << seconds << " s, RSS " << rss_before << " -> " << rss_after
            << " kB: " << status.error_message() << " ]\n";

  // A clip within the bound is served, and its answer is within the bound.
  testing::WalkJob small = testing::AverageWalkOntoTall(50);
  AddTargetLeaves(&small.open, 480);
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->RetargetClip(&context, ClipRequest(small.open, small.source.motion), &response)
                  .ok());
  ASSERT_EQ(response.frames_size(), 50);
  const int64_t bound = ClipResponseBytesBound(response.session(), 50, 502);
  EXPECT_LE(static_cast<int64_t>(response.ByteSizeLong()), bound);
  // Not far above it either (leaf joints at rest send identity rotations,
  // whose zero components proto3 leaves out, so a quarter is the floor here).
  EXPECT_GT(static_cast<int64_t>(response.ByteSizeLong()), bound / 4);
}

// Skeletons have a size limit (--max-joints), for streams and clips alike;
// the error names it, and the server goes on serving.
TEST_F(RetargeterServiceTest, ServerRefusesSkeletonsOverMaxJoints) {
  ServerOptions options;
  options.max_joints = 100;
  StartServer(options);
  testing::WalkJob walk = testing::AverageWalkOntoTall(10);
  v1::OpenSession big = walk.open;
  AddTargetLeaves(&big, 90);  // 22 + 90 > 100
  testing::ClientStream refused(stub_.get(), big);
  EXPECT_FALSE(refused.is_open());
  const grpc::Status stream_status = refused.Finish();
  EXPECT_EQ(stream_status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(stream_status.error_message(),
              HasSubstr("open.target: 112 joints, more than the limit of 100 (--max-joints)"));
  v1::RetargetClipResponse response;
  {
    grpc::ClientContext context;
    const grpc::Status clip_status =
        stub_->RetargetClip(&context, ClipRequest(big, walk.source.motion), &response);
    EXPECT_EQ(clip_status.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
    EXPECT_THAT(clip_status.error_message(), HasSubstr("session.target: 112 joints"));
  }
  testing::StreamResult ok = testing::RunStream(stub_.get(), walk.open, walk.source.motion, 3);
  EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
  EXPECT_EQ(ok.frames.size(), 3u);
}

// Server options that let a clip of 20,000 frames through.
ServerOptions LongClipOptions() {
  ServerOptions options;
  options.max_clip_frames = 1000000;
  options.max_message_bytes = 64 << 20;
  return options;
}

// A clip long enough to be in progress for a while (20,000 frames: a few
// seconds here), sent from its own thread on a channel without a receive limit.
struct LongClipCall {
  std::unique_ptr<v1::Retargeter::Stub> stub;
  v1::RetargetClipRequest request;
  grpc::Status status;
  v1::RetargetClipResponse response;
  std::thread thread;
  ~LongClipCall() {
    if (thread.joinable()) thread.join();
  }
};

class ClipWorkTest : public RetargeterServiceTest {
 protected:
  // Starts `call` and waits until the server counts it in progress.
  void StartLongClip(LongClipCall* call) {
    grpc::ChannelArguments arguments;
    arguments.SetMaxReceiveMessageSize(-1);
    call->stub = v1::Retargeter::NewStub(grpc::CreateCustomChannel(
        "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials(),
        arguments));
    const testing::WalkJob walk = testing::AverageWalkOntoTall(20000);
    call->request = ClipRequest(walk.open, walk.source.motion);
    call->thread = std::thread([call] {
      grpc::ClientContext context;
      call->status = call->stub->RetargetClip(&context, call->request, &call->response);
    });
    for (int i = 0; i < 500 && server_->open_clips() == 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    ASSERT_EQ(server_->open_clips(), 1);
  }
};

// Clips are open work: a drain (Shutdown with a grace period) lets a clip in
// progress finish instead of cancelling it.
TEST_F(ClipWorkTest, ServerDrainLetsAClipInProgressFinish) {
  StartServer(LongClipOptions());
  LongClipCall clip;
  StartLongClip(&clip);
  server_->Shutdown(std::chrono::seconds(60));
  clip.thread.join();
  EXPECT_TRUE(clip.status.ok()) << clip.status.error_message();
  EXPECT_EQ(clip.response.frames_size(), 20000);
}

// At most --max-clips clips at once; the one over gets RESOURCE_EXHAUSTED
// naming the limit and the one in progress finishes.
TEST_F(ClipWorkTest, ServerLimitsClipsInProgress) {
  ServerOptions options = LongClipOptions();
  options.max_clips = 1;
  StartServer(options);
  LongClipCall first;
  StartLongClip(&first);
  const testing::WalkJob small = testing::AverageWalkOntoTall(10);
  v1::RetargetClipResponse second;
  grpc::ClientContext context;
  const grpc::Status refused =
      first.stub->RetargetClip(&context, ClipRequest(small.open, small.source.motion), &second);
  first.thread.join();
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_THAT(refused.error_message(), HasSubstr("too many clips in progress (limit 1"));
  EXPECT_TRUE(first.status.ok()) << first.status.error_message();
  EXPECT_EQ(first.response.frames_size(), 20000);
  EXPECT_EQ(server_->open_clips(), 0);
}

// The service on its own repository and batcher (not RetargetServer's), so the test
// can hold the inference thread: a clip's frames are decoded there, in slices, not on
// the gRPC callback thread that received it. A clip whose last frame is bad is
// refused only once the inference thread is free; decoded on the callback thread, the
// refusal came back at once.
TEST(ClipDecodeTest, AClipIsDecodedOnTheInferenceThreadNotTheCallbackThread) {
  const std::string models_dir = testing::MakeTempDir();
  ASSERT_TRUE(testing::SaveTinyModel(models_dir, "tiny", 7, 1).ok());
  ModelRepositoryOptions repository_options;
  repository_options.models_dir = models_dir;
  repository_options.device = "cpu";
  repository_options.precision = "fp32";
  absl::StatusOr<std::unique_ptr<ModelRepository>> repository =
      ModelRepository::Create(repository_options);
  ASSERT_TRUE(repository.ok()) << repository.status();
  (*repository)->Start();
  for (int i = 0; i < 500 && !(*repository)->AnyReady(); ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  ASSERT_TRUE((*repository)->AnyReady());
  Metrics metrics;
  StepBatcher batcher(StepBatcherOptions(), &metrics);
  RetargeterService service(repository->get(), &batcher, &metrics, ServiceOptions());
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort("127.0.0.1:0", grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  ASSERT_NE(server, nullptr);

  std::promise<void> release;
  std::shared_future<void> released = release.get_future().share();
  std::promise<void> holding;
  batcher.PostSliced([&holding, released] {
    holding.set_value();
    released.wait();
    return true;
  });
  holding.get_future().wait();

  const testing::WalkJob walk = testing::AverageWalkOntoTall(10);
  v1::RetargetClipRequest request = ClipRequest(walk.open, walk.source.motion);
  request.mutable_frames(9)->mutable_rotations(3)->set_w(std::numeric_limits<float>::quiet_NaN());
  auto stub = v1::Retargeter::NewStub(grpc::CreateChannel(
      "127.0.0.1:" + std::to_string(port), grpc::InsecureChannelCredentials()));
  std::future<grpc::Status> answered = std::async(std::launch::async, [&] {
    grpc::ClientContext context;
    v1::RetargetClipResponse response;
    return stub->RetargetClip(&context, request, &response);
  });
  // Not answered while the inference thread is held (it cannot be, whatever the
  // machine's speed); 300 ms is far longer than the refusal took from the callback thread.
  EXPECT_EQ(answered.wait_for(std::chrono::milliseconds(300)), std::future_status::timeout);
  release.set_value();
  const grpc::Status status = answered.get();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("frames[9]"));
  EXPECT_EQ(metrics.frames_in.load(), 0);  // nothing of the refused clip was counted in

  server->Shutdown();
  batcher.Stop();
  (*repository)->Stop();
  std::filesystem::remove_all(models_dir);
}

// While a clip of thousands of frames is stepped, an open stream's frames keep
// being answered within a bounded time (the clip goes in ~2 ms slices), and
// both still give the same output for the same frames.
TEST_F(RetargeterServiceTest, ServerLongClipDoesNotStallOpenStreams) {
  ServerOptions options;
  options.max_message_bytes = 256 << 20;
  options.max_clip_frames = 1000000;
  StartServer(options);
  // The whole clip's answer is over the client's default 4 MB.
  grpc::ChannelArguments arguments;
  arguments.SetMaxReceiveMessageSize(-1);
  stub_ = v1::Retargeter::NewStub(grpc::CreateCustomChannel(
      "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials(),
      arguments));
  // Size the clip to take about 2 s here, so a stall would show.
  const testing::WalkJob calibration = testing::AverageWalkOntoTall(500);
  const Clock::time_point calibration_start = Clock::now();
  {
    grpc::ClientContext context;
    v1::RetargetClipResponse response;
    ASSERT_TRUE(stub_->RetargetClip(&context,
                                    ClipRequest(calibration.open, calibration.source.motion),
                                    &response)
                    .ok());
  }
  const double per_frame_s =
      std::chrono::duration<double>(Clock::now() - calibration_start).count() / 500;
  const int clip_frames = std::clamp(static_cast<int>(2.0 / per_frame_s), 2000, 200000);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(clip_frames);
  const Motion& source = walk.source.motion;
  const v1::OpenSession& open = walk.open;

  testing::ClientStream stream(stub_.get(), open);
  ASSERT_TRUE(stream.is_open());
  std::atomic<bool> clip_done{false};
  grpc::Status clip_status;
  v1::RetargetClipResponse clip;
  Clock::time_point clip_end;
  const v1::RetargetClipRequest clip_request = ClipRequest(open, source);
  const Clock::time_point clip_start = Clock::now();
  std::thread clip_thread([&] {
    grpc::ClientContext context;
    clip_status = stub_->RetargetClip(&context, clip_request, &clip);
    clip_end = Clock::now();
    clip_done = true;
  });
  // Stream frames one by one (each after the answer to the one before) for as
  // long as the clip runs.
  std::vector<v1::RetargetedFrame> answers;
  std::vector<double> round_trips_ms;
  while (!clip_done && static_cast<int>(answers.size()) < clip_frames) {
    const Clock::time_point sent = Clock::now();
    if (!stream.SendAndReceive(source, answers.size(), answers.size() + 1, &answers)) break;
    if (!clip_done) {
      round_trips_ms.push_back(std::chrono::duration<double, std::milli>(Clock::now() - sent).count());
    }
  }
  clip_thread.join();
  EXPECT_TRUE(stream.Finish().ok());
  ASSERT_TRUE(clip_status.ok()) << clip_status.error_message();
  ASSERT_EQ(clip.frames_size(), clip_frames);
  const double clip_s = std::chrono::duration<double>(clip_end - clip_start).count();

  ASSERT_FALSE(round_trips_ms.empty());
  std::vector<double> sorted = round_trips_ms;
  std::sort(sorted.begin(), sorted.end());
  const double p50 = sorted[sorted.size() / 2];
  const double p99 = sorted[std::min(sorted.size() - 1, sorted.size() * 99 / 100)];
  const double worst = sorted.back();
  std::cout << "[ clip of " << clip_frames << " frames: " << clip_s << " s; meanwhile "
            << round_trips_ms.size() << " stream frames, round trip p50 " << p50 << " ms, p99 "
            << p99 << " ms, max " << worst << " ms ]\n";
  // Stalled behind the clip, one frame would wait for (most of) the clip.
  EXPECT_GE(round_trips_ms.size(), 20u);
  EXPECT_LT(worst, std::min(250.0, 1000.0 * clip_s / 4));

  // The clip, sliced, equals the stream of the same frames.
  for (size_t f = 0; f < answers.size(); ++f) {
    ASSERT_EQ(answers[f].rotations_size(), clip.frames(f).rotations_size());
    for (int j = 0; j < answers[f].rotations_size(); ++j) {
      EXPECT_EQ(answers[f].rotations(j).SerializeAsString(),
                clip.frames(f).rotations(j).SerializeAsString())
          << "frame " << f << " joint " << j;
    }
    EXPECT_EQ(answers[f].root_translation().SerializeAsString(),
              clip.frames(f).root_translation().SerializeAsString());
  }
}

// ---- overload: the answer deadline (server/queue_policy.h) ----

// A stream's whole clip sent at once (nothing read meanwhile), then every
// answer read: the frames pile up faster than one stream's steps take them.
struct BurstResult {
  grpc::Status status;
  v1::SessionOpened opened;
  std::vector<v1::RetargetedFrame> answers;
};
BurstResult SendBurst(v1::Retargeter::Stub* stub, const v1::OpenSession& open, const Motion& motion,
                      int bad_frame = -1) {
  BurstResult result;
  testing::ClientStream stream(stub, open);
  EXPECT_TRUE(stream.is_open());
  result.opened = stream.opened();
  for (int f = 0; f < motion.frame_count(); ++f) {
    v1::Frame frame = testing::MakeFrame(motion, f);
    if (f == bad_frame) frame.mutable_rotations(2)->set_w(std::nan(""));
    if (!stream.Send(testing::FrameRequest(frame))) break;
  }
  result.status = stream.Finish(&result.answers);
  return result;
}

// The same clip's RetargetClip answer (never skipped) by input index.
std::vector<v1::RetargetedFrame> ClipAnswers(v1::Retargeter::Stub* stub, const v1::OpenSession& open,
                                             const Motion& motion) {
  grpc::ClientContext context;
  v1::RetargetClipResponse response;
  const grpc::Status status = stub->RetargetClip(&context, ClipRequest(open, motion), &response);
  EXPECT_TRUE(status.ok()) << status.error_message();
  return {response.frames().begin(), response.frames().end()};
}

// Largest difference of an answer from the clip's frame of the same index:
// quaternion components, and the root translation relative to max(1, |x|).
double MaxDifferenceFromClip(const std::vector<v1::RetargetedFrame>& answers,
                             const std::vector<v1::RetargetedFrame>& clip) {
  double worst = 0.0;
  for (const v1::RetargetedFrame& a : answers) {
    const v1::RetargetedFrame& c = clip.at(a.input_index());
    for (int j = 0; j < a.rotations_size(); ++j) {
      const v1::Quat& q = c.rotations(j);
      worst = std::max(worst, testing::QuatDistance(a.rotations(j),
                                                    glm::dquat(q.w(), q.x(), q.y(), q.z())));
    }
    const double ta[3] = {a.root_translation().x(), a.root_translation().y(),
                          a.root_translation().z()};
    const double tc[3] = {c.root_translation().x(), c.root_translation().y(),
                          c.root_translation().z()};
    for (int k = 0; k < 3; ++k) {
      worst = std::max(worst, std::abs(ta[k] - tc[k]) / std::max(1.0, std::abs(tc[k])));
    }
  }
  return worst;
}

class QueuePolicyTest : public RetargeterServiceTest {
 protected:
  void SetUp() override {
    RetargeterServiceTest::SetUp();
    // A residual network with zero heads is copy: a skipped frame moves the
    // root as copy does, so even a stream with skips answers what the whole
    // clip does at every answered frame.
    absl::StatusOr<std::string> copy = testing::SaveZeroHeadResidualModel(models_dir_, "copy");
    ASSERT_TRUE(copy.ok()) << copy.status();
  }

  // A server whose deadline is one frame period and a 10 fps session of
  // `walk` on the copy network: a frame stamped 150 ms before its send is
  // late, and a hold lasts 100 ms.
  v1::OpenSession StartWithADeadlineOfOnePeriodAtTenFps(const testing::WalkJob& walk) {
    ServerOptions options;
    options.answer_deadline_periods = 1.0;
    StartServer(options);
    v1::OpenSession open = testing::MakeOpen("copy", walk.source, walk.target);
    open.set_fps(10.0);
    return open;
  }
};

// Microseconds on the steady clock: the capture times these tests stamp.
int64_t SteadyNowUs() {
  return std::chrono::duration_cast<std::chrono::microseconds>(
             std::chrono::steady_clock::now().time_since_epoch())
      .count();
}

// Bound for MaxDifferenceFromClip with the copy network: the pose is the same
// computation on both paths, the root's travel differs only in the rounding of
// one ratio multiply per skipped frame (float32, ~6e-8 relative), summed over
// <= 120 frames of a walk: ~1e-5 relative; a lost or doubled frame of travel
// (~1 cm of ~100) would be 1e-2.
constexpr double kSkipRoundingBound = 1e-4;

TEST_F(QueuePolicyTest, FramesThatMissTheirDeadlineAreSkippedNamedAndTheNewestAnswered) {
  ServerOptions options;
  options.answer_deadline_periods = 1e-3;  // 33 us at 30 fps: any frame that waits is past it
  StartServer(options);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(120);
  const v1::OpenSession open = testing::MakeOpen("copy", walk.source, walk.target);
  const BurstResult burst = SendBurst(stub_.get(), open, walk.source.motion);
  ASSERT_TRUE(burst.status.ok()) << burst.status.error_message();
  EXPECT_EQ(burst.opened.answer_deadline_us(), 33);

  // Every frame sent is answered or named as skipped, once, in order; the
  // skipped ones in the answer that follows them.
  std::vector<int> seen(120, 0);
  int64_t previous = -1;
  int skipped = 0;
  for (const v1::RetargetedFrame& answer : burst.answers) {
    for (const int64_t index : answer.skipped_input_indices()) {
      EXPECT_GT(index, previous);
      EXPECT_LT(index, answer.input_index());
      previous = index;
      ++seen.at(index);
      ++skipped;
    }
    EXPECT_GT(answer.input_index(), previous);
    previous = answer.input_index();
    ++seen.at(answer.input_index());
  }
  EXPECT_EQ(std::count(seen.begin(), seen.end(), 1), 120);
  ASSERT_FALSE(burst.answers.empty());
  EXPECT_EQ(burst.answers.back().input_index(), 119) << "the last frame is answered";
  EXPECT_GT(skipped, 0) << "120 frames at once onto a 33 us deadline";
  std::cout << "[ " << skipped << " of 120 frames skipped ]\n";

  const std::vector<v1::RetargetedFrame> clip = ClipAnswers(stub_.get(), open, walk.source.motion);
  ASSERT_EQ(clip.size(), 120u);
  EXPECT_LT(MaxDifferenceFromClip(burst.answers, clip), kSkipRoundingBound);
}

TEST_F(QueuePolicyTest, AnAnswerAllSessionGetsEveryFrameHoweverLate) {
  ServerOptions options;
  options.answer_deadline_periods = 1e-3;
  StartServer(options);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(120);
  v1::OpenSession open = testing::MakeOpen("copy", walk.source, walk.target);
  open.set_queue_policy(v1::QUEUE_POLICY_ANSWER_ALL);
  const BurstResult burst = SendBurst(stub_.get(), open, walk.source.motion);
  ASSERT_TRUE(burst.status.ok()) << burst.status.error_message();
  EXPECT_EQ(burst.opened.answer_deadline_us(), 0);
  ASSERT_EQ(burst.answers.size(), 120u);
  for (int f = 0; f < 120; ++f) {
    EXPECT_EQ(burst.answers[f].input_index(), f);
    EXPECT_EQ(burst.answers[f].skipped_input_indices_size(), 0);
  }
  // Not skipped, the stream is the clip (the same steps in the same order).
  EXPECT_LT(MaxDifferenceFromClip(burst.answers, ClipAnswers(stub_.get(), open, walk.source.motion)),
            1e-6);
}

// Frames that waited before the server read them (in a network's buffers, or
// behind a transport that fell behind) are as old as their capture times say
// (server/arrival_estimate.h): after ten frames one at a time, stamped as they
// are sent, a burst of twenty read at once is skipped as late when its
// capture times say it was held a second on the way, and answered whole when
// they say it was just sent.
TEST_F(QueuePolicyTest, FramesWhoseCaptureTimesSayTheyWaitedBeforeTheReadAreSkippedAsLate) {
  ServerOptions options;
  // 333 ms at 30 fps: far longer than a burst of twenty takes (even under
  // ASan), far shorter than the second the held one waited.
  options.answer_deadline_periods = 10.0;
  StartServer(options);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(30);
  const v1::OpenSession open = testing::MakeOpen("copy", walk.source, walk.target);
  // The skipped frames of the burst; its answers in *answers.
  const auto run = [&](bool held, std::vector<v1::RetargetedFrame>* answers) {
    testing::ClientStream stream(stub_.get(), open);
    EXPECT_TRUE(stream.is_open());
    for (int f = 0; f < 10; ++f) {
      v1::Frame frame = testing::MakeFrame(walk.source.motion, f);
      frame.set_capture_time_us(SteadyNowUs());
      v1::RetargetedFrame answer;
      EXPECT_TRUE(stream.Send(testing::FrameRequest(frame)) && stream.Receive(&answer));
    }
    const int64_t captured_us = SteadyNowUs();
    std::this_thread::sleep_for(std::chrono::seconds(1));
    for (int f = 10; f < 30; ++f) {
      v1::Frame frame = testing::MakeFrame(walk.source.motion, f);
      frame.set_capture_time_us(held ? captured_us + f : SteadyNowUs());
      // Held by gRPC until the last: the server reads the twenty together.
      grpc::WriteOptions write;
      if (f < 29) write.set_buffer_hint();
      EXPECT_TRUE(stream.Send(testing::FrameRequest(frame), write));
    }
    const grpc::Status status = stream.Finish(answers);
    EXPECT_TRUE(status.ok()) << status.error_message();
    int skipped = 0;
    for (const v1::RetargetedFrame& answer : *answers)
      skipped += answer.skipped_input_indices_size();
    return skipped;
  };
  std::vector<v1::RetargetedFrame> sent_now, held;
  EXPECT_EQ(run(/*held=*/false, &sent_now), 0);
  EXPECT_EQ(sent_now.size(), 20u);
  const int skipped = run(/*held=*/true, &held);
  std::cout << "[ " << skipped << " of the held burst's 20 frames skipped ]\n";
  EXPECT_GT(skipped, 0);
  ASSERT_FALSE(held.empty());
  EXPECT_EQ(held.back().input_index(), 29) << "the last frame is answered";
  EXPECT_EQ(held.size() + skipped, 20u);
}

// A late newest frame of a client that sends ahead of its answers is held for
// the next frame: that one is answered in its place and the held one named as
// skipped; with nothing after it, the held frame is answered a period later.
// A client that waits for each answer never has a frame held. Frames are made
// late by their capture times (stamped before a pause longer than the deadline,
// still increasing), so no load is needed.
TEST_F(QueuePolicyTest, ALateNewestFrameOfAClientThatSendsAheadIsHeldForTheNextOne) {
  const testing::WalkJob walk = testing::AverageWalkOntoTall(40);
  const v1::OpenSession open = StartWithADeadlineOfOnePeriodAtTenFps(walk);
  const auto frame_at = [&](int f, int64_t capture_us) {
    v1::Frame frame = testing::MakeFrame(walk.source.motion, f);
    frame.set_capture_time_us(capture_us);
    return testing::FrameRequest(frame);
  };
  const auto held = [&] {
    return testing::ScrapeMetric(server_->metrics_port(), "retarget_frames_held_total");
  };
  // A capture time 150 ms (past the deadline) older than the send that follows.
  const auto stamp_then_pause = [&] {
    const int64_t stamp = SteadyNowUs();
    std::this_thread::sleep_for(std::chrono::milliseconds(150));
    return stamp;
  };
  testing::ClientStream stream(stub_.get(), open);
  ASSERT_TRUE(stream.is_open());
  v1::RetargetedFrame answer;
  // Waiting for each answer: in time, then late; every frame answered, none held.
  for (int f = 0; f < 10; ++f) {
    ASSERT_TRUE(stream.Send(frame_at(f, SteadyNowUs())) && stream.Receive(&answer));
  }
  for (int f = 10; f < 13; ++f) {
    ASSERT_TRUE(stream.Send(frame_at(f, stamp_then_pause())) && stream.Receive(&answer));
    EXPECT_EQ(answer.input_index(), f);
    EXPECT_EQ(answer.skipped_input_indices_size(), 0);
  }
  EXPECT_EQ(held(), 0.0);
  // Sending ahead: a burst the server reads before answering its first.
  for (int f = 13; f < 23; ++f) {
    grpc::WriteOptions write;
    if (f < 22) write.set_buffer_hint();
    ASSERT_TRUE(stream.Send(frame_at(f, SteadyNowUs()), write));
  }
  // Answered or named as skipped (a slow machine may skip some), up to the last.
  do {
    ASSERT_TRUE(stream.Receive(&answer));
  } while (answer.input_index() < 22);
  EXPECT_EQ(answer.input_index(), 22);
  // A late frame, then (well within the period) one in time: the late one is
  // skipped, named in the next one's answer.
  ASSERT_TRUE(stream.Send(frame_at(23, stamp_then_pause())));
  std::this_thread::sleep_for(std::chrono::milliseconds(20));
  ASSERT_TRUE(stream.Send(frame_at(24, SteadyNowUs())));
  ASSERT_TRUE(stream.Receive(&answer));
  EXPECT_EQ(answer.input_index(), 24);
  ASSERT_EQ(answer.skipped_input_indices_size(), 1);
  EXPECT_EQ(answer.skipped_input_indices(0), 23);
  // A late frame and nothing after it: held a period, then answered.
  const int64_t stamp = stamp_then_pause();
  const Clock::time_point sent = Clock::now();
  ASSERT_TRUE(stream.Send(frame_at(25, stamp)));
  ASSERT_TRUE(stream.Receive(&answer));
  const auto waited = std::chrono::duration_cast<std::chrono::milliseconds>(Clock::now() - sent);
  EXPECT_EQ(answer.input_index(), 25);
  EXPECT_EQ(answer.skipped_input_indices_size(), 0);
  EXPECT_GE(waited.count(), 100) << "held for the stream's period (100 ms at 10 fps)";
  EXPECT_GE(held(), 2.0);  // frame 25, and 23 unless 24 came before its turn
  std::cout << "[ held " << held() << " frames; frame 25 answered after " << waited.count()
            << " ms ]\n";
  // A late frame just before the half-close is answered.
  ASSERT_TRUE(stream.Send(frame_at(26, stamp_then_pause())));
  std::vector<v1::RetargetedFrame> rest;
  const grpc::Status status = stream.Finish(&rest);
  EXPECT_TRUE(status.ok()) << status.error_message();
  ASSERT_EQ(rest.size(), 1u);
  EXPECT_EQ(rest[0].input_index(), 26);
}

// A call that ends while one of its frames is held (its alarm pending) is
// deleted once, by the last of OnDone and the alarm's callback: 24 calls at
// once, cancelled, half-closed or abandoned (the client's destructor cancels)
// right after a held frame; the alarms fire after the calls are gone. CI runs
// it under ASan.
TEST_F(QueuePolicyTest, CallsThatEndWhileAFrameIsHeldEndCleanly) {
  const testing::WalkJob walk = testing::AverageWalkOntoTall(20);
  const v1::OpenSession open = StartWithADeadlineOfOnePeriodAtTenFps(walk);
  std::atomic<int> half_closed_answered{0};
  std::vector<std::thread> clients;
  for (int c = 0; c < 24; ++c) {
    clients.emplace_back([&, c] {
      testing::ClientStream stream(stub_.get(), open);
      if (!stream.is_open()) return;
      for (int f = 0; f < 10; ++f) {
        v1::Frame frame = testing::MakeFrame(walk.source.motion, f);
        frame.set_capture_time_us(SteadyNowUs());
        grpc::WriteOptions write;
        if (f < 9) write.set_buffer_hint();
        if (!stream.Send(testing::FrameRequest(frame), write)) return;
      }
      v1::RetargetedFrame answer;
      do {
        if (!stream.Receive(&answer)) return;
      } while (answer.input_index() < 9);
      v1::Frame late = testing::MakeFrame(walk.source.motion, 10);
      late.set_capture_time_us(SteadyNowUs());
      std::this_thread::sleep_for(std::chrono::milliseconds(150));
      if (!stream.Send(testing::FrameRequest(late))) return;
      std::this_thread::sleep_for(std::chrono::milliseconds(5));  // its turn: held
      if (c % 3 == 0) {
        stream.context()->TryCancel();
        (void)stream.Finish();
      } else if (c % 3 == 1) {
        std::vector<v1::RetargetedFrame> rest;
        if (stream.Finish(&rest).ok() && !rest.empty() && rest.back().input_index() == 10) {
          ++half_closed_answered;
        }
      }  // else: abandoned, cancelled by ~ClientStream
    });
  }
  for (std::thread& client : clients) client.join();
  EXPECT_TRUE(WaitNoOpenStreams());
  EXPECT_EQ(half_closed_answered.load(), 8) << "a held frame is answered at the half-close";
  const double held = testing::ScrapeMetric(server_->metrics_port(), "retarget_frames_held_total");
  std::cout << "[ " << held << " frames held (the 24 late ones, and any of the bursts) ]\n";
  EXPECT_GT(held, 0.0);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));  // every alarm has fired
  const testing::StreamResult after = testing::RunStream(stub_.get(), open, walk.source.motion, 5);
  EXPECT_TRUE(after.status.ok()) << after.status.error_message();
  EXPECT_EQ(after.frames.size(), 5u);
}

// A server that does not skip by default (--answer-deadline-periods 0) still
// skips for a session that asks to.
TEST_F(QueuePolicyTest, ASkipLateSessionSkipsOnAServerThatDoesNotByDefault) {
  ServerOptions options;
  options.answer_deadline_periods = 0.0;
  StartServer(options);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(30);
  v1::OpenSession open = testing::MakeOpen("copy", walk.source, walk.target);
  testing::ClientStream plain(stub_.get(), open);
  ASSERT_TRUE(plain.is_open());
  EXPECT_EQ(plain.opened().answer_deadline_us(), 0);
  EXPECT_TRUE(plain.Finish().ok());
  open.set_queue_policy(v1::QUEUE_POLICY_SKIP_LATE);
  testing::ClientStream asking(stub_.get(), open);
  ASSERT_TRUE(asking.is_open());
  EXPECT_EQ(asking.opened().answer_deadline_us(), 83333);  // kDefaultAnswerDeadlinePeriods at 30 fps
  EXPECT_TRUE(asking.Finish().ok());
}

// An error found while reading ahead waits its turn: the frames before a bad
// one are answered first, then the call ends naming it.
TEST_F(QueuePolicyTest, ABadFrameEndsTheCallAfterTheFramesBeforeItAreAnswered) {
  StartServer();
  const testing::WalkJob walk = testing::AverageWalkOntoTall(40);
  v1::OpenSession open = testing::MakeOpen("copy", walk.source, walk.target);
  open.set_queue_policy(v1::QUEUE_POLICY_ANSWER_ALL);
  const BurstResult burst = SendBurst(stub_.get(), open, walk.source.motion, /*bad_frame=*/30);
  EXPECT_EQ(burst.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(burst.status.error_message(), HasSubstr("frame[index 30]"));
  ASSERT_EQ(burst.answers.size(), 30u);
  EXPECT_EQ(burst.answers.back().input_index(), 29);
  // And the server serves on.
  const testing::StreamResult next = testing::RunStream(stub_.get(), open, walk.source.motion, 5);
  EXPECT_TRUE(next.status.ok()) << next.status.error_message();
  EXPECT_EQ(next.frames.size(), 5u);
}

}  // namespace
}  // namespace retarget
