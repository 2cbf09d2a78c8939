// The Python client module (client/python/retarget_client, generated into
// build/python) against the real retarget-server on a tiny model: a clip and
// a stream, checked against the C++ client's RetargetClip of the same frames.
#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <nlohmann/json.hpp>

#include "model/core/canonical_skeleton.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/server/server_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using nlohmann::json;

class ServerPythonClientTest : public testing::ServerTest {};

json Vec3(const v1::Vec3& v) { return {v.x(), v.y(), v.z()}; }
json Quat(const v1::Quat& q) { return {q.w(), q.x(), q.y(), q.z()}; }

// A skeleton in the Python module's plain-data form.
json SkeletonJson(const v1::Skeleton& skeleton) {
  json joints = json::array();
  for (const v1::Joint& joint : skeleton.joints()) {
    joints.push_back({{"name", joint.name()},
                      {"parent", joint.parent()},
                      {"rest_translation", Vec3(joint.rest_translation())},
                      {"rest_rotation", Quat(joint.rest_rotation())},
                      {"rest_scale", Vec3(joint.rest_scale())}});
  }
  return {{"joints", joints}};
}

// Worst difference between a Python answer dict and a C++ answer.
double AnswerDifference(const json& answer, const v1::RetargetedFrame& expected) {
  double worst = 0.0;
  const json& t = answer.at("root_translation");
  worst = std::max({worst, std::abs(t[0].get<double>() - expected.root_translation().x()),
                    std::abs(t[1].get<double>() - expected.root_translation().y()),
                    std::abs(t[2].get<double>() - expected.root_translation().z())});
  const json& rotations = answer.at("rotations");
  if (static_cast<int>(rotations.size()) != expected.rotations_size()) return INFINITY;
  for (int j = 0; j < expected.rotations_size(); ++j) {
    const v1::Quat& q = expected.rotations(j);
    const double components[4] = {q.w(), q.x(), q.y(), q.z()};
    for (int c = 0; c < 4; ++c) {
      worst = std::max(worst, std::abs(rotations[j][c].get<double>() - components[c]));
    }
  }
  return worst;
}

TEST_F(ServerPythonClientTest, ServerPythonClientClipAndStream) {
  const std::string python = RETARGET_PYTHON;
  if (python.empty()) GTEST_SKIP() << "no python3 with grpc and protobuf (python3-grpcio)";
  const std::string module_dir = RETARGET_PYTHON_MODULE_DIR;
  ASSERT_TRUE(fs::exists(module_dir + "/retarget_client/retarget_pb2_grpc.py"))
      << "the Python module is not generated in " << module_dir;
  testing::ServerProcess process(models_dir_, {});
  channel_ = grpc::CreateChannel(process.address(), grpc::InsecureChannelCredentials());
  stub_ = v1::Retargeter::NewStub(channel_);
  ASSERT_TRUE(WaitServing(std::chrono::seconds(20))) << process.Log();

  const int frames = 30;
  const Animation source = testing::ProceduralClip("average", "walk", frames);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  const v1::OpenSession open = testing::MakeOpen("tiny", source, target);
  json job = {{"model", "tiny"},
              {"fps", open.fps()},
              {"source", SkeletonJson(open.source())},
              {"target", SkeletonJson(open.target())},
              {"frames", json::array()},
              {"canonical_names", json::array()}};
  for (std::string_view name : kCanonicalNames) job["canonical_names"].push_back(std::string(name));
  v1::RetargetClipRequest reference_request;
  *reference_request.mutable_session() = open;
  for (int f = 0; f < frames; ++f) {
    const v1::Frame frame = testing::MakeFrame(source.motion, f);
    json rotations = json::array();
    for (const v1::Quat& q : frame.rotations()) rotations.push_back(Quat(q));
    job["frames"].push_back(
        {{"root_translation", Vec3(frame.root_translation())}, {"rotations", rotations}});
    *reference_request.add_frames() = frame;
  }
  v1::RetargetClipResponse reference;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->RetargetClip(&context, reference_request, &reference).ok());
  }

  const std::string dir = testing::MakeTempDir();
  std::ofstream(dir + "/in.json") << job.dump();
  const std::string command = "PYTHONPATH=" + module_dir + " " + python + " " +
                              RETARGET_SOURCE_DIR "/tests/server/python_client_check.py --server " +
                              process.address() + " --input " + dir + "/in.json --output " + dir +
                              "/out.json";
  std::string output;
  ASSERT_EQ(testing::RunShell(command, &output), 0) << command << "\n" << output;
  std::ifstream in(dir + "/out.json");
  const json result = json::parse(in);

  ASSERT_EQ(result.at("models").size(), 1u);
  EXPECT_EQ(result["models"][0]["name"], "tiny");
  EXPECT_EQ(result["models"][0]["versions"][0]["state"], "READY");
  const json& clip = result.at("clip");
  EXPECT_EQ(clip["model"], "tiny");
  EXPECT_EQ(clip["version"], 1);
  EXPECT_EQ(clip["target_joints"].size(), static_cast<size_t>(target.size()));
  EXPECT_EQ(result["stream_opened"]["version"], 1);
  ASSERT_EQ(clip["frames"].size(), static_cast<size_t>(frames));
  ASSERT_EQ(result["stream"].size(), static_cast<size_t>(frames));
  double worst = 0.0;
  for (int f = 0; f < frames; ++f) {
    EXPECT_EQ(clip["frames"][f]["index"], f);
    EXPECT_EQ(result["stream"][f]["index"], f);
    worst = std::max({worst, AnswerDifference(clip["frames"][f], reference.frames(f)),
                      AnswerDifference(result["stream"][f], reference.frames(f))});
  }
  std::cout << "[ Python clip and stream vs the C++ client: max difference " << worst << " ]\n";
  // Both clients read the same float32 answers of one fp32 server, and Python's floats hold
  // them exactly: measured 0. 1e-6 (absolute, on values up to a few hundred cm, i.e. below
  // one float32 ulp there) is room for a client that prints fewer digits, not for a
  // conversion that changes a value.
  EXPECT_LT(worst, 1e-6);

  // contacts=True plants the feet (the server's default is off), clip and stream alike.
  EXPECT_EQ(clip["feet_planted"], false);
  EXPECT_EQ(result["stream_opened"]["feet_planted"], false);
  const json& planted = result.at("planted_clip");
  EXPECT_EQ(planted["feet_planted"], true);
  EXPECT_EQ(result["planted_stream_opened"]["feet_planted"], true);
  ASSERT_EQ(planted["frames"].size(), static_cast<size_t>(frames));
  ASSERT_EQ(result["planted_stream"].size(), static_cast<size_t>(frames));
  double planted_vs_stream = 0.0;
  for (int f = 0; f < frames; ++f) {
    for (size_t j = 0; j < planted["frames"][f]["rotations"].size(); ++j) {
      for (int k = 0; k < 4; ++k) {
        planted_vs_stream = std::max(
            planted_vs_stream, std::abs(planted["frames"][f]["rotations"][j][k].get<double>() -
                                        result["planted_stream"][f]["rotations"][j][k].get<double>()));
      }
    }
  }
  EXPECT_EQ(planted_vs_stream, 0.0);
  // queue_policy: "answer_all" above says 0 (never skips); "skip_late" gets the
  // server's bound, and each frame is answered or listed as skipped, once.
  EXPECT_EQ(result["stream_opened"]["answer_deadline_us"], 0);
  EXPECT_EQ(result["skipping_stream_opened"]["answer_deadline_us"], 83333);  // 2.5 periods at 30 fps
  std::vector<int> seen(frames, 0);
  for (const json& answer : result.at("skipping_stream")) {
    for (const json& skipped : answer["skipped"]) ++seen.at(skipped.get<int>());
    ++seen.at(answer["index"].get<int>());
  }
  EXPECT_EQ(std::count(seen.begin(), seen.end(), 1), frames);
  // A renamed rig with source_joint_map is served as the named one.
  const json& mapped = result.at("mapped_clip")["frames"];
  ASSERT_EQ(mapped.size(), clip["frames"].size());
  for (size_t f = 0; f < mapped.size(); ++f) {
    EXPECT_EQ(mapped[f]["rotations"], clip["frames"][f]["rotations"]) << f;
    EXPECT_EQ(mapped[f]["root_translation"], clip["frames"][f]["root_translation"]) << f;
  }
  // The first frame as the source's reference pose (source_reference_frame=0
  // in a clip, source_reference_pose in a stream): the answers of a C++ call
  // sending the same OpenSession.source_reference_pose.
  v1::RetargetClipRequest referenced_request = reference_request;
  *referenced_request.mutable_session()->mutable_source_reference_pose() =
      testing::MakeFrame(source.motion, 0);
  v1::RetargetClipResponse referenced_expected;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->RetargetClip(&context, referenced_request, &referenced_expected).ok());
  }
  const json& referenced = result.at("referenced_clip");
  EXPECT_EQ(referenced["source_reference"], referenced_expected.session().source_reference());
  EXPECT_EQ(result["referenced_stream_opened"]["source_reference"],
            referenced_expected.session().source_reference());
  EXPECT_THAT(referenced["source_reference"].get<std::string>(), ::testing::HasSubstr("frame 0"));
  ASSERT_EQ(referenced["frames"].size(), static_cast<size_t>(frames));
  ASSERT_EQ(result["referenced_stream"].size(), static_cast<size_t>(frames));
  double referenced_worst = 0.0;
  for (int f = 0; f < frames; ++f) {
    referenced_worst = std::max(
        {referenced_worst, AnswerDifference(referenced["frames"][f], referenced_expected.frames(f)),
         AnswerDifference(result["referenced_stream"][f], referenced_expected.frames(f))});
  }
  EXPECT_LT(referenced_worst, 1e-6);
  fs::remove_all(dir);
}

// The README's Python examples, run as it says, against the server holding the
// project's own models (models/, the shipped default): a pipeline user's first
// call works on a humanoid rig.
TEST_F(ServerPythonClientTest, ServerPythonExamplesRunAgainstTheShippedModel) {
  const std::string python = RETARGET_PYTHON;
  if (python.empty()) GTEST_SKIP() << "no python3 with grpc and protobuf (python3-grpcio)";
  testing::ServerProcess process(RETARGET_SOURCE_DIR "/models", {});
  channel_ = grpc::CreateChannel(process.address(), grpc::InsecureChannelCredentials());
  stub_ = v1::Retargeter::NewStub(channel_);
  ASSERT_TRUE(WaitServing(std::chrono::seconds(60))) << process.Log();
  const std::string prefix = "PYTHONPATH=" RETARGET_PYTHON_MODULE_DIR " " + python + " " +
                             RETARGET_SOURCE_DIR "/client/python/examples/";
  std::string output;
  const std::string clip = prefix + "send_clip.py --server " + process.address();
  ASSERT_EQ(testing::RunShell(clip, &output), 0) << clip << "\n" << output;
  EXPECT_THAT(output, ::testing::HasSubstr("model default version"));
  EXPECT_THAT(output, ::testing::HasSubstr("60 frames"));
  const std::string streamed =
      prefix + "stream_frames.py --server " + process.address() + " --frames 60 --contacts";
  ASSERT_EQ(testing::RunShell(streamed, &output), 0) << streamed << "\n" << output;
  EXPECT_THAT(output, ::testing::HasSubstr("'feet_planted': True"));
  EXPECT_THAT(output, ::testing::HasSubstr("frames 60"));
}

}  // namespace
}  // namespace retarget
