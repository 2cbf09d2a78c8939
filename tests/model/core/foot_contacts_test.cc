#include "model/core/foot_contacts.h"

#include <cmath>

#include <gtest/gtest.h>

#include "model/core/joint_map.h"
#include "model/core/procedural.h"

namespace retarget {
namespace {

// Bounds: behaviour, not rounding: a walk's contact share between 0.3 and 0.8,
// the same within 0.08 at 30 and 120 fps (the detector's thresholds are in
// seconds and cm/s, so rates differ only by where frames fall), the floor
// found within 0.5 cm (the lowest foot joint's height over the clip).

std::vector<bool> Contacts(const Animation& a,
                           const FootContactOptions& options = FootContactOptions()) {
  const JointMap map = *MapToCanonical(a.skeleton);
  return DetectFootContacts(CanonicalWorldTransforms(a.skeleton, map, a.motion),
                            CanonicalRestTransforms(a.skeleton, map), a.motion.fps, options);
}

double ContactShare(const std::vector<bool>& contacts) {
  int n = 0;
  for (bool c : contacts) n += c;
  return static_cast<double>(n) / contacts.size();
}

TEST(FootContactsTest, AWalkPlantsEachFootAboutHalfTheTime) {
  const Animation walk = *MakeProceduralAnimation("average", "walk", 240, 60.0);
  const std::vector<bool> contacts = Contacts(walk);
  EXPECT_FALSE(contacts[0] || contacts[1] || contacts[2] || contacts[3]);  // no speed yet
  const double share = ContactShare(contacts);
  EXPECT_GT(share, 0.3);
  EXPECT_LT(share, 0.8);
}

TEST(FootContactsTest, ThresholdsScaleWithTheBody) {
  // The same walk on a body twice the size (every length and the root's path
  // doubled) has the same contacts: heights and speeds are in leg lengths.
  HumanoidProportions big = *HumanoidPreset("average");
  big.scale = 2.0;
  Animation small = *MakeProceduralAnimation("average", "walk", 240, 60.0);
  Animation large;
  large.skeleton = MakeHumanoid(big);
  large.motion = small.motion;
  for (int f = 0; f < large.motion.frame_count(); ++f) {
    for (int j = 0; j < large.skeleton.size(); ++j) large.motion.translation(f, j) *= 2.0;
  }
  EXPECT_EQ(Contacts(large), Contacts(small));
}

TEST(FootContactsTest, HoldsAtAnyFrameRate) {
  // Speeds are per second: the same walk sampled at 30 and at 120 fps plants
  // its feet for about the same share of the time.
  const double at30 = ContactShare(Contacts(*MakeProceduralAnimation("average", "walk", 120, 30.0)));
  const double at120 =
      ContactShare(Contacts(*MakeProceduralAnimation("average", "walk", 480, 120.0)));
  EXPECT_NEAR(at30, at120, 0.08);
}

TEST(FootContactsTest, HysteresisKeepsAFootNearTheThresholdsFromFlickering) {
  // A still body whose whole root bobs by 2 cm at 4 Hz after its first second:
  // the feet move at up to 25 cm/s and rise 2 cm, above the entering speed
  // (0.2 L/s, L = 94 cm: 19 cm/s) at the peaks but under the exit thresholds
  // (0.35 L/s = 33 cm/s, 0.08 L = 7.5 cm), so planted feet stay planted.
  Animation a;
  a.skeleton = MakeHumanoid(*HumanoidPreset("average"));
  a.motion = RestMotion(a.skeleton, 180, 60.0);
  for (int f = 60; f < 180; ++f) {
    a.motion.translation(f, 0).y += 1.0 * (1.0 - std::cos(2.0 * M_PI * 4.0 * (f - 60) / 60.0));
  }
  const std::vector<bool> contacts = Contacts(a);
  // Without hysteresis the peaks would let go: the entering thresholds alone.
  FootContactOptions no_hysteresis;
  no_hysteresis.exit_speed = no_hysteresis.enter_speed;
  no_hysteresis.exit_height = no_hysteresis.enter_height;
  const std::vector<bool> flicker = Contacts(a, no_hysteresis);
  int let_go = 0;
  for (int f = 1; f < 180; ++f) {
    if (!flicker[f * kFootJointCount + 1]) ++let_go;
  }
  EXPECT_GT(let_go, 10);
  // Toe joints (slots 1, 3) stand on the floor: in contact from frame 1 on, throughout.
  for (int f = 1; f < 180; ++f) {
    EXPECT_TRUE(contacts[f * kFootJointCount + 1]) << f;
    EXPECT_TRUE(contacts[f * kFootJointCount + 3]) << f;
  }
}

TEST(FootContactsTest, TheFloorComesFromTheClip) {
  Animation a = *MakeProceduralAnimation("average", "walk", 120, 60.0);
  const JointMap map = *MapToCanonical(a.skeleton);
  for (int f = 0; f < a.motion.frame_count(); ++f) a.motion.translation(f, 0).y -= 50.0;
  FootContactDetector detector(CanonicalRestTransforms(a.skeleton, map), a.motion.fps);
  const std::vector<Transform> world = CanonicalWorldTransforms(a.skeleton, map, a.motion);
  for (int f = 0; f < a.motion.frame_count(); ++f) detector.Push(&world[f * kCanonicalJointCount]);
  EXPECT_NEAR(detector.floor(), -50.0, 0.5);
  detector.Reset();
  EXPECT_EQ(detector.floor(), 0.0);
  EXPECT_FALSE(detector.contact(0));
}

}  // namespace
}  // namespace retarget
