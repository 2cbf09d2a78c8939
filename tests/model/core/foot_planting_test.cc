#include "model/core/foot_planting.h"

#include <cmath>

#include <glm/geometric.hpp>
#include <gtest/gtest.h>

#include "model/core/copy_retarget.h"
#include "model/core/procedural.h"

namespace retarget {
namespace {

// Bounds: most are what the planter promises, not rounding: a planted foot
// stays within 0.1 cm of its touchdown, skate under a tenth of copy's, no
// frame's step over 1.5x copy's fastest, the floor found within 0.05 cm.
// The one rounding bound: a clip 50 cm lower plants the same motion 50 ratio
// cm lower, double arithmetic of positions <= ~300 cm through IK (eps /
// sin of its angles, ~1e-10 cm away from a straight leg): 1e-6 cm.

constexpr double kPi = 3.14159265358979323846;

struct Retargeted {
  Animation source;
  JointMap source_map;
  Skeleton target;
  JointMap target_map;
  Motion copy;     // copy's output
  Motion planted;  // the same, planted
};

Animation ProceduralOrDie(const std::string& preset, const std::string& kind, int frames,
                          double fps) {
  absl::StatusOr<Animation> a = MakeProceduralAnimation(preset, kind, frames, fps);
  EXPECT_TRUE(a.ok()) << a.status();
  return *a;
}

Retargeted CopyAndPlant(Animation source, const std::string& target_preset,
                        const FootPlantingOptions& options = FootPlantingOptions()) {
  Retargeted r;
  r.source = std::move(source);
  r.source_map = *MapToCanonical(r.source.skeleton);
  r.target = MakeHumanoid(*HumanoidPreset(target_preset));
  r.target_map = *MapToCanonical(r.target);
  absl::StatusOr<Motion> copy = CopyRetarget(r.source, r.source_map, r.target, r.target_map);
  EXPECT_TRUE(copy.ok()) << copy.status();
  r.copy = *copy;
  r.planted = r.copy;
  const absl::Status s =
      PlantFeet(r.source, r.source_map, r.target, r.target_map, options, &r.planted);
  EXPECT_TRUE(s.ok()) << s;
  return r;
}

// Contacts of the source's foot joints, frame-major (f * 4 + i).
std::vector<bool> SourceContacts(const Animation& source, const JointMap& map) {
  return DetectFootContacts(CanonicalWorldTransforms(source.skeleton, map, source.motion),
                            CanonicalRestTransforms(source.skeleton, map), source.motion.fps);
}

glm::dvec3 Position(const std::vector<Transform>& world, int frame, int canonical) {
  return world[static_cast<size_t>(frame) * kCanonicalJointCount + canonical].translation;
}

// Mean horizontal speed of the target's foot joints over the source's contact frames.
double Skate(const Retargeted& r, const Motion& motion) {
  const std::vector<bool> contacts = SourceContacts(r.source, r.source_map);
  const std::vector<Transform> world = CanonicalWorldTransforms(r.target, r.target_map, motion);
  double sum = 0.0;
  int count = 0;
  for (int f = 1; f < motion.frame_count(); ++f) {
    for (int i = 0; i < kFootJointCount; ++i) {
      if (!contacts[f * kFootJointCount + i]) continue;
      glm::dvec3 v = Position(world, f, kSkateJoints[i]) - Position(world, f - 1, kSkateJoints[i]);
      v.y = 0.0;
      sum += glm::length(v);
      ++count;
    }
  }
  EXPECT_GT(count, 0);
  return count > 0 ? sum / count : 0.0;
}

TEST(FootPlantingTest, APlantedFootStaysWithinAMillimetreWhileTheSourceIsInContact) {
  for (const char* target : {"short_legs", "tall", "child"}) {
    const Retargeted r = CopyAndPlant(ProceduralOrDie("average", "walk", 240, 60.0), target);
    const std::vector<bool> contacts = SourceContacts(r.source, r.source_map);
    const std::vector<Transform> world =
        CanonicalWorldTransforms(r.target, r.target_map, r.planted);
    int planted_frames = 0;
    for (int i = 0; i < kFootJointCount; ++i) {
      bool in_contact = false;
      glm::dvec3 touchdown(0.0);
      for (int f = 0; f < r.planted.frame_count(); ++f) {
        if (!contacts[f * kFootJointCount + i]) {
          in_contact = false;
          continue;
        }
        const glm::dvec3 p = Position(world, f, kSkateJoints[i]);
        if (!in_contact) touchdown = p;
        in_contact = true;
        EXPECT_LT(glm::length(p - touchdown), 0.1) << target << " joint " << i << " frame " << f;
        ++planted_frames;
      }
    }
    EXPECT_GT(planted_frames, 100) << target;
    // Copy itself slides on these bodies; planted, it hardly does.
    EXPECT_LT(Skate(r, r.planted), 0.1 * Skate(r, r.copy)) << target;
  }
}

TEST(FootPlantingTest, NoFootJointGoesBelowTheFloorAndNothingIsNan) {
  const Retargeted r = CopyAndPlant(ProceduralOrDie("average", "jump", 180, 60.0), "short_legs");
  const std::vector<Transform> world = CanonicalWorldTransforms(r.target, r.target_map, r.planted);
  const std::vector<Transform> copy = CanonicalWorldTransforms(r.target, r.target_map, r.copy);
  // The feet stand still from frame 1: the target's floor is where copy put
  // them then (the clip stands on Y = 0; copy onto other legs misses it by a
  // fraction of a millimetre).
  double floor = Position(copy, 1, kSkateJoints[0]).y;
  for (int c : kSkateJoints) floor = std::min(floor, Position(copy, 1, c).y);
  EXPECT_NEAR(floor, 0.0, 0.05);
  double copy_depth = 0.0, planted_depth = 0.0;
  for (int f = 0; f < r.planted.frame_count(); ++f) {
    for (int c : kSkateJoints) {
      EXPECT_GE(Position(world, f, c).y, floor - 1e-6) << f;
      copy_depth += std::max(0.0, -Position(copy, f, c).y);
      planted_depth += std::max(0.0, -Position(world, f, c).y);
    }
    for (int c = 0; c < kCanonicalJointCount; ++c) {
      ASSERT_TRUE(std::isfinite(Position(world, f, c).y)) << f;
    }
  }
  EXPECT_LE(planted_depth, copy_depth);
}

TEST(FootPlantingTest, AClipWhoseFloorIsFiftyCentimetresDownPlantsTheSame) {
  Animation low = ProceduralOrDie("average", "walk", 240, 60.0);
  for (int f = 0; f < low.motion.frame_count(); ++f) low.motion.translation(f, 0).y -= 50.0;
  const Retargeted level = CopyAndPlant(ProceduralOrDie("average", "walk", 240, 60.0), "short_legs");
  const Retargeted lowered = CopyAndPlant(low, "short_legs");
  EXPECT_EQ(SourceContacts(low, lowered.source_map),
            SourceContacts(level.source, level.source_map));
  const std::vector<Transform> a = CanonicalWorldTransforms(level.target, level.target_map, level.planted);
  const std::vector<Transform> b =
      CanonicalWorldTransforms(lowered.target, lowered.target_map, lowered.planted);
  // The same motion, lower by 50 cm scaled by the hip-height ratio.
  const RootScale scale = *ComputeRootScale(CanonicalRestTransforms(low.skeleton, lowered.source_map),
                                            CanonicalRestTransforms(lowered.target, lowered.target_map));
  for (size_t k = 0; k < a.size(); ++k) {
    EXPECT_LT(glm::length(b[k].translation + glm::dvec3(0, 50.0 * scale.ratio, 0) - a[k].translation),
              1e-6)
        << k;
  }
}

TEST(FootPlantingTest, ALyingDownClipPlantsNoHands) {
  // The walk's body turned onto its back (90 degrees about X at the root) and
  // lowered to the floor: hands slide slowly on the floor, feet lie on it.
  Animation lying = ProceduralOrDie("average", "wave", 240, 60.0);
  const glm::dquat onto_back = glm::angleAxis(-kPi / 2.0, glm::dvec3(1, 0, 0));
  for (int f = 0; f < lying.motion.frame_count(); ++f) {
    lying.motion.rotation(f, 0) = onto_back * lying.motion.rotation(f, 0);
    lying.motion.translation(f, 0) = glm::dvec3(0.1 * f, 8.0, 0.0);  // sliding, 6 cm/s
  }
  const Retargeted r = CopyAndPlant(lying, "short_legs");
  const std::vector<Transform> copy = CanonicalWorldTransforms(r.target, r.target_map, r.copy);
  const std::vector<Transform> planted = CanonicalWorldTransforms(r.target, r.target_map, r.planted);
  for (int f = 0; f < r.planted.frame_count(); ++f) {
    for (int c : {kHips, kLeftHand, kRightHand, kHead}) {
      EXPECT_EQ(Position(planted, f, c), Position(copy, f, c)) << f << " " << c;
    }
  }
}

TEST(FootPlantingTest, FramesWithoutPlantsAreLeftBitForBit) {
  // A walk carried sideways at 3 m/s: no foot is ever slow enough to plant, and
  // onto its own body copy keeps every foot on or above the floor, so planting
  // changes nothing at all.
  Animation fast = ProceduralOrDie("average", "walk", 120, 60.0);
  for (int f = 0; f < fast.motion.frame_count(); ++f) fast.motion.translation(f, 0).x += 5.0 * f;
  const Retargeted r = CopyAndPlant(fast, "average");
  EXPECT_EQ(r.planted.rotations, r.copy.rotations);
  EXPECT_EQ(r.planted.translations, r.copy.translations);
}

TEST(FootPlantingTest, ReleasesBlendWithoutPops) {
  const Retargeted r = CopyAndPlant(ProceduralOrDie("average", "walk", 240, 60.0), "short_legs");
  const std::vector<Transform> copy = CanonicalWorldTransforms(r.target, r.target_map, r.copy);
  const std::vector<Transform> planted = CanonicalWorldTransforms(r.target, r.target_map, r.planted);
  double copy_step = 0.0, planted_step = 0.0;
  for (int f = 1; f < r.planted.frame_count(); ++f) {
    for (int c : kSkateJoints) {
      copy_step = std::max(copy_step, glm::length(Position(copy, f, c) - Position(copy, f - 1, c)));
      planted_step =
          std::max(planted_step, glm::length(Position(planted, f, c) - Position(planted, f - 1, c)));
    }
  }
  // A release catches up with the free foot over release_s (6 frames here), so
  // no frame moves a foot much further than copy's own fastest frame.
  EXPECT_LT(planted_step, 1.5 * copy_step);
}

TEST(FootPlantingTest, StepByStepEqualsTheWholeClip) {
  const Retargeted r = CopyAndPlant(ProceduralOrDie("average", "walk", 150, 60.0), "tall");
  absl::StatusOr<FootPlanter> planter =
      FootPlanter::Create(CanonicalRestTransforms(r.source.skeleton, r.source_map), r.target,
                          r.target_map, 60.0);
  ASSERT_TRUE(planter.ok()) << planter.status();
  EXPECT_EQ(planter->usable_legs(), 2);
  const std::vector<Transform> source =
      CanonicalWorldTransforms(r.source.skeleton, r.source_map, r.source.motion);
  Motion frame = RestMotion(r.target, 1, 60.0);
  const size_t joints = r.target.size();
  for (int f = 0; f < r.copy.frame_count(); ++f) {
    std::copy(r.copy.rotations.begin() + f * joints, r.copy.rotations.begin() + (f + 1) * joints,
              frame.rotations.begin());
    std::copy(r.copy.translations.begin() + f * joints,
              r.copy.translations.begin() + (f + 1) * joints, frame.translations.begin());
    planter->Step(&source[f * kCanonicalJointCount], 0, &frame);
    for (size_t j = 0; j < joints; ++j) {
      ASSERT_EQ(frame.rotations[j], r.planted.rotations[f * joints + j]) << f;
      ASSERT_EQ(frame.translations[j], r.planted.translations[f * joints + j]) << f;
    }
  }
}

TEST(FootPlantingTest, BadInputGetsClearErrors) {
  const Retargeted r = CopyAndPlant(ProceduralOrDie("average", "walk", 30, 30.0), "tall");
  Motion short_motion = r.copy;
  TruncateFrames(&short_motion, 10);
  absl::Status s = PlantFeet(r.source, r.source_map, r.target, r.target_map, {}, &short_motion);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.message().find("10 frames"), std::string::npos) << s;
  EXPECT_EQ(FootPlanter::Create(CanonicalRestTransforms(r.source.skeleton, r.source_map), r.target,
                                r.target_map, 0.0)
                .status()
                .code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace retarget
