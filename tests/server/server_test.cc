#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <memory>
#include <string>
#include <thread>
#include <vector>

#include <gmock/gmock.h>
#include <google/protobuf/descriptor.pb.h>
#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <httplib.h>

#include "model/core/body_ratios.h"
#include "model/core/copy_retarget.h"
#include "model/core/features.h"
#include "model/core/foot_planting.h"
#include "model/core/forward_kinematics.h"
#include "model/core/joint_map.h"
#include "model/core/motion_io.h"
#include "model/core/procedural.h"
#include "model/core/reference_pose.h"
#include "reflection.pb.h"
#include "tests/model/core/capture_conventions.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/server/raw_http2_client.h"
#include "tests/server/server_test_util.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::AllOf;
using ::testing::HasSubstr;
using Clock = std::chrono::steady_clock;

using testing::ServerTest;

using testing::QuatDistance;

TEST_F(ServerTest, ServerStreamAndClipEqualRetargetApply) {
  // A contractive network, so that the offline bound holds over the whole clip.
  ASSERT_TRUE(testing::SaveTinyModel(models_dir_, "calm", 7, 1, testing::kCalmWeightNoise).ok());
  StartServer();
  std::string log;
  const std::string data = testing::GeneratedClipsDir(&log);
  ASSERT_FALSE(data.empty()) << log;
  const std::string bin = testing::BinDir() + "/retarget";
  const std::string source_path = data + "/average/walk.bvh";
  const std::string target_path = data + "/tall/squat.bvh";
  const std::string out_path = data + "/out.bvh";
  ASSERT_EQ(
      testing::RunShell(bin + " apply --model " + models_dir_ + "/calm --source " + source_path +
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

  const v1::OpenSession open = testing::MakeOpen("calm", *source, target->skeleton);
  testing::StreamResult streamed = testing::RunStream(stub_.get(), open, source->motion, frames);
  ASSERT_TRUE(streamed.status.ok()) << streamed.status.error_message();
  EXPECT_EQ(streamed.opened.model(), "calm");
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

  for (int f = 0; f < frames; ++f) {
    const v1::RetargetedFrame& s = streamed.frames[f];
    EXPECT_EQ(s.input_index(), f);
    EXPECT_EQ(s.capture_time_us(), 1000 * f);
    ASSERT_EQ(s.rotations_size(), target->skeleton.size());
    for (int j = 0; j < s.rotations_size(); ++j) {
      // Clip == stream exactly (the same stream path, batch of one).
      EXPECT_EQ(clip.frames(f).rotations(j).SerializeAsString(),
                s.rotations(j).SerializeAsString());
    }
  }
  double worst_rotation = 0.0;
  const double worst =
      testing::MaxDifferenceFromOffline(streamed.frames, offline->motion, &worst_rotation);
  EXPECT_LT(worst, testing::kOfflineBvhTolerance);
  std::cout << "[ server vs retarget apply: max difference " << worst << ", rotations "
            << worst_rotation << " ]\n";
  fs::remove_all(data);
}

// A capture whose reference pose is derived (no T-pose in it: a standing frame
// straightened, its feet at the pitch they lie flat with over the clip)
// through `retarget-client clip` gives what `retarget apply` gives: the client
// sends the straightened pose, the server has no clip to read the feet from.
TEST_F(ServerTest, ServerRetargetsADerivedReferenceThroughTheClientAsRetargetApplyDoes) {
  ASSERT_TRUE(testing::SaveTinyModel(models_dir_, "calm", 7, 1, testing::kCalmWeightNoise).ok());
  StartServer();
  std::string log;
  const std::string data = testing::GeneratedClipsDir(&log);
  ASSERT_FALSE(data.empty()) << log;
  const std::string bin = testing::BinDir();
  Animation capture = testing::CalibratedWalk(HumanoidProportions());
  for (const testing::Convention& c : testing::Conventions()) {
    if (c.name == "bones_along_x" || c.name == "z_up") capture = c.make(capture);
  }
  // Without its calibration frame the walk has no T-pose.
  Motion walk = capture.motion;
  walk.rotations.erase(walk.rotations.begin(), walk.rotations.begin() + walk.joint_count);
  walk.translations.erase(walk.translations.begin(), walk.translations.begin() + walk.joint_count);
  capture.motion = walk;
  const std::string source_path = data + "/capture.bvh";
  ASSERT_TRUE(WriteMotionFile(capture, source_path).ok());
  // `retarget apply` and `retarget-client clip` of one pair: the worst joint
  // distance between their results.
  const auto worst_difference = [&](const std::string& source, const std::string& target) {
    std::string log;
    EXPECT_EQ(testing::RunShell(bin + "/retarget apply --model " + models_dir_ + "/calm --source " +
                                    source + " --target " + target + " --out " + data +
                                    "/apply.bvh --device cpu",
                                &log),
              0)
        << log;
    EXPECT_THAT(log, HasSubstr("a standing frame, straightened")) << source;
    EXPECT_EQ(testing::RunShell(bin + "/retarget-client --server 127.0.0.1:" +
                                    std::to_string(server_->port()) +
                                    " clip --model calm --source " + source + " --target " +
                                    target + " --out " + data + "/client.bvh",
                                &log),
              0)
        << log;
    const absl::StatusOr<Animation> offline = ReadMotionFile(data + "/apply.bvh");
    const absl::StatusOr<Animation> served = ReadMotionFile(data + "/client.bvh");
    if (!offline.ok() || !served.ok()) return 1e9;
    const std::vector<glm::dvec3> a = WorldPositions(offline->skeleton, offline->motion);
    const std::vector<glm::dvec3> b = WorldPositions(served->skeleton, served->motion);
    if (a.size() != b.size()) return 1e9;
    double worst = 0.0;
    for (size_t i = 0; i < a.size(); ++i) worst = std::max(worst, glm::length(a[i] - b[i]));
    std::cout << "[ " << source << ": client clip vs retarget apply, max position difference "
              << worst << " ]\n";
    return worst;
  };
  // BVH text and float32 on the wire, on bodies of about 170 cm.
  EXPECT_LT(worst_difference(source_path, data + "/tall/squat.bvh"), 0.1);
  // A real capture whose first standing frame has a foot off flat. The client
  // used to send that raw frame, and the server straightened it with the
  // frame's own foot pitch: 30.5 cm apart. Measured now 0.14 cm, the learned
  // model's answer to float32 inputs on a 162 cm body; bounded at 0.5 cm.
  if (!testing::UnpackedDataDir().empty()) {
    const std::string unpacked = testing::UnpackedDataDir();
    EXPECT_LT(worst_difference(unpacked + "/foreign-mocap/bandai/dataset-1_walk_normal_001.bvh",
                               unpacked + "/mixamo/rest/Aj.bvh"),
              0.5);
  }
  fs::remove_all(data);
}

// A capture-convention source (Z up, bones along X: its zero pose is a folded
// figure) streams as `retarget apply` retargets it when the client sends the
// file's reference frame (OpenSession.source_reference_pose, as
// retarget-client does), stream and clip alike; without it the session still
// answers and says its reference is doubtful.
TEST_F(ServerTest, ServerRetargetsACaptureConventionSourceAsRetargetApplyDoes) {
  ASSERT_TRUE(testing::SaveTinyModel(models_dir_, "calm", 7, 1, testing::kCalmWeightNoise).ok());
  StartServer();
  std::string log;
  const std::string data = testing::GeneratedClipsDir(&log);
  ASSERT_FALSE(data.empty()) << log;
  const std::string bin = testing::BinDir() + "/retarget";
  const std::vector<testing::Convention> conventions = testing::Conventions();
  Animation capture = testing::CalibratedWalk(HumanoidProportions());
  for (const testing::Convention& c : conventions) {
    if (c.name == "bones_along_x" || c.name == "z_up") capture = c.make(capture);
  }
  const std::string source_path = data + "/capture.bvh";
  ASSERT_TRUE(WriteMotionFile(capture, source_path).ok());
  const std::string target_path = data + "/tall/squat.bvh";
  const std::string out_path = data + "/out.bvh";
  ASSERT_EQ(
      testing::RunShell(bin + " apply --model " + models_dir_ + "/calm --source " + source_path +
                            " --target " + target_path + " --out " + out_path + " --device cpu",
                        &log),
      0)
      << log;
  EXPECT_THAT(log, HasSubstr("reference pose a T-pose frame (frame 0); up +Z"));
  absl::StatusOr<Animation> source = ReadMotionFile(source_path);
  absl::StatusOr<Animation> target = ReadMotionFile(target_path);
  absl::StatusOr<Animation> offline = ReadMotionFile(out_path);
  ASSERT_TRUE(source.ok() && target.ok() && offline.ok());
  const int frames = source->motion.frame_count();
  absl::StatusOr<ReferencePose> reference =
      FindReferencePose(source->skeleton, testing::MapOrDie(source->skeleton), &source->motion);
  ASSERT_TRUE(reference.ok()) << reference.status();
  ASSERT_GE(reference->frame, 0);

  v1::OpenSession open = testing::MakeOpen("calm", *source, target->skeleton);
  *open.mutable_source_reference_pose() = testing::MakeFrame(source->motion, reference->frame);
  testing::StreamResult streamed = testing::RunStream(stub_.get(), open, source->motion, frames);
  ASSERT_TRUE(streamed.status.ok()) << streamed.status.error_message();
  EXPECT_THAT(streamed.opened.source_reference(), HasSubstr("the given frame"));
  EXPECT_THAT(streamed.opened.source_reference(), HasSubstr("up +Z"));
  EXPECT_EQ(streamed.opened.target_reference(), "");  // the procedural target is the project's
  ASSERT_EQ(static_cast<int>(streamed.frames.size()), frames);
  EXPECT_LT(testing::MaxDifferenceFromOffline(streamed.frames, offline->motion),
            testing::kOfflineBvhTolerance);

  v1::RetargetClipRequest clip_request;
  *clip_request.mutable_session() = open;
  for (int f = 0; f < frames; ++f)
    *clip_request.add_frames() = testing::MakeFrame(source->motion, f);
  v1::RetargetClipResponse clip;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->RetargetClip(&context, clip_request, &clip).ok());
  ASSERT_EQ(clip.frames_size(), frames);
  for (int j = 0; j < clip.frames(frames - 1).rotations_size(); ++j) {
    EXPECT_EQ(clip.frames(frames - 1).rotations(j).SerializeAsString(),
              streamed.frames[frames - 1].rotations(j).SerializeAsString());
  }

  const testing::StreamResult unsure = testing::RunStream(
      stub_.get(), testing::MakeOpen("calm", *source, target->skeleton), source->motion, frames);
  ASSERT_TRUE(unsure.status.ok()) << unsure.status.error_message();
  EXPECT_THAT(unsure.opened.source_reference(), HasSubstr("DOUBTFUL"));
  EXPECT_EQ(static_cast<int>(unsure.frames.size()), frames);

  // A reference pose that does not fit the skeleton is refused naming the field.
  v1::OpenSession bad = open;
  bad.mutable_source_reference_pose()->mutable_rotations()->RemoveLast();
  const testing::StreamResult refused =
      testing::RunStream(stub_.get(), bad, source->motion, frames);
  EXPECT_EQ(refused.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(refused.status.error_message(), HasSubstr("source_reference_pose"));
  fs::remove_all(data);
}

// The residual variant (the default model's) loads, passes the load check and
// streams; with zero heads it is copy, so the stream must equal copy.
// The largest QuatDistance between a stream's answers and copy's pose of the
// same frames (copy computed here).
double MaxRotationOffCopy(const testing::StreamResult& streamed, const Animation& source,
                          const Skeleton& target) {
  absl::StatusOr<Motion> copy =
      CopyRetarget(source, testing::MapOrDie(source.skeleton), target, testing::MapOrDie(target));
  EXPECT_TRUE(copy.ok()) << copy.status();
  if (!copy.ok()) return 1e9;
  double worst = 0.0;
  for (size_t f = 0; f < streamed.frames.size(); ++f) {
    for (int j = 0; j < target.size(); ++j) {
      worst = std::max(worst, QuatDistance(streamed.frames[f].rotations(j),
                                           copy->rotation(static_cast<int>(f), j)));
    }
  }
  return worst;
}

TEST_F(ServerTest, ServerServesTheResidualVariant) {
  ASSERT_TRUE(testing::SaveZeroHeadResidualModel(models_dir_, "residual").ok());
  StartServer();
  const Animation source = testing::ProceduralClip("average", "walk", 30);
  const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
  const v1::OpenSession open = testing::MakeOpen("residual", source, target);
  testing::StreamResult streamed = testing::RunStream(stub_.get(), open, source.motion, 30);
  ASSERT_TRUE(streamed.status.ok()) << streamed.status.error_message();
  EXPECT_EQ(streamed.opened.model(), "residual");
  ASSERT_EQ(static_cast<int>(streamed.frames.size()), 30);
  // Zero heads are copy; the path adds float32 (the network's FK, the wire):
  // quaternion components within a few 2^-24 of copy's (1e-4 leaves a factor
  // of ~100; a correction of any size would be above it).
  EXPECT_LT(MaxRotationOffCopy(streamed, source, target), 1e-4);
}

// OpenSession.contacts plants the feet of a stream and of a clip alike (the
// zero-head residual model is copy, so the answers are copy planted); the
// default is off and SessionOpened says which; an unknown value is refused.
TEST_F(ServerTest, ServerPlantsTheFeetWhenAskedStreamAndClipAlike) {
  ASSERT_TRUE(testing::SaveZeroHeadResidualModel(models_dir_, "residual").ok());
  StartServer();
  const Animation source = testing::ProceduralClip("average", "walk", 60);
  const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
  const JointMap source_map = testing::MapOrDie(source.skeleton);
  const JointMap target_map = testing::MapOrDie(target);
  absl::StatusOr<Motion> planted = CopyRetarget(source, source_map, target, target_map);
  ASSERT_TRUE(planted.ok());
  ASSERT_TRUE(
      PlantFeet(source, source_map, target, target_map, FootPlantingOptions(), &*planted).ok());

  v1::OpenSession open = testing::MakeOpen("residual", source, target);
  testing::StreamResult plain = testing::RunStream(stub_.get(), open, source.motion, 60);
  ASSERT_TRUE(plain.status.ok()) << plain.status.error_message();
  EXPECT_FALSE(plain.opened.feet_planted());
  open.set_contacts(v1::FOOT_CONTACTS_ON);
  testing::StreamResult streamed = testing::RunStream(stub_.get(), open, source.motion, 60);
  ASSERT_TRUE(streamed.status.ok()) << streamed.status.error_message();
  EXPECT_TRUE(streamed.opened.feet_planted());
  ASSERT_EQ(streamed.frames.size(), 60u);
  double worst = 0.0, moved = 0.0;
  for (int f = 0; f < 60; ++f) {
    for (int j = 0; j < target.size(); ++j) {
      worst =
          std::max(worst, QuatDistance(streamed.frames[f].rotations(j), planted->rotation(f, j)));
      moved = std::max(moved, QuatDistance(plain.frames[f].rotations(j), planted->rotation(f, j)));
    }
  }
  EXPECT_LT(worst, testing::kOfflineBvhTolerance);  // apply's BVH (server_test_util.h)
  EXPECT_GT(moved, 1e-3);  // planting did change the legs

  v1::RetargetClipRequest clip_request;
  *clip_request.mutable_session() = open;
  for (int f = 0; f < 60; ++f) *clip_request.add_frames() = testing::MakeFrame(source.motion, f);
  v1::RetargetClipResponse clip;
  {
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->RetargetClip(&context, clip_request, &clip).ok());
  }
  EXPECT_TRUE(clip.session().feet_planted());
  ASSERT_EQ(clip.frames_size(), 60);
  for (int f = 0; f < 60; ++f) {
    for (int j = 0; j < target.size(); ++j) {
      ASSERT_EQ(clip.frames(f).rotations(j).SerializeAsString(),
                streamed.frames[f].rotations(j).SerializeAsString())
          << f;
    }
  }

  open.set_contacts(static_cast<v1::FootContacts>(7));
  testing::StreamResult bad = testing::RunStream(stub_.get(), open, source.motion, 1);
  EXPECT_EQ(bad.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(bad.status.error_message(), HasSubstr("contacts: unknown value 7"));
}

// A rig whose joint names nobody recognises is mapped by its shape and served
// exactly like the same rig with Mixamo names. One whose shape does not show
// either (bones along X: its rest pose is a line, and an open carries no
// motion) is refused with an error naming the OpenSession field to send; with
// source_joint_map (canonical -> name) it is served exactly like the named one.
TEST_F(ServerTest, ServerTakesJointMapsFromOpenSession) {
  StartServer();
  const Animation source = testing::ProceduralClip("average", "walk", 20);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  const auto rename = [](Animation a) {
    for (int j = 0; j < a.skeleton.size(); ++j) a.skeleton.joints[j].name = "j" + std::to_string(j);
    return a;
  };
  const auto same_pose = [](const testing::StreamResult& a, const testing::StreamResult& b) {
    ASSERT_EQ(a.frames.size(), b.frames.size());
    for (size_t f = 0; f < a.frames.size(); ++f) {
      // (Whole frames differ in server_latency_us; the pose must not.)
      EXPECT_EQ(a.frames[f].root_translation().SerializeAsString(),
                b.frames[f].root_translation().SerializeAsString());
      for (int j = 0; j < a.frames[f].rotations_size(); ++j) {
        EXPECT_EQ(a.frames[f].rotations(j).SerializeAsString(),
                  b.frames[f].rotations(j).SerializeAsString());
      }
    }
  };
  testing::StreamResult named =
      testing::RunStream(stub_.get(), testing::MakeOpen("tiny", source, target), source.motion, 20);
  ASSERT_TRUE(named.status.ok()) << named.status.error_message();
  testing::StreamResult by_shape = testing::RunStream(
      stub_.get(), testing::MakeOpen("tiny", rename(source), target), source.motion, 20);
  ASSERT_TRUE(by_shape.status.ok()) << by_shape.status.error_message();
  same_pose(by_shape, named);
  EXPECT_THAT(by_shape.opened.source_mapping(), HasSubstr("mapped by its shape"));
  EXPECT_EQ(named.opened.source_mapping(), "");

  Animation along_x;
  for (const testing::Convention& convention : testing::Conventions()) {
    if (convention.name == "bones_along_x") along_x = convention.make(source);
  }
  ASSERT_GT(along_x.skeleton.size(), 0);
  testing::StreamResult named_along_x = testing::RunStream(
      stub_.get(), testing::MakeOpen("tiny", along_x, target), along_x.motion, 20);
  ASSERT_TRUE(named_along_x.status.ok()) << named_along_x.status.error_message();
  v1::OpenSession open = testing::MakeOpen("tiny", rename(along_x), target);
  testing::StreamResult refused = testing::RunStream(stub_.get(), open, along_x.motion, 1);
  EXPECT_EQ(refused.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(refused.status.error_message(), HasSubstr("source_joint_map, a map"));
  EXPECT_THAT(refused.status.error_message(), ::testing::Not(HasSubstr("--joint-map")));
  // The procedural rig's joints are the canonical ones in canonical order.
  for (int c = 0; c < kCanonicalJointCount; ++c) {
    (*open.mutable_source_joint_map())[std::string(kCanonicalNames[c])] = "j" + std::to_string(c);
  }
  testing::StreamResult mapped = testing::RunStream(stub_.get(), open, along_x.motion, 20);
  ASSERT_TRUE(mapped.status.ok()) << mapped.status.error_message();
  same_pose(mapped, named_along_x);
  // Or, with no map, the reference pose the client sends shows the shape.
  v1::OpenSession with_pose = testing::MakeOpen("tiny", rename(along_x), target);
  v1::OpenSession named_with_pose = testing::MakeOpen("tiny", along_x, target);
  *with_pose.mutable_source_reference_pose() = testing::MakeFrame(along_x.motion, 0);
  *named_with_pose.mutable_source_reference_pose() = testing::MakeFrame(along_x.motion, 0);
  testing::StreamResult posed = testing::RunStream(stub_.get(), with_pose, along_x.motion, 20);
  ASSERT_TRUE(posed.status.ok()) << posed.status.error_message();
  EXPECT_THAT(posed.opened.source_mapping(), HasSubstr("mapped by its shape"));
  testing::StreamResult named_posed =
      testing::RunStream(stub_.get(), named_with_pose, along_x.motion, 20);
  ASSERT_TRUE(named_posed.status.ok()) << named_posed.status.error_message();
  same_pose(posed, named_posed);
  (*open.mutable_source_joint_map())["Hips"] = "no_such_joint";
  testing::StreamResult bad = testing::RunStream(stub_.get(), open, along_x.motion, 1);
  EXPECT_EQ(bad.status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(bad.status.error_message(), HasSubstr("no_such_joint"));
}

// A model with a trust region: SessionOpened says how much of its correction
// a pair gets and why; ListModels carries the training span. A body far
// outside it is served copy's pose; the old model (no trust region) has no
// correction_trust at all.
TEST_F(ServerTest, ServerReportsTheTrustRegionAndServesCopyFarOutsideIt) {
  const Animation source = testing::ProceduralClip("average", "walk", 20);
  const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
  const JointMap target_map = testing::MapOrDie(target);
  const std::vector<float> s = SkeletonVector(CanonicalRestTransforms(target, target_map));
  const BodyRatios rt = *BodyRatiosFromSkeletonVector(s.data());
  BodySpan far;  // every ratio 1 to 2 above the target's
  for (int i = 0; i < kBodyRatioCount; ++i) {
    far.min[i] = rt[i] + 1.0;
    far.max[i] = rt[i] + 2.0;
  }
  NetworkConfig config;
  config.trust_region = NetworkConfig::TrustRule{0.05, 0.3, far};
  ASSERT_TRUE(testing::SaveResidualModel(models_dir_, "trusty", config).ok());
  StartServer();  // SERVING once any model ("tiny") is ready: wait for "trusty" too
  testing::StreamResult streamed;
  for (int i = 0; i < 250; ++i) {
    streamed = testing::RunStream(stub_.get(), testing::MakeOpen("trusty", source, target),
                                  source.motion, 20);
    if (streamed.status.error_code() != grpc::StatusCode::NOT_FOUND) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  ASSERT_TRUE(streamed.status.ok()) << streamed.status.error_message();
  ASSERT_TRUE(streamed.opened.has_correction_trust());
  EXPECT_EQ(streamed.opened.correction_trust(), 0.0f);
  EXPECT_THAT(streamed.opened.correction_note(), HasSubstr("target: leg"));
  EXPECT_LT(MaxRotationOffCopy(streamed, source, target), 1e-4);
  v1::ListModelsResponse list;
  grpc::ClientContext context;
  ASSERT_TRUE(stub_->ListModels(&context, v1::ListModelsRequest(), &list).ok());
  bool found = false;
  for (const v1::ModelInfo& model : list.models()) {
    if (model.name() == "trusty") {
      found = true;
      const v1::TrainingBodies& bodies = model.versions(0).training_bodies();
      ASSERT_EQ(bodies.ratios_size(), kBodyRatioCount);
      EXPECT_EQ(bodies.ratios(0), "leg");
      EXPECT_FLOAT_EQ(bodies.min(0), far.min[0]);
      EXPECT_EQ(bodies.beyond(), 0.3);
    } else {
      EXPECT_FALSE(model.versions(0).has_training_bodies()) << model.name();
    }
  }
  EXPECT_TRUE(found);
  testing::StreamResult plain =
      testing::RunStream(stub_.get(), testing::MakeOpen("tiny", source, target), source.motion, 1);
  ASSERT_TRUE(plain.status.ok());
  EXPECT_FALSE(plain.opened.has_correction_trust());
}

// --precision bf16 serves end to end (the zero-head residual model is copy in
// any precision: its heads multiply the bf16 GRUs' outputs by 0); a bad
// spelling is refused before anything starts.
TEST_F(ServerTest, ServerServesWithBf16GrusAndRefusesAnUnknownPrecision) {
  ASSERT_TRUE(testing::SaveZeroHeadResidualModel(models_dir_, "residual").ok());
  ServerOptions options;
  options.precision = "bf16";
  StartServer(options);
  EXPECT_EQ(server_->precision(), Precision::kBFloat16);
  const Animation source = testing::ProceduralClip("average", "walk", 20);
  const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
  testing::StreamResult streamed = testing::RunStream(
      stub_.get(), testing::MakeOpen("residual", source, target), source.motion, 20);
  ASSERT_TRUE(streamed.status.ok()) << streamed.status.error_message();
  absl::StatusOr<Motion> copy =
      CopyRetarget(source, testing::MapOrDie(source.skeleton), target, testing::MapOrDie(target));
  ASSERT_TRUE(copy.ok()) << copy.status();
  ASSERT_EQ(static_cast<int>(streamed.frames.size()), 20);
  double worst = 0.0;
  for (int f = 0; f < 20; ++f) {
    for (int j = 0; j < target.size(); ++j) {
      worst = std::max(worst, QuatDistance(streamed.frames[f].rotations(j), copy->rotation(f, j)));
    }
  }
  EXPECT_LT(worst, testing::kOfflineBvhTolerance);  // apply's BVH (server_test_util.h)

  ServerOptions bad;
  bad.models_dir = models_dir_;
  bad.listen = "127.0.0.1:0";
  bad.metrics_listen = "";
  bad.precision = "fp16";
  absl::StatusOr<std::unique_ptr<RetargetServer>> refused = RetargetServer::Start(bad);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(refused.status().message()), ::testing::HasSubstr("'fp16'"));
  // The overload and loader settings are refused naming their flag.
  bad.precision = "fp32";
  bad.answer_deadline_periods = -1.0;
  refused = RetargetServer::Start(bad);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(refused.status().message()),
              ::testing::HasSubstr("--answer-deadline-periods: must be >= 0"));
  bad.answer_deadline_periods = 2.5;
  bad.loader_nice = 25;
  refused = RetargetServer::Start(bad);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(refused.status().message()),
              ::testing::HasSubstr("--loader-nice: must be 0 to 19"));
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
  // Five steps took some of the inference thread's CPU, and the process used at least that.
  const double step_cpu = testing::MetricValue(response->body, "retarget_step_cpu_seconds_total");
  EXPECT_GT(step_cpu, 0.0);
  EXPECT_GE(testing::MetricValue(response->body, "process_cpu_seconds_total"), step_cpu);
}

// A second server on a port the first holds is refused naming the address,
// unless both ask to share it (--reuse-port on: the kernel then spreads new
// connections between them).
TEST_F(ServerTest, ServerRefusesAPortAnotherServerHoldsUnlessBothShareIt) {
  StartServer();
  ServerOptions second;
  second.models_dir = models_dir_;
  second.device = "cpu";
  second.metrics_listen = "";
  second.listen = "127.0.0.1:" + std::to_string(server_->port());
  absl::StatusOr<std::unique_ptr<RetargetServer>> refused = RetargetServer::Start(second);
  ASSERT_FALSE(refused.ok());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kUnavailable);
  EXPECT_THAT(std::string(refused.status().message()),
              ::testing::HasSubstr("cannot listen on " + second.listen));
  EXPECT_TRUE(WaitServing(std::chrono::seconds(1)));  // the first goes on serving

  ServerOptions shared = second;
  shared.listen = "127.0.0.1:0";
  shared.reuse_port = true;
  absl::StatusOr<std::unique_ptr<RetargetServer>> first = RetargetServer::Start(shared);
  ASSERT_TRUE(first.ok()) << first.status();
  shared.listen = "127.0.0.1:" + std::to_string((*first)->port());
  absl::StatusOr<std::unique_ptr<RetargetServer>> beside = RetargetServer::Start(shared);
  ASSERT_TRUE(beside.ok()) << beside.status();
  EXPECT_EQ((*beside)->port(), (*first)->port());
}

TEST_F(ServerTest, ServerHealthNotServingWithoutAModel) {
  fs::remove_all(models_dir_ + "/tiny");
  StartServer(ServerOptions(), /*wait_until_serving=*/false);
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
      testing::ClientStream stream(stub_.get(), open);
      if (!stream.is_open()) return;
      results[i].opened = stream.opened();
      ++opened;
      stream.SendAndReceive(source.motion, 0, 40, &results[i].frames, 50);
      results[i].status = stream.Finish();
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
  testing::StageCorruptVersion(staging + "/tiny/2", staging, "tiny", 2, 3);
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
  using testing::FrameRequest;
  using testing::OpenRequest;
  auto expect_good_stream_works = [&] {
    testing::StreamResult ok = testing::RunStream(stub_.get(), good, source.motion, 3);
    EXPECT_TRUE(ok.status.ok()) << ok.status.error_message();
    EXPECT_EQ(ok.frames.size(), 3u);
  };

  v1::OpenSession unknown = good;
  unknown.set_model("nope");
  grpc::Status status = stream_with({OpenRequest(unknown)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::NOT_FOUND);
  EXPECT_THAT(status.error_message(), HasSubstr("nope"));
  expect_good_stream_works();

  status = stream_with({FrameRequest(testing::MakeFrame(source.motion, 0))});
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
  status = stream_with({OpenRequest(unmappable)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("open.source"));

  v1::OpenSession no_target = good;
  no_target.clear_target();
  status = stream_with({OpenRequest(no_target)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("open.target"));

  v1::Frame short_frame = testing::MakeFrame(source.motion, 0);
  short_frame.mutable_rotations()->RemoveLast();
  status = stream_with({OpenRequest(good), FrameRequest(short_frame)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("rotations: 21 rotations"));

  v1::Frame nan_frame = testing::MakeFrame(source.motion, 0);
  nan_frame.mutable_root_translation()->set_y(std::nanf(""));
  status = stream_with({OpenRequest(good), FrameRequest(nan_frame)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(), HasSubstr("root_translation: has a non-finite component"));

  v1::Frame inf_frame = testing::MakeFrame(source.motion, 0);
  inf_frame.mutable_rotations(2)->set_x(INFINITY);
  status = stream_with({OpenRequest(good), FrameRequest(inf_frame)});
  EXPECT_EQ(status.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_THAT(status.error_message(),
              AllOf(HasSubstr("rotations[2] (joint '"), HasSubstr("has a non-finite component")));

  v1::Frame long_quat = testing::MakeFrame(source.motion, 3);
  long_quat.mutable_rotations(5)->set_w(1.7f);
  long_quat.mutable_rotations(5)->set_x(0.0f);
  long_quat.mutable_rotations(5)->set_y(0.0f);
  long_quat.mutable_rotations(5)->set_z(0.0f);
  status = stream_with({OpenRequest(good), FrameRequest(long_quat)});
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
  testing::ClientStream stream(stub_.get(), testing::MakeOpen("tiny", source, target));
  ASSERT_TRUE(stream.is_open());
  std::vector<std::string> runs[2];
  for (int run = 0; run < 2; ++run) {
    std::vector<v1::RetargetedFrame> answers;
    ASSERT_TRUE(stream.SendAndReceive(source.motion, 0, 6, &answers));
    for (v1::RetargetedFrame& answer : answers) {
      answer.clear_server_latency_us();
      runs[run].push_back(answer.SerializeAsString());
    }
    v1::StreamRequest reset;
    reset.mutable_reset();
    ASSERT_TRUE(stream.Send(reset));
  }
  EXPECT_TRUE(stream.Finish().ok());
  EXPECT_EQ(runs[0], runs[1]);
}

// Clip answers a client does not take (a raw HTTP/2 client granting no
// window) hold one of 2 x --max-clips answer places each, not a --max-clips
// place: other clients' clips go on; when all are held a clip is refused
// naming them, and after --write-timeout-s the unread ones are cancelled and
// their places come back.
TEST_F(ServerTest, ServerBoundsClipAnswersNotTakenAndCancelsThem) {
  ServerOptions options;
  options.max_clips = 1;
  options.write_timeout = std::chrono::milliseconds(2000);
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 10);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  v1::RetargetClipRequest request;
  *request.mutable_session() = testing::MakeOpen("tiny", source, target);
  for (int f = 0; f < 10; ++f) *request.add_frames() = testing::MakeFrame(source.motion, f);
  auto clip = [&] {
    grpc::ClientContext context;
    context.set_deadline(std::chrono::system_clock::now() + std::chrono::seconds(10));
    v1::RetargetClipResponse response;
    return stub_->RetargetClip(&context, request, &response);
  };
  // Until `answers` wait to be taken and no clip is being computed.
  auto wait_for = [&](int answers) {
    const auto settled = [&] {
      return server_->unsent_clip_answers() == answers && server_->open_clips() == 0;
    };
    for (int i = 0; i < 500 && !settled(); ++i) {
      std::this_thread::sleep_for(std::chrono::milliseconds(10));
    }
    return settled();
  };
  ASSERT_TRUE(clip().ok());
  ASSERT_TRUE(wait_for(0));
  testing::WindowlessCall first(server_->port(), "/retarget.v1.Retargeter/RetargetClip",
                                request.SerializeAsString());
  ASSERT_TRUE(first.ok() && wait_for(1));  // answered: its --max-clips place is back
  EXPECT_TRUE(clip().ok());                 // so another client's clip goes on
  ASSERT_TRUE(wait_for(1));
  testing::WindowlessCall second(server_->port(), "/retarget.v1.Retargeter/RetargetClip",
                                 request.SerializeAsString());
  ASSERT_TRUE(second.ok() && wait_for(2));
  const grpc::Status held = clip();
  EXPECT_EQ(held.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED) << held.error_message();
  EXPECT_THAT(held.error_message(), HasSubstr("not yet taken"));
  EXPECT_TRUE(first.WaitForReset(8000)) << "the unread answer was not cancelled";
  EXPECT_TRUE(second.WaitForReset(8000)) << "the unread answer was not cancelled";
  EXPECT_TRUE(wait_for(0));
  EXPECT_TRUE(clip().ok());
}

// Resets of sessions already at their start (nothing sent since the last)
// are not activity: a stream sending only those is ended by the idle timeout.
TEST_F(ServerTest, ServerEndsAStreamThatSendsOnlyResets) {
  ServerOptions options;
  options.idle_timeout = std::chrono::milliseconds(300);
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 3);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  testing::ClientStream stream(stub_.get(), testing::MakeOpen("tiny", source, target),
                               std::chrono::seconds(20));
  ASSERT_TRUE(stream.is_open());
  ASSERT_TRUE(stream.SendAndReceive(source.motion, 0, 1));
  v1::StreamRequest reset;
  reset.mutable_reset();
  const auto start = std::chrono::steady_clock::now();
  while (std::chrono::steady_clock::now() - start < std::chrono::milliseconds(1500)) {
    if (!stream.Send(reset)) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  const grpc::Status status = stream.Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED) << status.error_message();
  EXPECT_THAT(status.error_message(), HasSubstr("idle"));
}

TEST_F(ServerTest, ServerClientCancelMidStreamAndIdleTimeout) {
  ServerOptions options;
  options.idle_timeout = std::chrono::milliseconds(300);
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 10);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  {
    testing::ClientStream stream(stub_.get(), testing::MakeOpen("tiny", source, target));
    ASSERT_TRUE(stream.is_open());
    ASSERT_TRUE(stream.SendAndReceive(source.motion, 0, 4));
    ASSERT_TRUE(stream.Send(source.motion, 4));  // stays in flight
    stream.context()->TryCancel();
    EXPECT_EQ(stream.Finish().error_code(), grpc::StatusCode::CANCELLED);
  }
  {
    testing::ClientStream stream(stub_.get(), testing::MakeOpen("tiny", source, target));
    ASSERT_TRUE(stream.is_open());
    const Clock::time_point start = Clock::now();
    v1::RetargetedFrame answer;
    EXPECT_FALSE(stream.Receive(&answer));  // the server ends the idle stream
    // 300 ms of idle timeout plus the sweeper's 100 ms period; 2 s is room for a loaded
    // machine, still well short of a stream that is never ended.
    EXPECT_LT(Clock::now() - start, std::chrono::seconds(2));
    const grpc::Status status = stream.Finish();
    EXPECT_EQ(status.error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
    EXPECT_THAT(status.error_message(), HasSubstr("idle"));
  }
  EXPECT_TRUE(WaitNoOpenStreams());
  EXPECT_TRUE(
      testing::RunStream(stub_.get(), testing::MakeOpen("tiny", source, target), source.motion, 3)
          .status.ok());
}

// A client that sends frames but never reads the answers: its answer's write
// waits on flow control (the client's channel announces a 1 KiB window and no
// BDP growth, so that happens after a few answers), the server cancels the
// stream after --write-timeout-s, counts it, and serves the next stream.
TEST_F(ServerTest, ServerCancelsAStreamWhoseClientDoesNotRead) {
  ServerOptions options;
  options.write_timeout = std::chrono::milliseconds(500);
  StartServer(options);
  const testing::WalkJob walk = testing::AverageWalkOntoTall(10);
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 1024);
  const std::shared_ptr<grpc::Channel> narrow = grpc::CreateCustomChannel(
      "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials(), args);
  const std::unique_ptr<v1::Retargeter::Stub> stub = v1::Retargeter::NewStub(narrow);
  {
    testing::ClientStream stream(stub.get(), walk.open);
    ASSERT_TRUE(stream.is_open());
    const Clock::time_point start = Clock::now();
    int sent = 0;
    // Writes go through until the server stops reading, then block until the cancel.
    while (stream.Send(walk.source.motion, sent % 10) &&
           Clock::now() - start < std::chrono::seconds(30)) {
      ++sent;
    }
    const auto took = Clock::now() - start;
    EXPECT_GT(sent, 0);
    // At least the 500 ms write timeout; under 10 s: the server's cancel ended the writes,
    // not the loop's own 30 s limit.
    EXPECT_GE(took, std::chrono::milliseconds(500));
    EXPECT_LT(took, std::chrono::seconds(10)) << sent << " frames sent";
    EXPECT_NE(stream.Finish().error_code(), grpc::StatusCode::OK);
  }
  EXPECT_TRUE(WaitNoOpenStreams());
  httplib::Client http("127.0.0.1", server_->metrics_port());
  const auto metrics = http.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_EQ(testing::MetricValue(metrics->body, "retarget_streams_stalled_total"), 1.0);
  EXPECT_TRUE(testing::RunStream(stub_.get(), walk.open, walk.source.motion, 3).status.ok());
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
  testing::ClientStream idle(stub_.get(), open);
  ASSERT_TRUE(idle.is_open());
  testing::StreamResult waited = testing::RunStream(stub_.get(), open, source.motion, 5);
  ASSERT_TRUE(waited.status.ok());
  int64_t waited_min = INT64_MAX, waited_max = 0;
  for (const v1::RetargetedFrame& frame : waited.frames) {
    waited_min = std::min(waited_min, frame.server_latency_us());
    waited_max = std::max(waited_max, frame.server_latency_us());
  }
  EXPECT_GE(waited_min, 19000);
  EXPECT_LT(waited_max, 20000 + 50000);
  EXPECT_TRUE(idle.Finish().ok());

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
  const double frames = testing::MetricValue(after->body, "retarget_batch_size_sum") -
                        testing::MetricValue(before->body, "retarget_batch_size_sum");
  const double batches = testing::MetricValue(after->body, "retarget_batch_size_count") -
                         testing::MetricValue(before->body, "retarget_batch_size_count");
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
  testing::ClientStream stream(stub_.get(), open);
  ASSERT_TRUE(stream.is_open());
  EXPECT_EQ(stream.opened().version(), 1);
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
  EXPECT_TRUE(stream.SendAndReceive(source.motion, 0, 10));
  EXPECT_TRUE(stream.Finish().ok());
  EXPECT_EQ(testing::RunStream(stub_.get(), open, source.motion, 1).status.error_code(),
            grpc::StatusCode::NOT_FOUND);
}

// Lists the models until `done(list)` holds or about 5 s pass.
bool PollList(v1::Retargeter::Stub* stub,
              const std::function<bool(const v1::ListModelsResponse&)>& done) {
  for (int i = 0; i < 250; ++i) {
    v1::ListModelsResponse list;
    grpc::ClientContext context;
    if (stub->ListModels(&context, v1::ListModelsRequest(), &list).ok() && done(list)) return true;
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  return false;
}

v1::ModelVersion::State StateOf(const v1::ListModelsResponse& list, int64_t version) {
  for (const v1::ModelInfo& model : list.models()) {
    for (const v1::ModelVersion& v : model.versions()) {
      if (v.version() == version) return v.state();
    }
  }
  return v1::ModelVersion::STATE_UNSPECIFIED;
}

// A version that failed to load is loaded again once its folder is fixed in
// place (no restart); until then it stays FAILED and never serves.
TEST_F(ServerTest, ServerRetriesAFailedVersionWhenItsFolderChanges) {
  StartServer();
  const std::string staging = testing::MakeTempDir();
  ASSERT_TRUE(testing::SaveTinyModel(staging, "tiny", 11, 2).ok());
  testing::CopyVersionInto(staging + "/tiny/2", models_dir_, "tiny", 2);
  const std::string weights = models_dir_ + "/tiny/2/weights.pt";
  ASSERT_TRUE(PollList(
      stub_.get(), [](const auto& list) { return StateOf(list, 2) == v1::ModelVersion::READY; }));
  // Break it in place: version 3 = 2's files with corrupt weights (2's are the good ones).
  testing::StageCorruptVersion(staging + "/tiny/2", staging, "tiny", 2, 3);
  const std::string good = staging + "/tiny/2/weights.pt";
  testing::CopyVersionInto(staging + "/tiny/3", models_dir_, "tiny", 3);
  ASSERT_TRUE(PollList(
      stub_.get(), [](const auto& list) { return StateOf(list, 3) == v1::ModelVersion::FAILED; }));
  // Fixed in place: the same folder, the good weights copied over the bad.
  std::this_thread::sleep_for(std::chrono::milliseconds(20));  // a new mtime
  fs::copy_file(good, models_dir_ + "/tiny/3/weights.pt", fs::copy_options::overwrite_existing);
  EXPECT_TRUE(PollList(
      stub_.get(), [](const auto& list) { return StateOf(list, 3) == v1::ModelVersion::READY; }));
  const Animation source = testing::ProceduralClip("average", "walk", 3);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  EXPECT_EQ(
      testing::RunStream(stub_.get(), testing::MakeOpen("tiny", source, target), source.motion, 1)
          .opened.version(),
      3);
  fs::remove_all(staging);
}

// The models folder vanishing (or unreadable) is not a removal: the loaded
// versions go on serving and ListModels and /metrics say what is wrong; when
// the last version is really removed, health goes NOT_SERVING and the
// metrics follow.
TEST_F(ServerTest, ServerKeepsServingWhenTheModelsFolderVanishesAndReportsIt) {
  StartServer();
  const std::string moved = models_dir_ + ".moved";
  fs::rename(models_dir_, moved);
  EXPECT_TRUE(
      PollList(stub_.get(), [](const auto& list) { return !list.models_dir_error().empty(); }));
  {
    v1::ListModelsResponse list;
    grpc::ClientContext context;
    ASSERT_TRUE(stub_->ListModels(&context, v1::ListModelsRequest(), &list).ok());
    EXPECT_EQ(StateOf(list, 1), v1::ModelVersion::READY);
  }
  EXPECT_TRUE(WaitServing(std::chrono::milliseconds(100)));
  const Animation source = testing::ProceduralClip("average", "walk", 3);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  const v1::OpenSession open = testing::MakeOpen("tiny", source, target);
  EXPECT_TRUE(testing::RunStream(stub_.get(), open, source.motion, 2).status.ok());
  httplib::Client http("127.0.0.1", server_->metrics_port());
  auto metrics = http.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_THAT(metrics->body, HasSubstr("retarget_models_dir_readable 0"));
  fs::rename(moved, models_dir_);
  EXPECT_TRUE(
      PollList(stub_.get(), [](const auto& list) { return list.models_dir_error().empty(); }));
  // Now the last version goes for real.
  fs::remove_all(models_dir_ + "/tiny/1");
  bool not_serving = false;
  for (int i = 0; i < 250 && !not_serving; ++i) {
    not_serving = !WaitServing(std::chrono::milliseconds(1));
    if (!not_serving) std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  EXPECT_TRUE(not_serving);
  metrics = http.Get("/metrics");
  ASSERT_TRUE(metrics);
  EXPECT_THAT(metrics->body, HasSubstr("retarget_versions_loaded 0"));
  EXPECT_THAT(metrics->body, HasSubstr("retarget_models_dir_readable 1"));
}

TEST_F(ServerTest, ServerServesOverTls) {
  const std::string dir = testing::MakeTempDir();
  std::string log;
  ASSERT_EQ(
      testing::RunShell("openssl req -x509 -newkey rsa:2048 -nodes -days 1 -subj /CN=localhost "
                        "-addext subjectAltName=DNS:localhost -keyout " +
                            dir + "/key.pem -out " + dir + "/cert.pem",
                        &log),
      0)
      << log;
  ServerOptions options;
  options.tls_cert_file = dir + "/cert.pem";
  options.tls_key_file = dir + "/key.pem";
  StartServer(options, /*wait_until_serving=*/false);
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

// --max-streams-per-connection: one connection holds at most that many calls;
// a further call on it waits (here past its deadline) while another
// connection still opens; when a held call ends the waiting one goes through.
TEST_F(ServerTest, ServerLimitsTheCallsOfOneConnection) {
  ServerOptions options;
  options.max_streams = 16;
  options.max_streams_per_connection = 2;
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 3);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  const v1::OpenSession open = testing::MakeOpen("tiny", source, target);
  auto held = std::make_unique<testing::ClientStream>(stub_.get(), open);
  testing::ClientStream second(stub_.get(), open);
  ASSERT_TRUE(held->is_open() && second.is_open());
  {
    testing::ClientStream third(stub_.get(), open, std::chrono::milliseconds(1500));
    EXPECT_FALSE(third.is_open());
    EXPECT_EQ(third.Finish().error_code(), grpc::StatusCode::DEADLINE_EXCEEDED);
  }
  // Another connection (a channel argument of its own keeps gRPC from sharing
  // the first one's) is not held back.
  grpc::ChannelArguments separate;
  separate.SetInt("retarget.test.connection", 2);
  auto other = v1::Retargeter::NewStub(grpc::CreateCustomChannel(
      "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials(),
      separate));
  testing::ClientStream elsewhere(other.get(), open, std::chrono::seconds(10));
  EXPECT_TRUE(elsewhere.is_open());
  EXPECT_TRUE(held->Finish().ok());
  held.reset();
  testing::ClientStream after(stub_.get(), open, std::chrono::seconds(10));
  EXPECT_TRUE(after.is_open());
}

// A client pinging far more often than --min-client-ping-s is sent GOAWAY
// (too many pings) and its connection closed: its open stream ends UNAVAILABLE.
TEST_F(ServerTest, ServerDropsAConnectionThatFloodsPings) {
  ServerOptions options;
  options.min_client_ping_interval = std::chrono::seconds(10);
  StartServer(options);
  const Animation source = testing::ProceduralClip("average", "walk", 3);
  const Skeleton target = testing::ProceduralClip("tall", "walk", 1).skeleton;
  grpc::ChannelArguments pinging;
  pinging.SetInt(GRPC_ARG_KEEPALIVE_TIME_MS, 100);
  pinging.SetInt(GRPC_ARG_KEEPALIVE_PERMIT_WITHOUT_CALLS, 1);
  pinging.SetInt(GRPC_ARG_HTTP2_MAX_PINGS_WITHOUT_DATA, 0);
  auto stub = v1::Retargeter::NewStub(grpc::CreateCustomChannel(
      "127.0.0.1:" + std::to_string(server_->port()), grpc::InsecureChannelCredentials(),
      pinging));
  testing::ClientStream stream(stub.get(), testing::MakeOpen("tiny", source, target),
                               std::chrono::seconds(20));
  ASSERT_TRUE(stream.is_open());
  v1::RetargetedFrame answer;
  const auto start = std::chrono::steady_clock::now();
  while (stream.Receive(&answer)) {
  }
  const grpc::Status status = stream.Finish();
  EXPECT_EQ(status.error_code(), grpc::StatusCode::UNAVAILABLE) << status.error_message();
  EXPECT_LT(std::chrono::steady_clock::now() - start, std::chrono::seconds(10));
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
  const long before = testing::ResidentKb();
  EXPECT_EQ(run(200), 0);
  const long after = testing::ResidentKb();
  EXPECT_TRUE(WaitNoOpenStreams());
  std::cout << "[ 200 streams: RSS " << before << " kB -> " << after << " kB ]\n";
#ifndef __SANITIZE_ADDRESS__
  // Under ASan freed memory sits in its quarantine; LeakSanitizer checks at exit.
  EXPECT_LT(after - before, 20 * 1024);
#endif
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

// Server reflection as grpcurl uses it, against the real process (so the
// descriptors are the server's, not this test binary's): list the services,
// then fetch the file that defines retarget.v1.Retargeter.
TEST_F(ServerTest, ServerReflectionListsServicesAndDescribesRetargeter) {
  namespace reflection = retarget::testing::reflection;
  testing::ServerProcess process(models_dir_, {});
  channel_ = grpc::CreateChannel(process.address(), grpc::InsecureChannelCredentials());
  ASSERT_TRUE(WaitServing(std::chrono::seconds(20))) << process.Log();
  // What a generated stub's ServerReflectionInfo() does.
  const grpc::internal::RpcMethod method(
      "/grpc.reflection.v1alpha.ServerReflection/ServerReflectionInfo",
      grpc::internal::RpcMethod::BIDI_STREAMING);
  grpc::ClientContext context;
  std::unique_ptr<grpc::ClientReaderWriter<reflection::ServerReflectionRequest,
                                           reflection::ServerReflectionResponse>>
      stream(grpc::internal::ClientReaderWriterFactory<
             reflection::ServerReflectionRequest,
             reflection::ServerReflectionResponse>::Create(channel_.get(), method, &context));

  reflection::ServerReflectionRequest request;
  request.set_list_services("*");
  reflection::ServerReflectionResponse response;
  ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  ASSERT_TRUE(response.has_list_services_response()) << response.DebugString();
  std::vector<std::string> services;
  for (const reflection::ServiceResponse& service : response.list_services_response().service()) {
    services.push_back(service.name());
  }
  EXPECT_THAT(services, ::testing::IsSupersetOf({"retarget.v1.Retargeter", "grpc.health.v1.Health",
                                                 "grpc.reflection.v1alpha.ServerReflection"}));

  request.set_file_containing_symbol("retarget.v1.Retargeter");
  ASSERT_TRUE(stream->Write(request) && stream->Read(&response));
  ASSERT_TRUE(response.has_file_descriptor_response()) << response.DebugString();
  std::vector<std::string> methods;
  bool has_stream_request = false;
  for (const std::string& bytes : response.file_descriptor_response().file_descriptor_proto()) {
    google::protobuf::FileDescriptorProto file;
    ASSERT_TRUE(file.ParseFromString(bytes));
    if (file.package() != "retarget.v1") continue;
    for (const auto& message : file.message_type()) {
      has_stream_request |= message.name() == "StreamRequest";
    }
    for (const auto& service : file.service()) {
      if (service.name() != "Retargeter") continue;
      for (const auto& method : service.method()) {
        methods.push_back(method.name());
        if (method.name() == "Stream") {
          EXPECT_TRUE(method.client_streaming() && method.server_streaming());
          EXPECT_EQ(method.input_type(), ".retarget.v1.StreamRequest");
        }
      }
    }
  }
  EXPECT_THAT(methods, ::testing::UnorderedElementsAre("Stream", "StreamStage", "RetargetClip",
                                                       "ListModels"));
  EXPECT_TRUE(has_stream_request);
  stream->WritesDone();
  EXPECT_TRUE(stream->Finish().ok());
}

}  // namespace
}  // namespace retarget
