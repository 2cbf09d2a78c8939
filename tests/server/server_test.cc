#include <arpa/inet.h>
#include <netinet/in.h>
#include <signal.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <httplib.h>

#include "health.grpc.pb.h"
#include "model/core/motion_io.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/server/server_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;

class ServerTest : public ::testing::Test {
 protected:
  void SetUp() override {
    models_dir_ = testing::MakeTempDir();
    absl::StatusOr<std::string> v1 = testing::SaveTinyModel(models_dir_, "tiny", 7, 1);
    ASSERT_TRUE(v1.ok()) << v1.status();
  }
  void TearDown() override {
    server_.reset();
    fs::remove_all(models_dir_);
  }

  void StartServer(ServerOptions options = ServerOptions()) {
    options.models_dir = models_dir_;
    options.listen = "127.0.0.1:0";
    options.device = "cpu";
    options.metrics_listen = "127.0.0.1:0";
    options.poll_interval = std::chrono::milliseconds(100);
    absl::StatusOr<std::unique_ptr<RetargetServer>> server = RetargetServer::Start(options);
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = *std::move(server);
    channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                   grpc::InsecureChannelCredentials());
    stub_ = v1::Retargeter::NewStub(channel_);
    ASSERT_TRUE(WaitServing(std::chrono::seconds(10)));
  }

  bool WaitServing(std::chrono::milliseconds timeout) {
    auto health = grpc::health::v1::Health::NewStub(channel_);
    const auto deadline = Clock::now() + timeout;
    while (Clock::now() < deadline) {
      grpc::ClientContext context;
      grpc::health::v1::HealthCheckRequest request;
      grpc::health::v1::HealthCheckResponse response;
      if (health->Check(&context, request, &response).ok() &&
          response.status() == grpc::health::v1::HealthCheckResponse::SERVING) {
        return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(20));
    }
    return false;
  }

  // The client sees a call end before the server's reactor is done.
  bool WaitNoOpenStreams() {
    for (int i = 0; i < 200 && server_->open_streams() != 0; ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return server_->open_streams() == 0;
  }

  std::string models_dir_;
  std::unique_ptr<RetargetServer> server_;
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::Retargeter::Stub> stub_;
};

double QuatDistance(const v1::Quat& a, const glm::dquat& b) {
  const double s = a.w() * b.w + a.x() * b.x + a.y() * b.y + a.z() * b.z < 0 ? -1.0 : 1.0;
  return std::max({std::abs(a.w() - s * b.w), std::abs(a.x() - s * b.x), std::abs(a.y() - s * b.y),
                   std::abs(a.z() - s * b.z)});
}

int RunCommand(const std::string& command, std::string* output) {
  FILE* pipe = popen((command + " 2>&1").c_str(), "r");
  if (pipe == nullptr) return -1;
  char buffer[4096];
  size_t n;
  while ((n = fread(buffer, 1, sizeof(buffer), pipe)) > 0) output->append(buffer, n);
  const int status = pclose(pipe);
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

TEST_F(ServerTest, ServerStreamAndClipEqualRetargetApply) {
  StartServer();
  const std::string data = testing::MakeTempDir();
  std::string log;
  const std::string bin = testing::BinDir() + "/retarget";
  ASSERT_EQ(RunCommand(bin + " generate --out " + data + " --frames 20", &log), 0) << log;
  const std::string source_path = data + "/average/walk.bvh";
  const std::string target_path = data + "/tall/squat.bvh";
  const std::string out_path = data + "/out.bvh";
  ASSERT_EQ(RunCommand(bin + " apply --model " + models_dir_ + "/tiny --source " + source_path +
                           " --target " + target_path + " --out " + out_path + " --device cpu",
                       &log),
            0)
      << log;
  absl::StatusOr<Animation> source = ReadMotionFile(source_path);
  absl::StatusOr<Animation> target = ReadMotionFile(target_path);
  absl::StatusOr<Animation> offline = ReadMotionFile(out_path);
  ASSERT_TRUE(source.ok() && target.ok() && offline.ok());
  const int frames = source->motion.frame_count();
  ASSERT_EQ(offline->motion.frame_count(), frames);

  const v1::OpenSession open = testing::MakeOpen("tiny", *source, target->skeleton);
  testing::StreamResult streamed = testing::RunStream(stub_.get(), open, source->motion, frames);
  ASSERT_TRUE(streamed.status.ok()) << streamed.status.error_message();
  EXPECT_EQ(streamed.opened.model(), "tiny");
  EXPECT_EQ(streamed.opened.version(), 1);
  EXPECT_EQ(streamed.opened.target().joints_size(), target->skeleton.size());
  ASSERT_EQ(static_cast<int>(streamed.frames.size()), frames);

  v1::RetargetClipRequest clip_request;
  *clip_request.mutable_session() = open;
  for (int f = 0; f < frames; ++f)
    *clip_request.add_frames() = testing::MakeFrame(source->motion, f);
  v1::RetargetClipResponse clip;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->RetargetClip(&context, clip_request, &clip).ok());
  ASSERT_EQ(clip.frames_size(), frames);

  double worst = 0.0;
  for (int f = 0; f < frames; ++f) {
    const v1::RetargetedFrame& s = streamed.frames[f];
    EXPECT_EQ(s.input_index(), f);
    EXPECT_EQ(s.capture_time_us(), 1000 * f);
    ASSERT_EQ(s.rotations_size(), target->skeleton.size());
    for (int j = 0; j < s.rotations_size(); ++j) {
      worst = std::max(worst, QuatDistance(s.rotations(j), offline->motion.rotation(f, j)));
      // Clip == stream exactly (the same stream path, batch of one).
      EXPECT_EQ(clip.frames(f).rotations(j).SerializeAsString(),
                s.rotations(j).SerializeAsString());
    }
    const glm::dvec3& t = offline->motion.translation(f, 0);
    worst =
        std::max(worst, std::abs(s.root_translation().x() - t.x) / std::max(1.0, std::abs(t.x)));
    worst =
        std::max(worst, std::abs(s.root_translation().y() - t.y) / std::max(1.0, std::abs(t.y)));
    worst =
        std::max(worst, std::abs(s.root_translation().z() - t.z) / std::max(1.0, std::abs(t.z)));
  }
  EXPECT_LT(worst, 1e-4);
  std::cout << "[ server vs retarget apply: max difference " << worst << " ]\n";
  fs::remove_all(data);
}

TEST_F(ServerTest, ServerListModelsHealthAndMetrics) {
  StartServer();
  v1::ListModelsResponse list;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->ListModels(&context, v1::ListModelsRequest(), &list).ok());
  ASSERT_EQ(list.models_size(), 1);
  EXPECT_EQ(list.models(0).name(), "tiny");
  ASSERT_EQ(list.models(0).versions_size(), 1);
  EXPECT_EQ(list.models(0).versions(0).state(), v1::ModelVersion::READY);
  EXPECT_EQ(list.models(0).versions(0).device(), "cpu");
  EXPECT_EQ(list.models(0).versions(0).source_skeleton(), "any");

  const Animation source = testing::ProceduralClip("average", "walk", 5);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  ASSERT_TRUE(
      testing::RunStream(stub_.get(), testing::MakeOpen("tiny", source, target), source.motion, 5)
          .status.ok());
  httplib::Client http("127.0.0.1", server_->metrics_port());
  auto response = http.Get("/metrics");
  ASSERT_TRUE(response);
  EXPECT_EQ(response->status, 200);
  EXPECT_THAT(response->body, HasSubstr("retarget_frames_in_total 5"));
  EXPECT_THAT(response->body, HasSubstr("retarget_frames_out_total 5"));
  EXPECT_THAT(response->body, HasSubstr("retarget_batch_size_count"));
  EXPECT_THAT(response->body, HasSubstr("retarget_model_loads_total{model=\"tiny\"} 1"));
  EXPECT_THAT(response->body, HasSubstr("retarget_versions_loaded 1"));
}

TEST_F(ServerTest, ServerHealthNotServingWithoutAModel) {
  fs::remove_all(models_dir_ + "/tiny");
  ServerOptions options;
  options.models_dir = models_dir_;
  options.listen = "127.0.0.1:0";
  options.device = "cpu";
  options.metrics_listen = "";
  options.poll_interval = std::chrono::milliseconds(100);
  absl::StatusOr<std::unique_ptr<RetargetServer>> server = RetargetServer::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  server_ = *std::move(server);
  channel_ = grpc::CreateChannel("127.0.0.1:" + std::to_string(server_->port()),
                                 grpc::InsecureChannelCredentials());
  EXPECT_FALSE(WaitServing(std::chrono::milliseconds(500)));
  const std::string staging = testing::MakeTempDir();
  ASSERT_TRUE(testing::SaveTinyModel(staging, "tiny", 7, 1).ok());
  testing::CopyVersionInto(staging + "/tiny/1", models_dir_, "tiny", 1);
  EXPECT_TRUE(WaitServing(std::chrono::seconds(5)));
  fs::remove_all(staging);
}

TEST_F(ServerTest, ServerHotSwapsANewVersionWhileEightStreamsFinishOnTheOld) {
  StartServer();
  const Animation source = testing::ProceduralClip("average", "walk", 40);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  const v1::OpenSession open = testing::MakeOpen("tiny", source, target);
  std::vector<testing::StreamResult> results(8);
  std::vector<std::thread> threads;
  std::atomic<int> opened{0};
  for (int i = 0; i < 8; ++i) {
    threads.emplace_back([&, i] {
      grpc::ClientContext context;
      auto stream = stub_->Stream(&context);
      v1::StreamRequest request;
      *request.mutable_open() = open;
      v1::StreamResponse response;
      if (!stream->Write(request) || !stream->Read(&response)) return;
      results[i].opened = response.opened();
      ++opened;
      for (int f = 0; f < 40; ++f) {
        request.Clear();
        *request.mutable_frame() = testing::MakeFrame(source.motion, f);
        if (!stream->Write(request) || !stream->Read(&response)) break;
        results[i].frames.push_back(response.frame());
        std::this_thread::sleep_for(std::chrono::milliseconds(50));
      }
      stream->WritesDone();
      results[i].status = stream->Finish();
    });
  }
  while (opened < 8) std::this_thread::sleep_for(std::chrono::milliseconds(5));

  const std::string staging = testing::MakeTempDir();
  ASSERT_TRUE(testing::SaveTinyModel(staging, "tiny", 11, 2).ok());
  const Clock::time_point copied = Clock::now();
  testing::CopyVersionInto(staging + "/tiny/2", models_dir_, "tiny", 2);
  int64_t served = 0;
  double swap_s = 0.0;
  while (Clock::now() - copied < std::chrono::seconds(3)) {
    testing::StreamResult probe = testing::RunStream(stub_.get(), open, source.motion, 1);
    ASSERT_TRUE(probe.status.ok()) << probe.status.error_message();
    served = probe.opened.version();
    if (served == 2) {
      swap_s = std::chrono::duration<double>(Clock::now() - copied).count();
      break;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_EQ(served, 2);
  EXPECT_LT(swap_s, 2.0);
  std::cout << "[ hot swap: version 2 served " << swap_s << " s after the copy ]\n";
  for (std::thread& thread : threads) thread.join();
  for (const testing::StreamResult& result : results) {
    EXPECT_TRUE(result.status.ok()) << result.status.error_message();
    EXPECT_EQ(result.opened.version(), 1);
    EXPECT_EQ(result.frames.size(), 40u);
  }

  // A corrupt version 3 is reported and never replaces version 2.
  testing::CopyVersionInto(staging + "/tiny/2", staging, "tiny", 3);
  {
    std::fstream weights(staging + "/tiny/3/weights.pt",
                         std::ios::in | std::ios::out | std::ios::binary);
    weights.seekp(100);
    weights.write("garbage!", 8);
  }
  // Its manifest says version 2; fix the number so only the weights are bad.
  {
    std::ifstream in(staging + "/tiny/3/manifest.json");
    std::string text((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
    const size_t at = text.find("\"version\": 2");
    ASSERT_NE(at, std::string::npos) << text;
    text.replace(at, 12, "\"version\": 3");
    std::ofstream(staging + "/tiny/3/manifest.json") << text;
  }
  testing::CopyVersionInto(staging + "/tiny/3", models_dir_, "tiny", 3);
  bool failed = false;
  for (int i = 0; i < 100 && !failed; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    v1::ListModelsResponse list;
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->ListModels(&context, v1::ListModelsRequest(), &list).ok());
    for (const v1::ModelVersion& version : list.models(0).versions()) {
      if (version.version() == 3 && version.state() == v1::ModelVersion::FAILED) {
        failed = true;
        EXPECT_THAT(version.failure_reason(), HasSubstr("DATA_LOSS"));
      }
    }
  }
  EXPECT_TRUE(failed);
  testing::StreamResult after = testing::RunStream(stub_.get(), open, source.motion, 2);
  EXPECT_TRUE(after.status.ok());
  EXPECT_EQ(after.opened.version(), 2);
  httplib::Client http("127.0.0.1", server_->metrics_port());
  auto metrics = http.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_THAT(metrics->body, HasSubstr("retarget_model_load_failures_total{model=\"tiny\"} 1"));
  fs::remove_all(staging);
}

TEST_F(ServerTest, ServerBadInputsGetTheirCodesAndTheServerKeepsServing) {
  ServerOptions options;
  options.max_clip_frames = 10;
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 5);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  const v1::OpenSession good = testing::MakeOpen("tiny", source, target);

  auto stream_with = [&](const std::vector<v1::StreamRequest>& requests) {
    grpc::ClientContext context;
    auto stream = stub_->Stream(&context);
    for (const v1::StreamRequest& request : requests) {
      if (!stream->Write(request)) break;
    }
    stream->WritesDone();
    v1::StreamResponse response;
    while (stream->Read(&response)) {
    }
    return stream->Finish();
  };
  auto open_request = [](const v1::OpenSession& open) {
    v1::StreamRequest request;
    *request.mutable_open() = open;
    return request;
  };
  auto frame_request = [](const v1::Frame& frame) {
    v1::StreamRequest request;
    *request.mutable_frame() = frame;
    return request;
  };
  auto expect_good_stream_works = [&] {
    testing::StreamResult ok = testing::RunStream(stub_.get(), good, source.motion, 3);
    EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
    EXPECT_EQ(ok.frames.size(), 3u);
  };

  v1::OpenSession unknown = good;
  unknown.set_model("nope");
  grpc::Status status = stream_with({open_request(unknown)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(status.error_message(), HasSubstr("nope"));
  expect_good_stream_works();

  status = stream_with({frame_request(testing::MakeFrame(source.motion, 0))});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("before the open message"));

  v1::OpenSession unmappable = good;
  unmappable.mutable_source()->clear_joints();
  for (const char* name : {"a", "b", "c"}) {
    v1::Joint* joint = unmappable.mutable_source()->add_joints();
    joint->set_name(name);
    joint->set_parent(unmappable.source().joints_size() - 2);
    joint->mutable_rest_rotation()->set_w(1.0f);
  }
  status = stream_with({open_request(unmappable)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("open.source"));

  v1::OpenSession no_target = good;
  no_target.clear_target();
  status = stream_with({open_request(no_target)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("open.target"));

  v1::Frame short_frame = testing::MakeFrame(source.motion, 0);
  short_frame.mutable_rotations()->RemoveLast();
  status = stream_with({open_request(good), frame_request(short_frame)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("rotations: 21 rotations"));

  v1::Frame nan_frame = testing::MakeFrame(source.motion, 0);
  nan_frame.mutable_root_translation()->set_y(std::nanf(""));
  status = stream_with({open_request(good), frame_request(nan_frame)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("root_translation: has a non-finite component"));

  v1::Frame inf_frame = testing::MakeFrame(source.motion, 0);
  inf_frame.mutable_rotations(2)->set_x(INFINITY);
  status = stream_with({open_request(good), frame_request(inf_frame)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(),
              AllOf(HasSubstr("rotations[2] (joint '"), HasSubstr("has a non-finite component")));

  v1::Frame long_quat = testing::MakeFrame(source.motion, 3);
  long_quat.mutable_rotations(5)->set_w(1.7f);
  long_quat.mutable_rotations(5)->set_x(0.0f);
  long_quat.mutable_rotations(5)->set_y(0.0f);
  long_quat.mutable_rotations(5)->set_z(0.0f);
  status = stream_with({open_request(good), frame_request(long_quat)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), AllOf(HasSubstr("frame[index 3].rotations[5] (joint '"),
                                            HasSubstr("is not a unit quaternion (|q| = 1.7)")));

  v1::RetargetClipRequest clip;
  *clip.mutable_session() = good;
  for (int f = 0; f < 11; ++f) *clip.add_frames() = testing::MakeFrame(source.motion, f % 5);
  v1::RetargetClipResponse clip_response;
  {
    grpc::ClientContext context;
    status = stub_->RetargetClip(&context, clip, &clip_response);
  }
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("more than the limit of 10"));
  clip.mutable_frames()->DeleteSubrange(5, 6);
  clip.mutable_frames(4)->mutable_rotations(0)->set_w(NAN);
  {
    grpc::ClientContext context;
    status = stub_->RetargetClip(&context, clip, &clip_response);
  }
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), AllOf(HasSubstr("frames[4].rotations[0] (joint '"),
                                            HasSubstr("has a non-finite component")));
  expect_good_stream_works();
  EXPECT_TRUE(WaitNoOpenStreams());
}

TEST_F(ServerTest, ServerResetStartsTheMotionAfresh) {
  StartServer();
  const Animation source = testing::ProceduralClip("child", "turn", 6);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  grpc::ClientContext context;
  auto stream = stub_->Stream(&context);
  v1::StreamRequest request;
  *request.mutable_open() = testing::MakeOpen("tiny", source, target);
  v1::StreamResponse response;
  ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  std::vector<std::string> runs[2];
  for (int run = 0; run < 2; ++run) {
    for (int f = 0; f < 6; ++f) {
      request.Clear();
      *request.mutable_frame() = testing::MakeFrame(source.motion, f);
      ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
      response.mutable_frame()->clear_server_latency_us();
      runs[run].push_back(response.frame().SerializeAsString());
    }
    request.Clear();
    request.mutable_reset();
    ASSERT_TRUE(stream->Write(request));
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_EQ(runs[0], runs[1]);
}

TEST_F(ServerTest, ServerClientCancelMidStreamAndIdleTimeout) {
  ServerOptions options;
  options.idle_timeout = std::chrono::milliseconds(300);
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 10);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  {
    grpc::ClientContext context;
    auto stream = stub_->Stream(&context);
    v1::StreamRequest request;
    *request.mutable_open() = testing::MakeOpen("tiny", source, target);
    v1::StreamResponse response;
    ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
    for (int f = 0; f < 5; ++f) {
      request.Clear();
      *request.mutable_frame() = testing::MakeFrame(source.motion, f);
      ASSERT_TRUE(stream->Write(request));
      if (f < 4) {
        ASSERT_TRUE(stream->Read(&response));  // the last one stays in flight
      }
    }
    context.TryCancel();
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  {
    grpc::ClientContext context;
    auto stream = stub_->Stream(&context);
    v1::StreamRequest request;
    *request.mutable_open() = testing::MakeOpen("tiny", source, target);
    v1::StreamResponse response;
    ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
    const Clock::time_point start = Clock::now();
    EXPECT_FALSE(stream->Read(&response));  // the server ends the idle stream
    EXPECT_LT(Clock::now() - start, std::chrono::seconds(2));
    const grpc::Status status = stream->Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
    EXPECT_THAT(status.error_message(), HasSubstr("idle"));
  }
  EXPECT_TRUE(WaitNoOpenStreams());
  EXPECT_TRUE(
      testing::RunStream(stub_.get(), testing::MakeOpen("tiny", source, target), source.motion, 3)
          .status.ok());
}

double MetricValue(const std::string& text, const std::string& name) {
  const size_t at = text.find("\n" + name + " ");
  if (at == std::string::npos) return -1.0;
  return std::stod(text.substr(at + name.size() + 2));
}

TEST_F(ServerTest, ServerBatchesConcurrentStreamsAndBoundsTheWait) {
  ServerOptions options;
  options.max_wait_us = 20000;
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 20);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  const v1::OpenSession open = testing::MakeOpen("tiny", source, target);

  // Alone: every open stream has its frame, so nothing waits for company.
  testing::StreamResult alone = testing::RunStream(stub_.get(), open, source.motion, 5);
  ASSERT_TRUE(alone.status.ok());
  int64_t alone_max = 0;
  for (const v1::RetargetedFrame& frame : alone.frames) {
    alone_max = std::max(alone_max, frame.server_latency_us());
  }
  EXPECT_LT(alone_max, 20000);

  // Beside an open but silent stream, a frame waits for the bound, not longer.
  grpc::ClientContext idle_context;
  auto idle = stub_->Stream(&idle_context);
  v1::StreamRequest request;
  *request.mutable_open() = open;
  v1::StreamResponse response;
  ASSERT_TRUE(idle->Write(request) && idle->Read(&response));
  testing::StreamResult waited = testing::RunStream(stub_.get(), open, source.motion, 5);
  ASSERT_TRUE(waited.status.ok());
  int64_t waited_min = INT64_MAX, waited_max = 0;
  for (const v1::RetargetedFrame& frame : waited.frames) {
    waited_min = std::min(waited_min, frame.server_latency_us());
    waited_max = std::max(waited_max, frame.server_latency_us());
  }
  EXPECT_GE(waited_min, 19000);
  EXPECT_LT(waited_max, 20000 + 50000);
  idle->WritesDone();
  EXPECT_TRUE(idle->Finish().ok());

  // Eight streams at once are stepped together.
  httplib::Client http("127.0.0.1", server_->metrics_port());
  auto before = http.Get("/metrics");
  ASSERT_TRUE(before);
  std::vector<std::thread> threads;
  std::atomic<int> failures{0};
  for (int i = 0; i < 8; ++i) {
    threads.emplace_back([&] {
      if (!testing::RunStream(stub_.get(), open, source.motion, 20).status.ok()) ++failures;
    });
  }
  for (std::thread& thread : threads) thread.join();
  EXPECT_EQ(failures, 0);
  auto after = http.Get("/metrics");
  ASSERT_TRUE(after);
  const double frames = MetricValue(after->body, "retarget_batch_size_sum") -
                        MetricValue(before->body, "retarget_batch_size_sum");
  const double batches = MetricValue(after->body, "retarget_batch_size_count") -
                         MetricValue(before->body, "retarget_batch_size_count");
  EXPECT_EQ(frames, 160);
  std::cout << "[ alone: max latency " << alone_max << " us; beside a silent stream: " << waited_min
            << ".." << waited_max << " us; 8 streams: " << frames / batches
            << " frames per batch ]\n";
  EXPECT_GT(frames / batches, 1.5);
}

TEST_F(ServerTest, ServerRemovedVersionStaysWithItsOpenStream) {
  StartServer();
  ASSERT_TRUE(testing::SaveTinyModel(models_dir_, "tiny", 11, 2).ok());
  const Animation source = testing::ProceduralClip("average", "walk", 10);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  v1::OpenSession open = testing::MakeOpen("tiny", source, target);
  bool have_two = false;
  for (int i = 0; i < 100 && !have_two; ++i) {
    have_two = testing::RunStream(stub_.get(), open, source.motion, 0).opened.version() == 2;
    if (!have_two) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(have_two);
  open.set_version(1);
  grpc::ClientContext context;
  auto stream = stub_->Stream(&context);
  v1::StreamRequest request;
  *request.mutable_open() = open;
  v1::StreamResponse response;
  ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  EXPECT_EQ(response.opened().version(), 1);
  fs::remove_all(models_dir_ + "/tiny/1");
  bool gone = false;
  for (int i = 0; i < 100 && !gone; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
    v1::ListModelsResponse list;
    grpc::ClientContext list_context;
    ASSERT_TRUE(stub_->ListModels(&list_context, v1::ListModelsRequest(), &list).ok());
    gone = list.models(0).versions_size() == 1 && list.models(0).versions(0).version() == 2;
  }
  EXPECT_TRUE(gone);
  for (int f = 0; f < 10; ++f) {
    request.Clear();
    *request.mutable_frame() = testing::MakeFrame(source.motion, f);
    ASSERT_TRUE(stream->Write(request) && stream->Read(&response)) << f;
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  EXPECT_EQ(testing::RunStream(stub_.get(), open, source.motion, 1).status.error_code(),
            grpc::StatusCode::NOT_FOUND);
}

TEST_F(ServerTest, ServerServesOverTls) {
  const std::string dir = testing::MakeTempDir();
  std::string log;
  ASSERT_EQ(RunCommand("openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost "
                       "-addext subjectAltName=DNS:localhost -keyout " +
                           dir + "/key.pem -out " + dir + "/cert.pem",
                       &log),
            0)
      << log;
  ServerOptions options;
  options.models_dir = models_dir_;
  options.listen = "127.0.0.1:0";
  options.device = "cpu";
  options.metrics_listen = "";
  options.tls_cert_file = dir + "/cert.pem";
  options.tls_key_file = dir + "/key.pem";
  absl::StatusOr<std::unique_ptr<RetargetServer>> server = RetargetServer::Start(options);
  ASSERT_TRUE(server.ok()) << server.status();
  server_ = *std::move(server);
  std::ifstream cert_file(dir + "/cert.pem");
  grpc::SslCredentialsOptions ssl;
  ssl.pem_root_certs.assign(std::istreambuf_iterator<char>(cert_file),
                            std::istreambuf_iterator<char>());
  grpc::ChannelArguments arguments;
  arguments.SetSslTargetNameOverride("localhost");
  channel_ = grpc::CreateCustomChannel("127.0.0.1:" + std::to_string(server_->port()),
                                       grpc::SslCredentials(ssl), arguments);
  stub_ = v1::Retargeter::NewStub(channel_);
  ASSERT_TRUE(WaitServing(std::chrono::seconds(10)));
  const Animation source = testing::ProceduralClip("average", "walk", 3);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  testing::StreamResult result =
      testing::RunStream(stub_.get(), testing::MakeOpen("tiny", source, target), source.motion, 3);
  EXPECT_TRUE(result.status.ok()) << result.status.error_message();
  EXPECT_EQ(result.frames.size(), 3u);
  // A plaintext client is refused.
  auto plain = v1::Retargeter::NewStub(grpc::CreateChannel(
      "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials()));
  grpc::ClientContext context;
  context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(2));
  v1::ListModelsResponse list;
  EXPECT_FALSE(plain->ListModels(&context, v1::ListModelsRequest(), &list).ok());
  fs::remove_all(dir);
}

long ResidentKb() {
  std::ifstream status("/proc/self/status");
  std::string line;
  while (std::getline(status, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return 0;
}

TEST_F(ServerTest, ServerOpensAndCloses200StreamsWithoutLeaking) {
  ServerOptions options;
  options.max_streams = 16;
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 3);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  const v1::OpenSession open = testing::MakeOpen("tiny", source, target);
  auto run = [&](int count) {
    std::vector<std::thread> threads;
    std::atomic<int> failures{0};
    for (int t = 0; t < 8; ++t) {
      threads.emplace_back([&] {
        for (int i = 0; i < count / 8; ++i) {
          if (!testing::RunStream(stub_.get(), open, source.motion, 2).status.ok()) ++failures;
        }
      });
    }
    for (std::thread& thread : threads) thread.join();
    return failures.load();
  };
  EXPECT_EQ(run(40), 0);  // warm up allocator and channel
  const long before = ResidentKb();
  EXPECT_EQ(run(200), 0);
  const long after = ResidentKb();
  EXPECT_TRUE(WaitNoOpenStreams());
  std::cout << "[ 200 streams: RSS " << before << " kB -> " << after << " kB ]\n";
  EXPECT_LT(after - before, 20 * 1024);
  httplib::Client http("127.0.0.1", server_->metrics_port());
  auto metrics = http.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_THAT(metrics->body, HasSubstr("retarget_open_streams 0"));
  EXPECT_THAT(metrics->body, HasSubstr("retarget_streams_total 240"));
}

TEST_F(ServerTest, ServerTokenRequired) {
  ServerOptions options;
  options.token = "s3cret";
  StartServer(options);
  v1::ListModelsResponse list;
  {
    grpc::ClientContext context;
    EXPECT_EQ(stub_->ListModels(&context, v1::ListModelsRequest(), &list).error_code(),
              grpc::StatusCode::UNAUTHENTICATED);
  }
  {
    grpc::ClientContext context;
    context.AddMetadata("authorization", "Bearer wrong");
    auto stream = stub_->Stream(&context);
    stream->WritesDone();
    EXPECT_EQ(stream->Finish().error_code(), grpc::StatusCode::UNAUTHENTICATED);
  }
  grpc::ClientContext context;
  context.AddMetadata("authorization", "Bearer s3cret");
  EXPECT_TRUE(stub_->ListModels(&context, v1::ListModelsRequest(), &list).ok());
}

int FreePort() {
  // Bind port 0 to learn a free port, then close the socket again.
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in address{};
  address.sin_family = AF_INET;
  address.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t length = sizeof(address);
  int port = 0;
  if (bind(fd, reinterpret_cast<sockaddr*>(&address), sizeof(address)) == 0 &&
      getsockname(fd, reinterpret_cast<sockaddr*>(&address), &length) == 0) {
    port = ntohs(address.sin_port);
  }
  close(fd);
  return port;
}

TEST_F(ServerTest, ServerProcessDrainsOnSigtermAndExitsZero) {
  const std::string bin = testing::BinDir() + "/retarget-server";
  ASSERT_TRUE(fs::exists(bin));
  const int port = FreePort();
  const std::string listen = "127.0.0.1:" + std::to_string(port);
  const std::string log = models_dir_ + "/../server-" + std::to_string(port) + ".log";
  const pid_t pid = fork();
  ASSERT_GE(pid, 0);
  if (pid == 0) {
    if (freopen(log.c_str(), "w", stderr) == nullptr ||
        freopen("/dev/null", "w", stdout) == nullptr) {
      _exit(126);
    }
    execl(bin.c_str(), bin.c_str(), "--models", models_dir_.c_str(), "--listen", listen.c_str(),
          "--device", "cpu", "--metrics-listen", "", "--grace-s", "5", nullptr);
    _exit(127);
  }
  // Never leave the process behind, whatever fails below.
  struct Reaper {
    pid_t pid;
    bool reaped = false;
    ~Reaper() {
      if (!reaped) {
        kill(pid, SIGKILL);
        waitpid(pid, nullptr, 0);
      }
    }
  } reaper{pid};
  channel_ = grpc::CreateChannel(listen, grpc::InsecureChannelCredentials());
  stub_ = v1::Retargeter::NewStub(channel_);
  ASSERT_TRUE(WaitServing(std::chrono::seconds(20)));

  const Animation source = testing::ProceduralClip("average", "walk", 20);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  grpc::ClientContext context;
  auto stream = stub_->Stream(&context);
  v1::StreamRequest request;
  *request.mutable_open() = testing::MakeOpen("tiny", source, target);
  v1::StreamResponse response;
  ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  for (int f = 0; f < 5; ++f) {
    request.Clear();
    *request.mutable_frame() = testing::MakeFrame(source.motion, f);
    ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  }
  const Clock::time_point term = Clock::now();
  ASSERT_EQ(kill(pid, SIGTERM), 0);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_FALSE(WaitServing(std::chrono::milliseconds(100)));
  // New streams are refused; the open one finishes.
  testing::StreamResult refused =
      testing::RunStream(stub_.get(), testing::MakeOpen("tiny", source, target), source.motion, 1);
  EXPECT_EQ(refused.status.error_code(), grpc::StatusCode::UNAVAILABLE);
  for (int f = 5; f < 20; ++f) {
    request.Clear();
    *request.mutable_frame() = testing::MakeFrame(source.motion, f);
    ASSERT_TRUE(stream->Write(request) && stream->Read(&response)) << "frame " << f;
    EXPECT_EQ(response.frame().input_index(), f);
  }
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
  int status = 0;
  ASSERT_EQ(waitpid(pid, &status, 0), pid);
  reaper.reaped = true;
  std::ifstream log_file(log);
  const std::string server_log((std::istreambuf_iterator<char>(log_file)),
                               std::istreambuf_iterator<char>());
  EXPECT_THAT(server_log, HasSubstr("stopped (0 streams cancelled at the deadline)"));
  std::cout << "[ SIGTERM to exit: " << std::chrono::duration<double>(Clock::now() - term).count()
            << " s ]\n";
  EXPECT_TRUE(WIFEXITED(status));
  EXPECT_EQ(WEXITSTATUS(status), 0);
  fs::remove(log);
}

}  // namespace
}  // namespace retarget
