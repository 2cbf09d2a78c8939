#include "model/core/bvh.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/euler.h"
#include "model/core/forward_kinematics.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

// Tolerances: parsing is exact to double rounding (values of a few digits:
// 1e-12 .. 1e-15 for single values, 1e-9 for world positions through a chain,
// ~10 eps of <= ~300 cm per level). Writing keeps 9 significant digits
// (AppendNumber): each value within 5e-10 relative, angles within 5e-7 degrees
// (1e-8 rad), so a world position read back moves by up to ~1e-8 rad x the
// chain's reach (~200 cm) x a few levels: ~2e-5 cm for the real files (1e-4;
// measured 4e-10 over 936 files, whose values have few digits), ~1e-7 for the
// small dialect clip (1e-6) and the gimbal-locked vector (|v| = 7: 1e-6).
// A file's own precision sets the 1e-3 on 120 fps (Frame Time 0.0083333 is
// 120.0005 fps). The floor spread (0.5 cm vs 3 cm) tells Euler orders apart;
// it is no rounding bound.

using ::testing::HasSubstr;

constexpr char kSimple[] = R"(HIERARCHY
ROOT Hips
{
  OFFSET 0 90 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    End Site
    {
      OFFSET 0 5 0
    }
  }
}
MOTION
Frames: 2
Frame Time: 0.04
1 91 2 0 0 0 0 0 0
0 90 0 90 0 0 0 0 0
)";

double MaxWorldError(const Animation& a, const Animation& b) {
  const std::vector<glm::dvec3> pa = WorldPositions(a.skeleton, a.motion);
  const std::vector<glm::dvec3> pb = WorldPositions(b.skeleton, b.motion);
  if (pa.size() != pb.size()) return INFINITY;
  double worst = 0.0;
  for (size_t i = 0; i < pa.size(); ++i) worst = std::max(worst, glm::length(pa[i] - pb[i]));
  return worst;
}

absl::StatusOr<Animation> RoundTrip(const Animation& animation) {
  absl::StatusOr<std::string> text = FormatBvh(animation);
  if (!text.ok()) return text.status();
  return ParseBvh(*text, "roundtrip.bvh");
}

TEST(BvhParseTest, ReadsHierarchyAndMotion) {
  absl::StatusOr<Animation> a = ParseBvh(kSimple, "simple.bvh");
  ASSERT_TRUE(a.ok()) << a.status();
  const Skeleton& s = a->skeleton;
  ASSERT_EQ(s.size(), 2);
  EXPECT_EQ(s.joints[0].name, "Hips");
  EXPECT_EQ(s.joints[1].parent, 0);
  EXPECT_EQ(s.joints[1].rest.translation, glm::dvec3(0, 10, 0));
  EXPECT_EQ(s.joints[1].rest.rotation, glm::dquat(1, 0, 0, 0));
  ASSERT_TRUE(s.joints[1].end_site.has_value());
  EXPECT_EQ(*s.joints[1].end_site, glm::dvec3(0, 5, 0));
  ASSERT_EQ(s.joints[0].channels.size(), 6u);
  EXPECT_EQ(s.joints[0].channels[3], Channel::kZrotation);
  EXPECT_NEAR(a->motion.fps, 25.0, 1e-12);
  EXPECT_EQ(a->motion.frame_count(), 2);
  EXPECT_EQ(a->motion.translation(0, 0), glm::dvec3(1, 91, 2));
  // Joints without position channels keep their OFFSET.
  EXPECT_EQ(a->motion.translation(1, 1), glm::dvec3(0, 10, 0));
  // Frame 1: root turned 90 degrees about Z moves Spine's +Y offset to -X.
  const std::vector<glm::dvec3> p = WorldPositions(s, a->motion);
  EXPECT_NEAR(p[3].x, -10.0, 1e-9);
  EXPECT_NEAR(p[3].y, 90.0, 1e-9);
  EXPECT_TRUE(a->motion.Validate(s).ok());
}

TEST(BvhParseTest, RotationChannelsComposeInFileOrder) {
  constexpr char kText[] =
      "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Yrotation Xrotation Zrotation\n}\n"
      "MOTION\nFrames: 1\nFrame Time: 0.1\n10 20 30\n";
  absl::StatusOr<Animation> a = ParseBvh(kText, "order.bvh");
  ASSERT_TRUE(a.ok()) << a.status();
  const glm::dquat expected = EulerToQuat({10, 20, 30}, {1, 0, 2});
  EXPECT_NEAR(std::abs(glm::dot(a->motion.rotation(0, 0), expected)), 1.0, 1e-14);
}

TEST(BvhParseTest, AcceptsDialects) {
  // CRLF, tabs, prefixed names, exponents, a '+' sign, names with spaces, two
  // roots, 6 channels on a child, channel subsets, "{" on the name line.
  constexpr char kText[] =
      "HIERARCHY\r\n"
      "ROOT\tnewVegas:Hips\r\n{\r\n\tOFFSET\t0\t1e2\t-0.5E-1\r\n"
      "\tCHANNELS 6 Xposition Yposition Zposition Xrotation Yrotation Zrotation\r\n"
      "\tJOINT newVegas:Left Arm {\r\n\t\tOFFSET 1 0 0\r\n"
      "\t\tCHANNELS 6 Zposition Xposition Yposition Zrotation Yrotation Xrotation\r\n"
      "\t\tEnd Site\r\n\t\t{\r\n\t\t\tOFFSET 1 0 0\r\n\t\t}\r\n\t}\r\n"
      "\tJOINT Tail\r\n\t{\r\n\t\tOFFSET 0 -1 0\r\n\t\tCHANNELS 2 Yposition Xrotation\r\n\t}\r\n"
      "}\r\n"
      "ROOT Prop\r\n{\r\n\tOFFSET 5 5 5\r\n\tCHANNELS 1 Zrotation\r\n}\r\n"
      "MOTION\r\nFrames:\t2\r\nFrame Time:\t8.333333e-03\r\n"
      "0 100 0 0 0 0 3 4 5 0 0 0 -2 45 90\r\n"
      "\r\n"
      "+1.5e+0 100 0 0 0 0 3 4 5 0 0 0 -2 45 90\r\n\r\n";
  absl::StatusOr<Animation> a = ParseBvh(kText, "dialect.bvh");
  ASSERT_TRUE(a.ok()) << a.status();
  const Skeleton& s = a->skeleton;
  ASSERT_EQ(s.size(), 4);
  EXPECT_EQ(s.joints[0].name, "newVegas:Hips");
  EXPECT_EQ(s.joints[1].name, "newVegas:Left Arm");
  EXPECT_EQ(s.joints[3].name, "Prop");
  EXPECT_EQ(s.joints[3].parent, -1);
  EXPECT_NEAR(s.joints[0].rest.translation.z, -0.05, 1e-15);
  EXPECT_NEAR(a->motion.fps, 120.0, 1e-3);
  EXPECT_EQ(a->motion.translation(0, 1), glm::dvec3(4, 5, 3));  // Z X Y order
  // Tail: only Yposition; X and Z stay at the OFFSET.
  EXPECT_EQ(a->motion.translation(0, 2), glm::dvec3(0, -2, 0));
  EXPECT_EQ(a->motion.translation(1, 0).x, 1.5);
  EXPECT_EQ(a->motion.translation(0, 3), glm::dvec3(5, 5, 5));
  const glm::dquat prop = glm::angleAxis(glm::radians(90.0), glm::dvec3(0, 0, 1));
  EXPECT_NEAR(std::abs(glm::dot(a->motion.rotation(0, 3), prop)), 1.0, 1e-14);

  // And it writes back to the same world positions, channel layouts preserved
  // where complete.
  absl::StatusOr<Animation> b = RoundTrip(*a);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_LT(MaxWorldError(*a, *b), 1e-6);
  EXPECT_EQ(b->skeleton.joints[1].channels, s.joints[1].channels);
  EXPECT_EQ(b->skeleton.joints[1].name, "newVegas:Left Arm");
}

// Found by the fuzzer: a brace inside a name must survive writing.
TEST(BvhParseTest, BraceInsideANameRoundTrips) {
  absl::StatusOr<Animation> a = ParseBvh(
      "HIERARCHY\nROOT rightE{e}\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n}\nMOTION\nFrames: "
      "1\nFrame Time: 0.1\n5\n",
      "brace.bvh");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->skeleton.joints[0].name, "rightE{e}");
  absl::StatusOr<Animation> b = RoundTrip(*a);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->skeleton.joints[0].name, "rightE{e}");
}

TEST(BvhParseTest, ZeroFramesAndBom) {
  const std::string text = std::string("\xEF\xBB\xBF") +
                           "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 3 Zrotation Xrotation "
                           "Yrotation\n}\nMOTION\nFrames: 0\nFrame Time: 0.5\n";
  absl::StatusOr<Animation> a = ParseBvh(text, "zero.bvh");
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->motion.frame_count(), 0);
  EXPECT_EQ(a->motion.fps, 2.0);
}

struct BadCase {
  const char* label;
  std::string text;
  int line;
  const char* problem;
};

std::string Header(const std::string& channels = "CHANNELS 3 Zrotation Xrotation Yrotation") {
  return "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n" + channels + "\n}\n";  // lines 1-6
}

TEST(BvhParseTest, MalformedInputNamesLineAndProblem) {
  const std::string motion = "MOTION\nFrames: 2\nFrame Time: 0.1\n";  // lines 7-9
  const std::vector<BadCase> cases = {
      {"empty", "", 1, "empty file"},
      {"blank", "  \n\t\n", 1, "empty file"},
      {"no hierarchy", "ROOT a\n{\n}\n", 1, "expected HIERARCHY"},
      {"binary", std::string("HIERARCHY\nROOT a\n{\0\x01\x02", 21), 3, "binary data"},
      {"missing close", "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\n" + motion, 6,
       "unbalanced braces"},
      {"extra close", Header() + "}\n" + motion, 7, "unbalanced braces"},
      {"eof in block", "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\n", 4, "unbalanced braces"},
      {"truncated", Header() + motion + "1 2 3\n", 10, "truncated MOTION block"},
      {"truncated huge", Header() + "MOTION\nFrames: 999999999999\nFrame Time: 0.1\n1 2 3\n", 10,
       "truncated MOTION block"},
      {"too many frames", Header() + motion + "1 2 3\n1 2 3\n1 2 3\n", 12,
       "more frame lines than Frames: 2"},
      {"short line", Header() + motion + "1 2 3\n1 2\n", 11, "has 2 values, expected 3"},
      {"long line", Header() + motion + "1 2 3 4\n1 2 3\n", 10, "has 4 values, expected 3"},
      {"non numeric", Header() + motion + "1 2 3\n1 abc 3\n", 11, "'abc' is not a number"},
      {"junk suffix", Header() + motion + "1 2 3\n1 2.5x 3\n", 11, "'2.5x' is not a number"},
      {"nan", Header() + motion + "1 2 3\n1 nan 3\n", 11, "'nan' is not finite"},
      {"inf", Header() + motion + "inf 2 3\n1 2 3\n", 10, "'inf' is not finite"},
      {"huge", Header() + motion + "1e999 2 3\n1 2 3\n", 10, "'1e999' is not finite"},
      {"nan offset", "HIERARCHY\nROOT a\n{\nOFFSET 0 NaN 0\n", 4, "'NaN' is not finite"},
      {"bad offset", "HIERARCHY\nROOT a\n{\nOFFSET 0 x 0\n", 4, "OFFSET value 'x' is not a number"},
      {"unknown channel", Header("CHANNELS 3 Zrotation Xrotation Wrotation") + motion, 5,
       "unknown channel name 'Wrotation'"},
      {"count mismatch", Header("CHANNELS 4 Zrotation Xrotation Yrotation") + motion, 5,
       "CHANNELS says 4 channels but names 3"},
      {"bad count", Header("CHANNELS x Zrotation") + motion, 5, "CHANNELS count 'x'"},
      {"duplicate channel", Header("CHANNELS 2 Zrotation Zrotation") + motion, 5,
       "duplicate channel 'Zrotation'"},
      {"duplicate joint",
       "HIERARCHY\nROOT a\n{\nOFFSET 0 0 0\nCHANNELS 1 Xrotation\nJOINT b\n{\nOFFSET 0 0 0\n}\n"
       "JOINT b\n{\n}\n}\n" +
           motion,
       10, "duplicate joint name 'b'"},
      {"no name", "HIERARCHY\nROOT\n{\n}\n", 2, "ROOT without a joint name"},
      {"no motion", Header(), 6, "file ends before MOTION"},
      {"no frames key", Header() + "MOTION\nFrame Time: 0.1\n", 8, "expected 'Frames:'"},
      {"negative frames", Header() + "MOTION\nFrames: -3\nFrame Time: 0.1\n", 8, "Frames:"},
      {"zero frame time", Header() + "MOTION\nFrames: 0\nFrame Time: 0\n", 9,
       "Frame Time 0 is not positive"},
      {"negative frame time", Header() + "MOTION\nFrames: 0\nFrame Time: -0.1\n", 9,
       "is not positive"},
      {"inf frame time", Header() + "MOTION\nFrames: 0\nFrame Time: inf\n", 9, "not finite"},
      {"tiny frame time", Header() + "MOTION\nFrames: 0\nFrame Time: 1e-320\n", 9, ""},
      {"no channels", Header("CHANNELS 0") + "MOTION\nFrames: 1\nFrame Time: 0.1\n0\n", 8,
       "no joint has CHANNELS"},
      {"channels in end site", "HIERARCHY\nROOT a\n{\nEnd Site\n{\nCHANNELS 1 Xrotation\n}\n}\n", 6,
       "CHANNELS inside an End Site"},
      {"stray token", "HIERARCHY\nROOT a\n{\nBANANA\n}\n", 4, "unexpected 'BANANA'"},
  };
  for (const BadCase& c : cases) {
    SCOPED_TRACE(c.label);
    absl::StatusOr<Animation> a = ParseBvh(c.text, "bad file (1).bvh");
    ASSERT_FALSE(a.ok());
    EXPECT_EQ(a.status().code(), absl::StatusCode::kInvalidArgument) << a.status();
    EXPECT_THAT(std::string(a.status().message()),
                HasSubstr("bad file (1).bvh:" + std::to_string(c.line) + ": "));
    EXPECT_THAT(std::string(a.status().message()), HasSubstr(c.problem));
  }
}

TEST(BvhReadTest, MissingFileIsNotFoundNamingThePath) {
  const absl::StatusOr<Animation> a = ReadBvh("/nonexistent/dir/x y.bvh");
  EXPECT_EQ(a.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(std::string(a.status().message()), HasSubstr("/nonexistent/dir/x y.bvh"));
}

TEST(BvhReadTest, FileNameWithSpacesAndParentheses) {
  const std::string dir = testing::MakeTempDir();
  const std::string path = dir + "/Catwalk Walk (Forward) 90L.bvh";
  {
    std::ofstream out(path, std::ios::binary);
    out << kSimple;
  }
  absl::StatusOr<Animation> a = ReadBvh(path);
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_EQ(a->source, path);
  const std::string copy = dir + "/copy (2) of it.bvh";
  ASSERT_TRUE(WriteBvh(*a, copy).ok());
  absl::StatusOr<Animation> b = ReadBvh(copy);
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_LT(MaxWorldError(*a, *b), 1e-9);
  std::filesystem::remove_all(dir);
}

TEST(BvhWriteTest, RoundTripKeepsLayoutsAndValues) {
  absl::StatusOr<Animation> a = ParseBvh(kSimple, "simple.bvh");
  ASSERT_TRUE(a.ok());
  absl::StatusOr<std::string> text = FormatBvh(*a);
  ASSERT_TRUE(text.ok()) << text.status();
  EXPECT_THAT(*text, HasSubstr("CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation "
                               "Yrotation"));
  EXPECT_THAT(*text, HasSubstr("End Site"));
  EXPECT_THAT(*text, HasSubstr("Frames: 2\nFrame Time: 0.04\n"));
  absl::StatusOr<Animation> b = ParseBvh(*text, "again.bvh");
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_EQ(b->skeleton.joints[1].end_site, a->skeleton.joints[1].end_site);
  EXPECT_EQ(b->motion.fps, a->motion.fps);
  EXPECT_LT(MaxWorldError(*a, *b), 1e-9);
}

// A glTF-like skeleton: non-identity rest rotations, a root_parent that turns
// Z-up into Y-up and scales to metres, no channel layouts.
Animation HandBuilt() {
  Animation a;
  Skeleton& s = a.skeleton;
  const glm::dquat r1 = glm::angleAxis(0.7, glm::normalize(glm::dvec3(1, 2, 3)));
  const glm::dquat r2 = glm::angleAxis(-1.2, glm::normalize(glm::dvec3(0, 1, -1)));
  s.joints.push_back({"root", -1, {{0, 0, 100}, r1, {1, 1, 1}}, {}, glm::dvec3(0, 3, 0)});
  s.joints.push_back({"child", 0, {{0, 20, 0}, r2, {1, 1, 1}}, {}, glm::dvec3(1, 0, 0)});
  s.joints.push_back({"leaf", 1, {{5, 0, 2}, r1 * r2, {1, 1, 1}}, {}, std::nullopt});
  s.root_parent.rotation = glm::angleAxis(glm::radians(-90.0), glm::dvec3(1, 0, 0));
  s.root_parent.translation = glm::dvec3(0.1, 0.2, 0.3);
  s.root_parent.scale = glm::dvec3(0.01);
  a.motion = RestMotion(s, 3, 30.0);
  for (int f = 0; f < 3; ++f) {
    for (int j = 0; j < 3; ++j) {
      a.motion.rotation(f, j) =
          glm::angleAxis(0.4 * f + j, glm::normalize(glm::dvec3(1, f, j + 1))) *
          s.joints[j].rest.rotation;
    }
    a.motion.translation(f, 0) += glm::dvec3(f, 0, 2 * f);
  }
  a.motion.translation(2, 2) = glm::dvec3(6, 1, 2);  // a stretched leaf
  return a;
}

TEST(BvhWriteTest, BakesRestRotationsAndRootParent) {
  const Animation a = HandBuilt();
  absl::StatusOr<std::string> text = FormatBvh(a);
  ASSERT_TRUE(text.ok()) << text.status();
  absl::StatusOr<Animation> b = ParseBvh(*text, "baked.bvh");
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_LT(MaxWorldError(a, b.value()), 1e-9);
  // Default layouts: 6 channels on the root, 3 on child, 6 on the stretched leaf.
  EXPECT_EQ(b->skeleton.joints[0].channels.size(), 6u);
  EXPECT_EQ(b->skeleton.joints[1].channels.size(), 3u);
  EXPECT_EQ(b->skeleton.joints[1].channels[0], Channel::kZrotation);
  EXPECT_EQ(b->skeleton.joints[2].channels.size(), 6u);
  // The written rest pose (identity rotations) matches the original rest pose.
  const std::vector<Transform> rest_a = RestWorld(a.skeleton);
  const std::vector<Transform> rest_b = RestWorld(b->skeleton);
  for (int j = 0; j < 3; ++j) {
    EXPECT_LT(glm::length(rest_a[j].translation - rest_b[j].translation), 1e-12);
  }
  // End sites move with their joints.
  const glm::dvec3 end_a = rest_a[1].Apply(*a.skeleton.joints[1].end_site);
  const glm::dvec3 end_b = rest_b[1].Apply(*b->skeleton.joints[1].end_site);
  EXPECT_LT(glm::length(end_a - end_b), 1e-12);
}

// Uniform rest scales (glTF rigs: Mixamo's X Bot has 0.01 on its Hips) are
// baked into the offsets below them: the same world motion, end sites too.
TEST(BvhWriteTest, BakesUniformRestScales) {
  Animation a = HandBuilt();
  a.skeleton.joints[0].rest.scale = glm::dvec3(0.01);
  a.skeleton.joints[1].rest.scale = glm::dvec3(2.0);
  absl::StatusOr<std::string> text = FormatBvh(a);
  ASSERT_TRUE(text.ok()) << text.status();
  absl::StatusOr<Animation> b = ParseBvh(*text, "scaled.bvh");
  ASSERT_TRUE(b.ok()) << b.status();
  EXPECT_LT(MaxWorldError(a, b.value()), 1e-9);
  const std::vector<Transform> rest_a = RestWorld(a.skeleton);
  const std::vector<Transform> rest_b = RestWorld(b->skeleton);
  const glm::dvec3 end_a = rest_a[1].Apply(*a.skeleton.joints[1].end_site);
  const glm::dvec3 end_b = rest_b[1].Apply(*b->skeleton.joints[1].end_site);
  EXPECT_LT(glm::length(end_a - end_b), 1e-12);
}

TEST(BvhWriteTest, RejectsWhatBvhCannotHold) {
  Animation a = HandBuilt();
  a.skeleton.joints[1].rest.scale = glm::dvec3(1.0, 2.0, 1.0);
  EXPECT_EQ(FormatBvh(a).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(FormatBvh(a).status().message()), HasSubstr("non-uniform"));
  a = HandBuilt();
  a.skeleton.root_parent.scale = glm::dvec3(1, 2, 1);
  EXPECT_EQ(FormatBvh(a).status().code(), absl::StatusCode::kInvalidArgument);
  a = HandBuilt();
  a.motion.scales.assign(a.motion.rotations.size(), glm::dvec3(1.0));
  EXPECT_TRUE(FormatBvh(a).ok());
  a.motion.scales[4] = glm::dvec3(1.5);
  EXPECT_THAT(std::string(FormatBvh(a).status().message()), HasSubstr("'child'"));
  a = HandBuilt();
  a.skeleton.joints[2].name = "two\nlines";
  EXPECT_EQ(FormatBvh(a).status().code(), absl::StatusCode::kInvalidArgument);
  a.skeleton.joints[2].name = "ends in {";
  EXPECT_EQ(FormatBvh(a).status().code(), absl::StatusCode::kInvalidArgument);
  a = HandBuilt();
  a.motion.rotations.pop_back();
  EXPECT_EQ(FormatBvh(a).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(WriteBvh(HandBuilt(), "/nonexistent/dir/out.bvh").code(), absl::StatusCode::kNotFound);
}

TEST(BvhWriteTest, SkeletonOrderDifferentFromDepthFirst) {
  // Children of the root interleaved with grandchildren (as glTF allows).
  Animation a;
  Skeleton& s = a.skeleton;
  s.joints.push_back({"r", -1, {{0, 1, 0}, {1, 0, 0, 0}, {1, 1, 1}}, {}, {}});
  s.joints.push_back({"a", 0, {{1, 0, 0}, {1, 0, 0, 0}, {1, 1, 1}}, {}, {}});
  s.joints.push_back({"b", 0, {{-1, 0, 0}, {1, 0, 0, 0}, {1, 1, 1}}, {}, {}});
  s.joints.push_back({"a2", 1, {{1, 0, 0}, {1, 0, 0, 0}, {1, 1, 1}}, {}, {}});
  a.motion = RestMotion(s, 1, 30.0);
  a.motion.rotation(0, 1) = glm::angleAxis(1.0, glm::dvec3(0, 0, 1));
  absl::StatusOr<Animation> b = RoundTrip(a);
  ASSERT_TRUE(b.ok()) << b.status();
  const std::vector<glm::dvec3> pa = WorldPositions(a.skeleton, a.motion);
  const std::vector<glm::dvec3> pb = WorldPositions(b->skeleton, b->motion);
  for (int j = 0; j < s.size(); ++j) {
    const int k = b->skeleton.Find(s.joints[j].name);
    ASSERT_GE(k, 0);
    EXPECT_LT(glm::length(pa[j] - pb[k]), 1e-9);
  }
}

TEST(BvhWriteTest, GimbalLockedFramesRoundTrip) {
  absl::StatusOr<Animation> a = ParseBvh(
      Header() + "MOTION\nFrames: 3\nFrame Time: 0.1\n30 90 40\n-70 -90 10\n5 89.99999 -5\n",
      "lock.bvh");
  ASSERT_TRUE(a.ok()) << a.status();
  a->skeleton.joints[0].end_site = glm::dvec3(3, 4, 5);
  absl::StatusOr<Animation> b = RoundTrip(*a);
  ASSERT_TRUE(b.ok()) << b.status();
  for (int f = 0; f < 3; ++f) {
    const glm::dvec3 v(3, 4, 5);
    EXPECT_LT(glm::length(a->motion.rotation(f, 0) * v - b->motion.rotation(f, 0) * v), 1e-6);
  }
}

// Spread over frames of the lowest joint's height (Y up): small when feet stay
// planted, which only the right rotation convention achieves.
double FloorSpread(const Animation& a) {
  const std::vector<glm::dvec3> p = WorldPositions(a.skeleton, a.motion);
  const int n = a.skeleton.size();
  double lowest_min = INFINITY, lowest_max = -INFINITY;
  for (int f = 0; f < a.motion.frame_count(); ++f) {
    double lowest = INFINITY;
    for (int j = 0; j < n; ++j) {
      // Roots are skipped: bandai's joint_Root sits on the floor whatever the pose.
      if (a.skeleton.joints[j].parent >= 0) {
        lowest = std::min(lowest, p[static_cast<size_t>(f) * n + j].y);
      }
    }
    lowest_min = std::min(lowest_min, lowest);
    lowest_max = std::max(lowest_max, lowest);
  }
  return lowest_max - lowest_min;
}

// Standing clips from two sources: with R = R1 * R2 * R3 (file order) the feet
// stay on the floor; the reversed product (R3 * R2 * R1) lifts them by many cm.
TEST(BvhDataTest, FileOrderConventionKeepsFeetOnTheFloor) {
  REQUIRE_SHARED_DATA();
  for (const char* name :
       {"/bvh/bandai/dataset-1_byebye_happy_001.bvh", "/bvh/xia-cmu-style/depressed_18_000.bvh"}) {
    SCOPED_TRACE(name);
    absl::StatusOr<Animation> a = ReadBvh(testing::SharedDataDir() + name);
    ASSERT_TRUE(a.ok()) << a.status();
    Animation reversed = *a;
    for (int f = 0; f < a->motion.frame_count(); ++f) {
      for (int j = 0; j < a->skeleton.size(); ++j) {
        EulerOrder order;
        int k = 0;
        for (Channel c : a->skeleton.joints[j].channels) {
          if (c >= Channel::kXrotation) order[k++] = static_cast<int>(c) % 3;
        }
        ASSERT_EQ(k, 3);
        const glm::dvec3 angles = QuatToEuler(a->motion.rotation(f, j), order);
        reversed.motion.rotation(f, j) =
            EulerToQuat({angles[2], angles[1], angles[0]}, {order[2], order[1], order[0]});
      }
    }
    EXPECT_LT(FloorSpread(*a), 0.5);
    EXPECT_GT(FloorSpread(reversed), 3.0);
    std::cout << name << ": floor spread " << FloorSpread(*a) << " (file order) vs "
              << FloorSpread(reversed) << " (reversed)\n";
  }
}

// Every BVH file of the real data: read, write, read back, same world positions.
TEST(BvhDataTest, EveryRealFileRoundTrips) {
  REQUIRE_SHARED_DATA();
  REQUIRE_UNPACKED_DATA();
  std::vector<std::filesystem::path> files;
  for (const std::string& dir :
       {testing::UnpackedDataDir() + "/mixamo", testing::UnpackedDataDir() + "/peer-san",
        testing::SharedDataDir() + "/bvh"}) {
    for (const auto& entry : std::filesystem::recursive_directory_iterator(dir)) {
      if (entry.is_regular_file() && entry.path().extension() == ".bvh") {
        files.push_back(entry.path());
      }
    }
  }
  std::sort(files.begin(), files.end());
  ASSERT_GT(files.size(), 700u);
  const auto start = std::chrono::steady_clock::now();
  const std::string dir = testing::MakeTempDir();
  double worst = 0.0;
  std::string worst_file;
  for (const auto& file : files) {
    SCOPED_TRACE(file.string());
    absl::StatusOr<Animation> a = ReadBvh(file.string());
    ASSERT_TRUE(a.ok()) << a.status();
    ASSERT_GT(a->motion.frame_count(), 0);
    const std::string out = dir + "/" + file.filename().string();
    ASSERT_TRUE(WriteBvh(*a, out).ok());
    absl::StatusOr<Animation> b = ReadBvh(out);
    std::filesystem::remove(out);
    ASSERT_TRUE(b.ok()) << b.status();
    ASSERT_EQ(b->motion.frame_count(), a->motion.frame_count());
    ASSERT_EQ(b->skeleton.size(), a->skeleton.size());
    EXPECT_NEAR(b->motion.fps, a->motion.fps, 1e-9 * a->motion.fps);
    for (int j = 0; j < a->skeleton.size(); ++j) {
      ASSERT_EQ(b->skeleton.joints[j].name, a->skeleton.joints[j].name);
      ASSERT_EQ(b->skeleton.joints[j].channels, a->skeleton.joints[j].channels);
    }
    const double error = MaxWorldError(*a, *b);
    EXPECT_LT(error, 1e-4);
    if (error > worst) {
      worst = error;
      worst_file = file.string();
    }
  }
  std::filesystem::remove_all(dir);
  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
  std::cout << "round-tripped " << files.size() << " BVH files in " << seconds
            << " s; max world position error " << worst << " (" << worst_file << ")\n";
}

}  // namespace
}  // namespace retarget
