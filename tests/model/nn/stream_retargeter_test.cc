#include "model/nn/stream_retargeter.h"

#include <sys/wait.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <memory>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <torch/torch.h>
#include <nlohmann/json.hpp>

#include "model/core/body_ratios.h"
#include "model/core/copy_retarget.h"
#include "model/core/features.h"
#include "model/core/joint_map.h"
#include "model/core/forward_kinematics.h"
#include "model/core/motion_io.h"
#include "model/core/procedural.h"
#include "tests/model/nn/stream_test_util.h"
#include "tests/run_binary.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// The model a Save*Model helper wrote, loaded on the CPU (the save's error
// when it failed).
absl::StatusOr<std::shared_ptr<const RetargetModel>> LoadSaved(
    const absl::StatusOr<std::string>& saved) {
  if (!saved.ok()) return saved.status();
  return RetargetModel::Load(*saved, torch::kCPU);
}

class StreamTest : public ::testing::Test {
 protected:
  void SetUp() override {
    torch::set_num_threads(1);
    models_dir_ = testing::MakeTempDir();
    absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
        LoadSaved(testing::SaveTinyModel(models_dir_, "tiny"));
    ASSERT_TRUE(model.ok()) << model.status();
    model_ = *model;
  }
  void TearDown() override { fs::remove_all(models_dir_); }

  std::unique_ptr<RetargetStream> MakeStream(const Animation& source, const Skeleton& target,
                                             bool plant_feet = false) {
    RetargetStreamOptions options;
    options.fps = source.motion.fps;
    options.plant_feet = plant_feet;
    absl::StatusOr<std::unique_ptr<RetargetStream>> stream =
        RetargetStream::Create(model_, source.skeleton, testing::MapOrDie(source.skeleton), target,
                               testing::MapOrDie(target), options);
    EXPECT_TRUE(stream.ok()) << stream.status();
    return stream.ok() ? *std::move(stream) : nullptr;
  }

  // Steps a fresh stream over frames [0, frames) alone; returns the outputs.
  std::vector<Motion> RunAlone(const Animation& source, const Skeleton& target, int frames) {
    std::unique_ptr<RetargetStream> stream = MakeStream(source, target);
    std::vector<Motion> out;
    for (int f = 0; f < frames; ++f) {
      absl::StatusOr<const Motion*> frame = stream->Push(source.motion, f);
      EXPECT_TRUE(frame.ok()) << frame.status();
      if (!frame.ok()) break;
      out.push_back(**frame);
    }
    return out;
  }

  std::string models_dir_;
  std::shared_ptr<const RetargetModel> model_;
};

// Largest difference of rotations (quaternion components) and translations
// (relative to max(1, |value|)) between two motions of the same shape.
double MaxDifference(const Motion& a, const Motion& b) {
  EXPECT_EQ(a.rotations.size(), b.rotations.size());
  double worst = 0.0;
  for (size_t i = 0; i < std::min(a.rotations.size(), b.rotations.size()); ++i) {
    for (int k = 0; k < 4; ++k) {
      worst = std::max(worst, std::abs(a.rotations[i][k] - b.rotations[i][k]));
    }
    for (int k = 0; k < 3; ++k) {
      const double scale = std::max(1.0, std::abs(a.translations[i][k]));
      worst = std::max(worst, std::abs(a.translations[i][k] - b.translations[i][k]) / scale);
    }
  }
  return worst;
}

// The committed default model (a trained one, unlike the random fixtures) with
// bf16 GRUs follows its float32 self within bf16 rounding over a 90-frame walk.
// Every procedural body lies outside the six Mixamo bodies it was trained on
// (flat feet: ankle ratio 0.08, the six 0.12-0.28), where its trust region
// leaves the pose to copy, so the test serves a copy of it without one.
TEST_F(StreamTest, Bf16DefaultModelStaysWithinRoundingOfFloat32) {
  const std::string models = std::string(RETARGET_SOURCE_DIR) + "/models/default";
  std::string newest;
  for (const auto& entry : fs::directory_iterator(models)) {
    if (entry.is_directory() && (newest.empty() || std::stol(entry.path().filename().string()) >
                                                       std::stol(fs::path(newest).filename()))) {
      newest = entry.path().string();
    }
  }
  ASSERT_FALSE(newest.empty());
  const std::string copy = testing::MakeTempDir() + "/default/1";
  fs::create_directories(copy);
  fs::copy(newest, copy, fs::copy_options::recursive);
  {
    std::ifstream in(copy + "/manifest.json");
    nlohmann::json manifest = nlohmann::json::parse(in);
    manifest["network_config"].erase("trust_region");
    manifest["version"] = 1;
    std::ofstream(copy + "/manifest.json") << manifest.dump(2);
  }
  absl::StatusOr<std::shared_ptr<const RetargetModel>> fp32 =
      RetargetModel::Load(copy, torch::kCPU);
  absl::StatusOr<std::shared_ptr<const RetargetModel>> bf16 =
      RetargetModel::Load(copy, torch::kCPU, Precision::kBFloat16, /*bf16_from_batch=*/1);
  fs::remove_all(fs::path(copy).parent_path().parent_path());
  ASSERT_TRUE(fp32.ok()) << fp32.status();
  ASSERT_TRUE(bf16.ok()) << bf16.status();
  const Animation source = testing::ProceduralClip("average", "walk", 90);
  // Not "tall": the average body scaled, whose proportions are the source's.
  const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
  model_ = *fp32;
  const std::vector<Motion> a = RunAlone(source, target, 90);
  model_ = *bf16;
  const std::vector<Motion> b = RunAlone(source, target, 90);
  ASSERT_EQ(a.size(), 90u);
  ASSERT_EQ(b.size(), 90u);
  double worst = 0.0;
  for (size_t f = 0; f < a.size(); ++f) worst = std::max(worst, MaxDifference(a[f], b[f]));
  // bf16 keeps 8 bits of each GEMM input (u = 2^-9 = 2e-3) and adds in float32;
  // a trained network carries that to its outputs without growth (unit
  // quaternion components, relative root positions: 5.8e-4 on version 4,
  // 2.2e-3 on version 3, measured over these 90 frames), so 0.02, ten u, holds
  // whatever the order; a wrong gate or state is O(0.1-1).
  EXPECT_GT(worst, 0.0);  // it did run in bf16
  EXPECT_LT(worst, 0.02);
  std::printf("bf16 vs fp32, default model, 90 frames: max difference %.5f\n", worst);
}

TEST_F(StreamTest, ClipEqualsSteppingAStreamByHandBitForBit) {
  const Animation source = testing::ProceduralClip("average", "walk", 30);
  const Animation target = testing::ProceduralClip("tall", "walk", 1);
  absl::StatusOr<Motion> clip =
      RetargetClipWithModel(model_, source, testing::MapOrDie(source.skeleton), target.skeleton,
                            testing::MapOrDie(target.skeleton));
  ASSERT_TRUE(clip.ok()) << clip.status();

  std::unique_ptr<RetargetStream> stream = MakeStream(source, target.skeleton);
  ASSERT_NE(stream, nullptr);
  const int joints = target.skeleton.size();
  for (int f = 0; f < source.motion.frame_count(); ++f) {
    // A live stream sees one frame at a time.
    Motion one = RestMotion(source.skeleton, 1, source.motion.fps);
    for (int j = 0; j < source.skeleton.size(); ++j) {
      one.rotation(0, j) = source.motion.rotation(f, j);
      one.translation(0, j) = source.motion.translation(f, j);
    }
    ASSERT_TRUE(stream->Prepare(one, 0).ok());
    RetargetStream* batch[] = {stream.get()};
    ASSERT_TRUE(StepStreams(*model_, batch).ok());
    for (int j = 0; j < joints; ++j) {
      ASSERT_EQ(stream->output().rotation(0, j), clip->rotation(f, j)) << "frame " << f;
      ASSERT_EQ(stream->output().translation(0, j), clip->translation(f, j)) << "frame " << f;
    }
  }
  EXPECT_EQ(stream->frames_done(), source.motion.frame_count());
}

// Foot planting inside a live stream (frame by frame, as it steps) equals
// planting the whole clip afterwards (what `retarget apply --contacts on`
// does), bit for bit; planting changes the output (the walk's feet slide
// under the random model), and a Reset plants afresh.
TEST_F(StreamTest, PlantedStreamEqualsThePlantedClipBitForBit) {
  const Animation source = testing::ProceduralClip("average", "walk", 90);
  const Animation target = testing::ProceduralClip("short_legs", "walk", 1);
  const JointMap source_map = testing::MapOrDie(source.skeleton);
  const JointMap target_map = testing::MapOrDie(target.skeleton);
  absl::StatusOr<Motion> clip =
      RetargetClipWithModel(model_, source, source_map, target.skeleton, target_map);
  ASSERT_TRUE(clip.ok()) << clip.status();
  Motion planted = *clip;
  ASSERT_TRUE(PlantFeet(source, source_map, target.skeleton, target_map, FootPlantingOptions(),
                        &planted)
                  .ok());
  EXPECT_NE(planted.rotations, clip->rotations);

  std::unique_ptr<RetargetStream> stream = MakeStream(source, target.skeleton, true);
  ASSERT_NE(stream, nullptr);
  const int joints = target.skeleton.size();
  for (int pass = 0; pass < 2; ++pass) {
    for (int f = 0; f < source.motion.frame_count(); ++f) {
      absl::StatusOr<const Motion*> frame = stream->Push(source.motion, f);
      ASSERT_TRUE(frame.ok()) << frame.status();
      for (int j = 0; j < joints; ++j) {
        ASSERT_EQ((*frame)->rotation(0, j), planted.rotation(f, j)) << "pass " << pass << " frame " << f;
        ASSERT_EQ((*frame)->translation(0, j), planted.translation(f, j)) << "frame " << f;
      }
    }
    stream->Reset();
  }
}

TEST_F(StreamTest, StreamsStartedAtDifferentFramesSteppedTogetherEqualEachAlone) {
  const Animation sources[3] = {testing::ProceduralClip("average", "walk", 24),
                                testing::ProceduralClip("child", "turn", 24),
                                testing::ProceduralClip("tall", "jump", 24)};
  const Skeleton targets[3] = {testing::ProceduralClip("tall", "walk", 1).skeleton,
                               testing::ProceduralClip("short_legs", "walk", 1).skeleton,
                               testing::ProceduralClip("average", "walk", 1).skeleton};
  const int starts[3] = {0, 5, 11};
  const int frames = 24;
  // A calm network: what is compared is rounding, which a chaotic one grows.
  absl::StatusOr<std::shared_ptr<const RetargetModel>> calm =
      LoadSaved(testing::SaveTinyModel(models_dir_, "calm", 7, 1, testing::kCalmWeightNoise));
  ASSERT_TRUE(calm.ok()) << calm.status();
  model_ = *calm;
  std::vector<std::unique_ptr<RetargetStream>> streams;
  std::vector<Motion> batched[3];
  for (int i = 0; i < 3; ++i) streams.push_back(MakeStream(sources[i], targets[i]));
  for (int tick = 0; tick < starts[2] + frames; ++tick) {
    std::vector<RetargetStream*> active;
    for (int i = 0; i < 3; ++i) {
      const int f = tick - starts[i];
      if (f < 0 || f >= frames) continue;
      ASSERT_TRUE(streams[i]->Prepare(sources[i].motion, f).ok());
      active.push_back(streams[i].get());
    }
    ASSERT_TRUE(StepStreams(*model_, active).ok());
    for (int i = 0; i < 3; ++i) {
      const int f = tick - starts[i];
      if (f >= 0 && f < frames) batched[i].push_back(streams[i]->output());
    }
  }
  // Bound: per step a batched and a single-row GEMM of length K (<= ~200 here:
  // features and hidden state) may round each output differently by up to
  // K u (u = 2^-24; ~sqrt(K) u typically); a contractive recurrence keeps the
  // difference within a small factor of that instead of adding it up over the
  // frames (state differences decay each step); the
  // outputs are unit quaternions and translations relative to max(1, |x|):
  // K u = 1.2e-5, so 5e-5 with margin (it was 1e-5, under that worst case, on
  // a chaotic network; measured 0 on a Zen 3 whose OpenBLAS takes one kernel
  // for both). A wrong state or row is O(0.01-1).
  constexpr double kBatchBound = 5e-5;
  double worst = 0.0;
  for (int i = 0; i < 3; ++i) {
    const std::vector<Motion> alone = RunAlone(sources[i], targets[i], frames);
    ASSERT_EQ(alone.size(), batched[i].size());
    for (int f = 0; f < frames; ++f) {
      const double difference = MaxDifference(alone[f], batched[i][f]);
      worst = std::max(worst, difference);
      EXPECT_LT(difference, kBatchBound) << "stream " << i << " frame " << f;
    }
  }
  std::cout << "[ batched vs alone: worst " << worst << " ]\n";
}

TEST_F(StreamTest, ResetRestartsIdentically) {
  const Animation source = testing::ProceduralClip("average", "turn", 20);
  const Skeleton target = testing::ProceduralClip("child", "walk", 1).skeleton;
  std::unique_ptr<RetargetStream> stream = MakeStream(source, target);
  std::vector<Motion> first, second;
  for (int f = 0; f < 20; ++f) {
    auto frame = stream->Push(source.motion, f);
    ASSERT_TRUE(frame.ok()) << frame.status();
    first.push_back(**frame);
  }
  stream->Reset();
  EXPECT_EQ(stream->frames_done(), 0);
  for (int f = 0; f < 20; ++f) {
    auto frame = stream->Push(source.motion, f);
    ASSERT_TRUE(frame.ok()) << frame.status();
    second.push_back(**frame);
  }
  for (int f = 0; f < 20; ++f) {
    EXPECT_EQ(first[f].rotations, second[f].rotations) << f;
    EXPECT_EQ(first[f].translations, second[f].translations) << f;
  }
}

TEST_F(StreamTest, OutputHasTheTargetsFullHierarchyFramesAndFps) {
  const Animation source = testing::ProceduralClip("average", "walk", 17, 24.0);
  Skeleton target = testing::ProceduralClip("long_arms", "walk", 1).skeleton;
  // A non-canonical joint the source lacks keeps its rest rotation.
  Joint extra;
  extra.name = "Prop";
  extra.parent = kRightHand;
  extra.rest.translation = glm::dvec3(0.0, -5.0, 0.0);
  extra.rest.rotation = glm::normalize(glm::dquat(0.9, 0.1, 0.3, 0.0));
  target.joints.push_back(extra);
  ASSERT_TRUE(target.Validate().ok());
  const int prop = target.size() - 1;

  absl::StatusOr<Motion> clip = RetargetClipWithModel(
      model_, source, testing::MapOrDie(source.skeleton), target, testing::MapOrDie(target));
  ASSERT_TRUE(clip.ok()) << clip.status();
  EXPECT_EQ(clip->joint_count, target.size());
  EXPECT_EQ(clip->frame_count(), 17);
  EXPECT_EQ(clip->fps, 24.0);
  EXPECT_TRUE(clip->Validate(target).ok());
  bool moved = false;
  for (int f = 0; f < clip->frame_count(); ++f) {
    for (int j = 0; j < target.size(); ++j) {
      const glm::dquat& q = clip->rotation(f, j);
      ASSERT_TRUE(std::isfinite(q.w) && std::isfinite(q.x) && std::isfinite(q.y) &&
                  std::isfinite(q.z));
      EXPECT_NEAR(glm::length(q), 1.0, 1e-9);
      if (j != kHips && std::abs(glm::dot(q, target.joints[j].rest.rotation)) < 0.999) {
        moved = true;
      }
    }
    EXPECT_EQ(clip->rotation(f, prop), target.joints[prop].rest.rotation);
    EXPECT_EQ(clip->translation(f, prop), target.joints[prop].rest.translation);
  }
  EXPECT_TRUE(moved) << "the random network should move some joints";
}

TEST_F(StreamTest, StepStreamsRejectsStreamsWithoutInputOrTwice) {
  const Animation source = testing::ProceduralClip("average", "walk", 3);
  std::unique_ptr<RetargetStream> a = MakeStream(source, source.skeleton);
  std::unique_ptr<RetargetStream> b = MakeStream(source, source.skeleton);
  ASSERT_TRUE(a->Prepare(source.motion, 0).ok());
  RetargetStream* both[] = {a.get(), b.get()};
  absl::Status status = StepStreams(*model_, both);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("stream 1 has no prepared input"));
  RetargetStream* twice[] = {a.get(), a.get()};
  status = StepStreams(*model_, twice);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("stream 0 appears more than once"));
  EXPECT_EQ(a->Prepare(source.motion, 1).code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_EQ(b->Prepare(source.motion, 3).code(), absl::StatusCode::kInvalidArgument);
  RetargetStream* one[] = {a.get()};
  EXPECT_TRUE(StepStreams(*model_, one).ok());
  EXPECT_EQ(a->frames_done(), 1);
  EXPECT_TRUE(StepStreams(*model_, {}).ok());
}

testing::RunResult Retarget(const std::vector<std::string>& args) {
  return testing::RunBinary("retarget", args);
}

TEST_F(StreamTest, RetargetApplyWithModelWritesAReadableBvh) {
  ASSERT_TRUE(fs::exists(testing::BinDir() + "/retarget"));
  const std::string data = testing::MakeTempDir();
  const testing::RunResult generate = Retarget({"generate", "--out", data, "--frames", "15"});
  ASSERT_EQ(generate.exit_code, 0) << generate.output;
  const std::string source = data + "/average/walk.bvh";
  const std::string target = data + "/tall/squat.bvh";
  const std::string out = data + "/out/walk_model.bvh";
  const testing::RunResult apply =
      Retarget({"apply", "--model", models_dir_ + "/tiny", "--source", source, "--target", target,
                "--out", out, "--device", "cpu"});
  ASSERT_EQ(apply.exit_code, 0) << apply.output;
  EXPECT_THAT(apply.output, HasSubstr("wrote " + out + ": 15 frames at 30 fps"));
  absl::StatusOr<Animation> written = ReadMotionFile(out);
  ASSERT_TRUE(written.ok()) << written.status();
  absl::StatusOr<Animation> reference = ReadMotionFile(target);
  ASSERT_TRUE(reference.ok()) << reference.status();
  EXPECT_EQ(written->skeleton.size(), reference->skeleton.size());
  EXPECT_EQ(written->motion.frame_count(), 15);

  const testing::RunResult missing =
      Retarget({"apply", "--model", models_dir_ + "/nope", "--source", source, "--target", target,
                "--out", out});
  EXPECT_NE(missing.exit_code, 0);
  EXPECT_THAT(missing.output, HasSubstr("nope"));
  const testing::RunResult conflict =
      Retarget({"apply", "--model", models_dir_ + "/tiny", "--method", "copy", "--source", source,
                "--target", target, "--out", out});
  EXPECT_NE(conflict.exit_code, 0);
  EXPECT_THAT(conflict.output, HasSubstr("--model needs --method model"));
  // --precision: a bad spelling is named; with the copy baseline it is refused.
  const testing::RunResult bad_precision =
      Retarget({"apply", "--model", models_dir_ + "/tiny", "--precision", "fp16", "--source",
                source, "--target", target, "--out", out});
  EXPECT_NE(bad_precision.exit_code, 0);
  EXPECT_THAT(bad_precision.output, HasSubstr("precision 'fp16'"));
  const testing::RunResult copy_precision =
      Retarget({"apply", "--method", "copy", "--precision", "bf16", "--source", source,
                "--target", target, "--out", out});
  EXPECT_NE(copy_precision.exit_code, 0);
  EXPECT_THAT(copy_precision.output, HasSubstr("--precision applies to --model only"));
  const testing::RunResult bf16 =
      Retarget({"apply", "--model", models_dir_ + "/tiny", "--precision", "bf16", "--source",
                source, "--target", target, "--out", out, "--device", "cpu"});
  EXPECT_EQ(bf16.exit_code, 0) << bf16.output;
  fs::remove_all(data);
}

}  // namespace
}  // namespace retarget

namespace retarget {
namespace {

// Largest distance (cm) between the world positions of every joint of two
// motions on the same skeleton.
double MaxPositionError(const Skeleton& skeleton, const Motion& a, const Motion& b) {
  EXPECT_EQ(a.frame_count(), b.frame_count());
  double worst = 0.0;
  std::vector<Transform> wa, wb;
  for (int f = 0; f < std::min(a.frame_count(), b.frame_count()); ++f) {
    FrameWorld(skeleton, a, f, &wa);
    FrameWorld(skeleton, b, f, &wb);
    for (int j = 0; j < skeleton.size(); ++j) {
      worst = std::max(worst, glm::length(wa[j].translation - wb[j].translation));
    }
  }
  return worst;
}

// The residual variant with zero heads is copy, through the whole stream path
// (copy prior, facing frame, root placement, writer) — and at 60 fps with a
// model trained at 30, so the velocity rescaling must cancel exactly too.
TEST(ResidualVariantTest, ZeroHeadModelRetargetsExactlyLikeCopy) {
  torch::set_num_threads(1);
  const std::string models_dir = testing::MakeTempDir();
  absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
      LoadSaved(testing::SaveZeroHeadResidualModel(models_dir, "zero"));
  ASSERT_TRUE(model.ok()) << model.status();
  EXPECT_TRUE((*model)->config().residual());
  EXPECT_EQ((*model)->fps(), 30.0);
  for (const char* kind : {"walk", "turn", "jump"}) {
    for (double fps : {30.0, 60.0}) {
      const Animation source = testing::ProceduralClip("average", kind, 90, fps);
      const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
      const JointMap source_map = testing::MapOrDie(source.skeleton);
      const JointMap target_map = testing::MapOrDie(target);
      absl::StatusOr<Motion> learned =
          RetargetClipWithModel(*model, source, source_map, target, target_map);
      ASSERT_TRUE(learned.ok()) << learned.status();
      absl::StatusOr<Motion> copy = CopyRetarget(source, source_map, target, target_map);
      ASSERT_TRUE(copy.ok()) << copy.status();
      EXPECT_LT(MaxPositionError(target, *learned, *copy), 2e-3) << kind << " at " << fps << " fps";
    }
  }
  fs::remove_all(models_dir);
}

// The trust region through the whole stream path: a body far outside the
// training span gets copy (positions within 1e-4 cm) and the stream says why;
// inside the span the model's correction is there; `retarget apply` prints the
// one line a user sees.
TEST(TrustRegionStreamTest, FarOutsideTheTrainingBodiesTheModelIsCopyAndSaysSo) {
  torch::set_num_threads(1);
  const Animation source = testing::ProceduralClip("average", "walk", 60);
  const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
  const JointMap source_map = testing::MapOrDie(source.skeleton);
  const JointMap target_map = testing::MapOrDie(target);
  auto ratios = [](const Skeleton& skeleton, const JointMap& map) {
    const std::vector<float> s = SkeletonVector(CanonicalRestTransforms(skeleton, map));
    return *BodyRatiosFromSkeletonVector(s.data());
  };
  const BodyRatios rs = ratios(source.skeleton, source_map), rt = ratios(target, target_map);
  BodySpan far;  // every ratio 1 to 2 above the target's
  for (int i = 0; i < kBodyRatioCount; ++i) {
    far.min[i] = rt[i] + 1.0;
    far.max[i] = rt[i] + 2.0;
  }
  const std::string models_dir = testing::MakeTempDir();
  absl::StatusOr<Motion> copy = CopyRetarget(source, source_map, target, target_map);
  ASSERT_TRUE(copy.ok()) << copy.status();
  for (const bool outside : {true, false}) {
    NetworkConfig config;
    config.trust_region =
        NetworkConfig::TrustRule{0.05, 0.3, outside ? far : *SpanOf({rs, rt})};
    const std::string name = outside ? "outside" : "inside";
    absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
        LoadSaved(testing::SaveResidualModel(models_dir, name, config));
    ASSERT_TRUE(model.ok()) << model.status();
    PairTrust trust;
    absl::StatusOr<Motion> learned =
        RetargetClipWithModel(*model, source, source_map, target, target_map, &trust);
    ASSERT_TRUE(learned.ok()) << learned.status();
    if (outside) {
      EXPECT_EQ(trust.trust, 0.0);
      EXPECT_THAT(trust.outside, HasSubstr("target: leg"));
      EXPECT_LT(MaxPositionError(target, *learned, *copy), 1e-4);
    } else {
      EXPECT_EQ(trust.trust, 1.0);
      EXPECT_EQ(trust.outside, "");
      EXPECT_GT(MaxPositionError(target, *learned, *copy), 1e-2);
    }
  }
  // What `retarget apply` says on stderr (and only when the trust is below 1).
  const std::string data = testing::MakeTempDir();
  ASSERT_TRUE(WriteMotionFile(source, data + "/source.bvh").ok());
  ASSERT_TRUE(WriteMotionFile(Animation{target, RestMotion(target, 1, 30.0), "target"},
                              data + "/target.bvh")
                  .ok());
  for (const bool outside : {true, false}) {
    const testing::RunResult apply = testing::RunBinary(
        "retarget", {"apply", "--model", models_dir + (outside ? "/outside" : "/inside"),
                     "--source", data + "/source.bvh", "--target", data + "/target.bvh", "--out",
                     data + "/out.bvh", "--device", "cpu"});
    ASSERT_EQ(apply.exit_code, 0) << apply.output;
    if (outside) {
      EXPECT_THAT(apply.output, HasSubstr("outside the model's training bodies (source: "));
      EXPECT_THAT(apply.output, HasSubstr("its correction is scaled by 0.00 (0 = copy)"));
    } else {
      EXPECT_THAT(apply.output, ::testing::Not(HasSubstr("training bodies")));
    }
  }
  fs::remove_all(models_dir);
  fs::remove_all(data);
}

// A skipped frame (the server's overload policy) moves the root as copy does:
// with a model that is copy (zero heads), every frame stepped after skips
// equals the same frame of the whole clip, also at 60 fps on a 30 fps model.
// Bound: the pose is the same computation on both paths; only the root's
// travel differs in rounding (the skip scales it by the hip-height ratio in
// double and rounds to float once, the network scales it in float32): ~6e-8
// of <= 5 cm per frame summed over <= 90 frames, ~3e-5 cm, so 1e-4 cm. A skip
// that lost or doubled a frame's travel would be off by ~1 cm.
TEST(SkipPendingTest, SkippedFramesMoveTheRootAsCopySoLaterFramesEqualTheClip) {
  torch::set_num_threads(1);
  const std::string models_dir = testing::MakeTempDir();
  absl::StatusOr<std::shared_ptr<const RetargetModel>> model =
      LoadSaved(testing::SaveZeroHeadResidualModel(models_dir, "zero"));
  ASSERT_TRUE(model.ok()) << model.status();
  const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
  const JointMap target_map = testing::MapOrDie(target);
  for (const char* kind : {"walk", "turn"}) {
    for (double fps : {30.0, 60.0}) {
      const Animation source = testing::ProceduralClip("average", kind, 90, fps);
      const JointMap source_map = testing::MapOrDie(source.skeleton);
      absl::StatusOr<Motion> clip =
          RetargetClipWithModel(*model, source, source_map, target, target_map);
      ASSERT_TRUE(clip.ok()) << clip.status();
      RetargetStreamOptions options;
      options.fps = fps;
      absl::StatusOr<std::unique_ptr<RetargetStream>> stream = RetargetStream::Create(
          *model, source.skeleton, source_map, target, target_map, options);
      ASSERT_TRUE(stream.ok()) << stream.status();
      // The first frame skipped too: the root must still start where copy's does.
      const auto skipped = [](int f) { return f == 0 || f % 7 == 3 || (f > 40 && f < 52); };
      double worst = 0.0;
      int stepped = 0;
      for (int f = 0; f < source.motion.frame_count(); ++f) {
        ASSERT_TRUE((*stream)->Prepare(source.motion, f).ok());
        if (skipped(f)) {
          ASSERT_TRUE((*stream)->SkipPending().ok());
          EXPECT_FALSE((*stream)->has_pending());
          continue;
        }
        RetargetStream* self = stream->get();
        ASSERT_TRUE(StepStreams(**model, absl::MakeConstSpan(&self, 1)).ok());
        ++stepped;
        Motion expected = RestMotion(target, 1, fps);
        const size_t joints = static_cast<size_t>(target.size());
        std::copy_n(clip->rotations.begin() + f * joints, joints, expected.rotations.begin());
        std::copy_n(clip->translations.begin() + f * joints, joints,
                    expected.translations.begin());
        worst = std::max(worst, MaxPositionError(target, (*stream)->output(), expected));
      }
      EXPECT_LT(worst, 1e-4) << kind << " at " << fps << " fps";
      EXPECT_EQ((*stream)->frames_done(), stepped);
      EXPECT_EQ((*stream)->frames_skipped(), source.motion.frame_count() - stepped);
    }
  }
  fs::remove_all(models_dir);
}

// Skipping needs a prepared input; after a skip the stream takes the next frame
// and a learned network's answers stay finite.
TEST_F(StreamTest, SkipPendingNeedsAPreparedInputAndTheStreamGoesOn) {
  const Animation source = testing::ProceduralClip("average", "walk", 30);
  const Skeleton target = testing::ProceduralClip("short_legs", "walk", 1).skeleton;
  std::unique_ptr<RetargetStream> stream = MakeStream(source, target);
  ASSERT_NE(stream, nullptr);
  EXPECT_EQ(stream->SkipPending().code(), absl::StatusCode::kFailedPrecondition);
  for (int f = 0; f < 30; ++f) {
    if (f % 3 == 1) {
      ASSERT_TRUE(stream->Prepare(source.motion, f).ok());
      ASSERT_TRUE(stream->SkipPending().ok());
      continue;
    }
    absl::StatusOr<const Motion*> out = stream->Push(source.motion, f);
    ASSERT_TRUE(out.ok()) << out.status();
    for (const glm::dvec3& t : (*out)->translations) {
      ASSERT_TRUE(std::isfinite(t.x) && std::isfinite(t.y) && std::isfinite(t.z)) << f;
    }
  }
  EXPECT_EQ(stream->frames_skipped(), 10);
  EXPECT_EQ(stream->frames_done(), 20);
  stream->Reset();
  EXPECT_EQ(stream->frames_skipped(), 0);
}

}  // namespace
}  // namespace retarget
