// Dataset loading on the real Mixamo data (skips when it is not unpacked).
#include "model/core/dataset.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>

#include <gtest/gtest.h>

#include "model/core/normalization.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

constexpr char kMismatched[] = "Catwalk Walk Forward Arc 90L";

std::string MixamoRoot() { return testing::UnpackedDataDir() + "/mixamo"; }

DatasetSpec TwoCharacters() {
  DatasetSpec spec;
  spec.root = MixamoRoot();
  spec.characters = {"Aj", "Kaya"};
  return spec;
}

double Seconds(std::chrono::steady_clock::time_point since) {
  return std::chrono::duration<double>(std::chrono::steady_clock::now() - since).count();
}

// Loaded once for the tests that share it.
const Dataset& AjKaya() {
  static const Dataset* dataset = [] {
    const auto start = std::chrono::steady_clock::now();
    auto loaded = LoadDataset(TwoCharacters());
    EXPECT_TRUE(loaded.ok()) << loaded.status();
    std::cout << "[ timing   ] Aj + Kaya (214 clips, 60 fps): " << Seconds(start) << " s\n";
    return new Dataset(loaded.ok() ? std::move(*loaded) : Dataset());
  }();
  return *dataset;
}

TEST(DatasetTest, TwoCharactersClipsPairsAndWindows) {
  REQUIRE_UNPACKED_DATA();
  const Dataset& d = AjKaya();
  ASSERT_EQ(d.clips.size(), 214u);
  // Every motion pairs except the one whose length differs between characters.
  EXPECT_EQ(d.pairs.size(), 106u);
  ASSERT_EQ(d.warnings.size(), 1u);
  EXPECT_NE(d.warnings[0].find(kMismatched), std::string::npos) << d.warnings[0];
  for (const ClipPair& p : d.pairs) {
    EXPECT_EQ(d.clips[p.a].character, "Aj");
    EXPECT_EQ(d.clips[p.b].character, "Kaya");
    EXPECT_EQ(d.clips[p.a].motion, d.clips[p.b].motion);
    EXPECT_EQ(d.clips[p.a].frame_count, d.clips[p.b].frame_count);
    EXPECT_NE(d.clips[p.a].motion, kMismatched);
  }
  size_t expected_train = 0, expected_test = 0;
  int total_frames = 0;
  for (const Clip& c : d.clips) {
    ASSERT_EQ(c.canonical_world.size(), static_cast<size_t>(c.frame_count) * kCanonicalJointCount);
    ASSERT_EQ(c.features.x.size(), static_cast<size_t>(c.frame_count) * kFrameFeatureSize);
    ASSERT_EQ(c.features.s.size(), static_cast<size_t>(kPoseFeatureSize));
    for (float v : c.features.x) ASSERT_TRUE(std::isfinite(v)) << c.path;
    expected_train += TrainingWindowRanges(c.frame_count, 60, 30).size();
    expected_test += TestWindowRanges(c.frame_count, 120).size();
    total_frames += c.frame_count;
  }
  const auto train = TrainingWindows(d);
  const auto test = TestWindows(d);
  EXPECT_EQ(train.size(), expected_train);
  EXPECT_EQ(test.size(), expected_test);
  std::cout << "[ counts   ] Aj + Kaya: " << d.clips.size() << " clips, " << total_frames
            << " frames, " << d.pairs.size() << " pairs, " << train.size()
            << " training windows (60/30), " << test.size() << " test windows (120)\n";
  for (const ClipWindow& w : train) {
    EXPECT_LE(w.range.start + w.range.length, d.clips[w.clip].frame_count);
  }
}

TEST(DatasetTest, RealFeaturesLookSane) {
  REQUIRE_UNPACKED_DATA();
  const Dataset& d = AjKaya();
  ASSERT_FALSE(d.clips.empty());
  const int aj = d.Find("Aj", "Box Turn");
  const int kaya = d.Find("Kaya", "Box Turn");
  ASSERT_GE(aj, 0);
  ASSERT_GE(kaya, 0);
  for (int i : {aj, kaya}) {
    const ClipFeatures& f = d.clips[i].features;
    // Root entry of s: the rest hip height (cm); the root's x, z in p are 0.
    EXPECT_GT(f.s[1], 50.0f) << d.clips[i].path;
    EXPECT_EQ(f.x[0], 0.0f);
    EXPECT_EQ(f.x[2], 0.0f);
    // The head is above the hips in p.
    EXPECT_GT(f.x[3 * kHead + 1], f.x[1]);
    // Left is +X in the facing frame: left shoulder-arm on +X side on average.
    double left_minus_right = 0.0;
    for (int t = 0; t < f.frame_count; ++t) {
      left_minus_right +=
          f.x[t * kFrameFeatureSize + 3 * kLeftArm] - f.x[t * kFrameFeatureSize + 3 * kRightArm];
    }
    EXPECT_GT(left_minus_right / f.frame_count, 10.0);
  }
  // Two characters: different skeletons.
  EXPECT_NE(d.clips[aj].features.s, d.clips[kaya].features.s);
  // Normalisation statistics over the training clips are finite and usable.
  NormalizationAccumulator accumulator;
  for (const Clip& c : d.clips) accumulator.AddClip(c.features);
  auto n = accumulator.Finish();
  ASSERT_TRUE(n.ok()) << n.status();
  // Root x of p is always 0 (s root x is 0 too): the accumulator sees only zeros, so its
  // std is exactly 0 and Finish gives a constant component exactly 1 (no rounding).
  EXPECT_EQ(n->pose_std[0], 1.0);
  EXPECT_GT(n->velocity_std[2], 0.01);
}

TEST(DatasetTest, ValidationSplit) {
  REQUIRE_UNPACKED_DATA();
  auto validation = ReadValidationMotions(MixamoRoot());
  ASSERT_TRUE(validation.ok()) << validation.status();
  ASSERT_EQ(validation->size(), 21u);
  EXPECT_EQ((*validation)[0], "Box Turn");  // ".bvh" stripped
  DatasetSpec train = TwoCharacters();
  train.characters = {"Aj"};
  train.exclude_motions = *validation;
  auto train_set = LoadDataset(train);
  ASSERT_TRUE(train_set.ok()) << train_set.status();
  EXPECT_EQ(train_set->clips.size(), 86u);
  for (const Clip& c : train_set->clips) {
    EXPECT_EQ(std::count(validation->begin(), validation->end(), c.motion), 0) << c.motion;
  }
  DatasetSpec valid = train;
  valid.exclude_motions.clear();
  valid.motions = *validation;
  auto valid_set = LoadDataset(valid);
  ASSERT_TRUE(valid_set.ok()) << valid_set.status();
  EXPECT_EQ(valid_set->clips.size(), 21u);
}

TEST(DatasetTest, ThirtyFpsHalvesFrameCounts) {
  REQUIRE_UNPACKED_DATA();
  DatasetSpec spec = TwoCharacters();
  spec.motions = {"Box Turn", kMismatched};
  auto native = LoadDataset(spec);
  spec.fps = 30;
  auto half = LoadDataset(spec);
  ASSERT_TRUE(native.ok()) << native.status();
  ASSERT_TRUE(half.ok()) << half.status();
  ASSERT_EQ(native->clips.size(), 4u);
  ASSERT_EQ(half->clips.size(), 4u);
  for (size_t i = 0; i < 4; ++i) {
    const Clip& a = native->clips[i];
    const Clip& b = half->clips[i];
    EXPECT_EQ(b.fps, 30.0);
    EXPECT_EQ(b.frame_count, (a.frame_count - 1) / 2 + 1) << a.path;
    // Every second frame, exactly.
    for (int f = 0; f < b.frame_count; f += 17) {
      EXPECT_EQ(b.canonical_world[f * kCanonicalJointCount + kLeftHand].translation,
                a.canonical_world[2 * f * kCanonicalJointCount + kLeftHand].translation);
    }
  }
  EXPECT_EQ(half->pairs.size(), 1u);  // the mismatched motion still does not pair
  EXPECT_EQ(half->warnings.size(), 1u);
}

TEST(DatasetTest, ErrorsNameThePath) {
  REQUIRE_UNPACKED_DATA();
  DatasetSpec spec = TwoCharacters();
  spec.root = "/nonexistent/mixamo";
  auto status = LoadDataset(spec).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(status.message().find("/nonexistent/mixamo"), std::string::npos) << status;

  spec = TwoCharacters();
  spec.characters = {"Aj", "Nobody"};
  status = LoadDataset(spec).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(status.message().find("Nobody"), std::string::npos) << status;

  spec = TwoCharacters();
  spec.motions = {"No Such Motion"};
  status = LoadDataset(spec).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(status.message().find("No Such Motion.bvh"), std::string::npos) << status;

  spec = TwoCharacters();
  spec.characters = {};
  EXPECT_EQ(LoadDataset(spec).status().code(), absl::StatusCode::kInvalidArgument);

  // An empty character folder, and an unreadable file.
  const std::string root = testing::MakeTempDir();
  std::filesystem::create_directories(root + "/Empty");
  spec = TwoCharacters();
  spec.root = root;
  spec.characters = {"Empty"};
  status = LoadDataset(spec).status();
  EXPECT_EQ(status.code(), absl::StatusCode::kNotFound);
  EXPECT_NE(status.message().find("no clips"), std::string::npos) << status;

  std::filesystem::create_directories(root + "/Broken");
  std::ofstream(root + "/Broken/Walk.bvh") << "HIERARCHY\nROOT Hips\n{\n";
  spec.characters = {"Broken"};
  status = LoadDataset(spec).status();
  EXPECT_FALSE(status.ok());
  EXPECT_NE(status.message().find(root + "/Broken/Walk.bvh"), std::string::npos) << status;
}

TEST(DatasetTest, AllSixCharactersLoad) {
  REQUIRE_UNPACKED_DATA();
  DatasetSpec spec;
  spec.root = MixamoRoot();
  spec.characters = {"Aj", "BigVegas", "Goblin_m", "Kaya", "Mremireh_m", "Vampire_m"};
  const auto start = std::chrono::steady_clock::now();
  auto d = LoadDataset(spec);
  const double seconds = Seconds(start);
  ASSERT_TRUE(d.ok()) << d.status();
  EXPECT_EQ(d->clips.size(), 6u * 107u);
  // 15 character pairs per motion; the mismatched motion has Aj 143, Kaya 313 and
  // 217 frames on the other four: only the 6 pairs among those four remain.
  EXPECT_EQ(d->pairs.size(), 106u * 15u + 6u);
  EXPECT_EQ(d->warnings.size(), 9u);
  size_t frames = 0;
  for (const Clip& c : d->clips) frames += c.frame_count;
  std::cout << "[ timing   ] all 6 characters (" << d->clips.size() << " clips, " << frames
            << " frames, canonical transforms "
            << frames * kCanonicalJointCount * sizeof(Transform) / 1e6 << " MB): " << seconds
            << " s\n";
}

}  // namespace
}  // namespace retarget
