#include "model/core/gltf.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <string>
#include <vector>

#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <tiny_gltf.h>
#include <glm/gtc/quaternion.hpp>

#include "absl/strings/str_cat.h"
#include "model/core/forward_kinematics.h"
#include "tests/test_data.h"

namespace retarget {
namespace {

namespace fs = std::filesystem;
using ::testing::HasSubstr;

// ------------------------------------------------- a small glTF built in code

// Appends floats to buffer 0 and returns an accessor over them.
int AddFloats(tinygltf::Model* model, const std::vector<float>& values, int type, int count) {
  if (model->buffers.empty()) model->buffers.emplace_back();
  auto& data = model->buffers[0].data;
  tinygltf::BufferView view;
  view.buffer = 0;
  view.byteOffset = data.size();
  view.byteLength = values.size() * sizeof(float);
  const auto* p = reinterpret_cast<const unsigned char*>(values.data());
  data.insert(data.end(), p, p + view.byteLength);
  model->bufferViews.push_back(view);
  tinygltf::Accessor acc;
  acc.bufferView = static_cast<int>(model->bufferViews.size()) - 1;
  acc.componentType = TINYGLTF_COMPONENT_TYPE_FLOAT;
  acc.type = type;
  acc.count = count;
  if (type == TINYGLTF_TYPE_SCALAR) {
    acc.minValues = {*std::min_element(values.begin(), values.end())};
    acc.maxValues = {*std::max_element(values.begin(), values.end())};
  }
  model->accessors.push_back(acc);
  return static_cast<int>(model->accessors.size()) - 1;
}

void AddChannel(tinygltf::Model* model, int node, const std::string& path, int input, int output,
                const std::string& interpolation) {
  tinygltf::Animation& anim = model->animations[0];
  tinygltf::AnimationSampler sampler;
  sampler.input = input;
  sampler.output = output;
  sampler.interpolation = interpolation;
  anim.samplers.push_back(sampler);
  tinygltf::AnimationChannel channel;
  channel.sampler = static_cast<int>(anim.samplers.size()) - 1;
  channel.target_node = node;
  channel.target_path = path;
  anim.channels.push_back(channel);
}

const glm::dquat kArmature = glm::angleAxis(glm::radians(-90.0), glm::dvec3(1, 0, 0));
const glm::dquat kRootRest = glm::angleAxis(glm::radians(30.0), glm::dvec3(0, 0, 1));
const glm::dquat kMidRest = glm::angleAxis(glm::radians(20.0), glm::dvec3(1, 0, 0));

void SetRotation(const glm::dquat& q, tinygltf::Node* node) {
  node->rotation = {q.x, q.y, q.z, q.w};
}

// Nodes: 0 root, 1 mid, 2 tip under a Z-up "armature" node 3. The skin lists
// the joints children first. Animation "move": a translation of root with keys
// at t = 0, 1, 2 (x = 0, 1, 3) and a rotation of mid about Y, 0 / 90 / 180 deg.
tinygltf::Model SmallModel(const std::string& interpolation) {
  tinygltf::Model model;
  model.asset.version = "2.0";
  model.nodes.resize(4);
  model.nodes[0].name = "root";
  model.nodes[0].translation = {0, 0, 1};
  SetRotation(kRootRest, &model.nodes[0]);
  model.nodes[0].children = {1};
  model.nodes[1].name = "mid";
  model.nodes[1].translation = {0, 1, 0};
  SetRotation(kMidRest, &model.nodes[1]);
  model.nodes[1].children = {2};
  model.nodes[2].name = "tip";
  model.nodes[2].translation = {0, 1, 0};
  model.nodes[3].name = "armature";
  SetRotation(kArmature, &model.nodes[3]);
  model.nodes[3].children = {0};
  tinygltf::Scene scene;
  scene.nodes = {3};
  model.scenes.push_back(scene);
  tinygltf::Skin skin;
  skin.name = "body";
  skin.joints = {2, 1, 0};
  model.skins.push_back(skin);
  model.animations.emplace_back();
  model.animations[0].name = "move";

  const int times = AddFloats(&model, {0, 1, 2}, TINYGLTF_TYPE_SCALAR, 3);
  std::vector<float> tx = {0, 0, 1, 1, 0, 1, 3, 0, 1};
  std::vector<float> rot;
  for (double deg : {0.0, 90.0, 180.0}) {
    const glm::dquat q = glm::angleAxis(glm::radians(deg), glm::dvec3(0, 1, 0));
    for (double c : {q.x, q.y, q.z, q.w}) rot.push_back(static_cast<float>(c));
  }
  if (interpolation == "CUBICSPLINE") {
    // (in-tangent, value, out-tangent) per key; tangents in units per second.
    std::vector<float> cubic;
    for (int k = 0; k < 3; ++k) {
      for (float v : {2.f, 0.f, 0.f}) cubic.push_back(v);  // in
      for (int i = 0; i < 3; ++i) cubic.push_back(tx[k * 3 + i]);
      for (float v : {4.f, 0.f, 0.f}) cubic.push_back(v);  // out
    }
    tx = cubic;
    std::vector<float> rcubic;
    for (int k = 0; k < 3; ++k) {
      for (int i = 0; i < 4; ++i) rcubic.push_back(0.f);
      for (int i = 0; i < 4; ++i) rcubic.push_back(rot[k * 4 + i]);
      for (int i = 0; i < 4; ++i) rcubic.push_back(0.f);
    }
    rot = rcubic;
  }
  const int keys = interpolation == "CUBICSPLINE" ? 9 : 3;
  AddChannel(&model, 0, "translation", times, AddFloats(&model, tx, TINYGLTF_TYPE_VEC3, keys),
             interpolation);
  AddChannel(&model, 1, "rotation", times, AddFloats(&model, rot, TINYGLTF_TYPE_VEC4, keys),
             interpolation);
  model.buffers[0].uri.clear();
  return model;
}

std::string Save(const tinygltf::Model& model, const std::string& name) {
  const std::string path = testing::MakeTempDir() + "/" + name;
  tinygltf::TinyGLTF writer;
  const bool glb = fs::path(path).extension() == ".glb";
  EXPECT_TRUE(writer.WriteGltfSceneToFile(&model, path, false, true, true, glb)) << path;
  return path;
}

// Tolerances: glTF stores float32 (u = 6e-8), so every value read back is the
// exact one rounded once, |x| u: translations of <= 3 units within 1e-6; a
// rotation's components within u, its angle to the exact one ~2 |dq| ~ 2 u rad
// = 1.4e-5 degrees (the double acos below adds 2 sqrt(2 eps) = 2.4e-6 degrees
// at worst): 1e-4 degrees. World positions after a write and a read back: the
// float32 rounding of each level's values carried down the chain, a few u of
// the largest magnitude: 1e-5 for the small model (<= ~5 units), 1e-4 for the
// real characters (<= ~200 units; measured 1.2e-7 to 1.6e-5, Fox the largest). A wrong key, joint or interpolation is off
// by far more (the keys here differ by 0.25-1 unit and 45 degrees).
double AngleDeg(const glm::dquat& a, const glm::dquat& b) {
  return glm::degrees(2.0 * std::acos(std::min(1.0, std::abs(glm::dot(a, b)))));
}

TEST(GltfTest, SkinListedChildrenFirstComesOutParentsFirst) {
  const std::string path = Save(SmallModel("LINEAR"), "small.gltf");
  const absl::StatusOr<Animation> a = ReadGltf(path, {});
  ASSERT_TRUE(a.ok()) << a.status();
  const Skeleton& s = a->skeleton;
  ASSERT_EQ(s.size(), 3);
  EXPECT_EQ(s.joints[0].name, "root");
  EXPECT_EQ(s.joints[1].name, "mid");
  EXPECT_EQ(s.joints[2].name, "tip");
  EXPECT_EQ(s.joints[0].parent, -1);
  EXPECT_EQ(s.joints[1].parent, 0);
  EXPECT_EQ(s.joints[2].parent, 1);
  // Rest rotations come from the nodes and are not identity.
  EXPECT_LT(AngleDeg(s.joints[0].rest.rotation, kRootRest), 1e-4);
  EXPECT_LT(AngleDeg(s.joints[1].rest.rotation, kMidRest), 1e-4);
  // The armature node above the root becomes root_parent.
  EXPECT_LT(AngleDeg(s.root_parent.rotation, kArmature), 1e-4);
  EXPECT_TRUE(a->motion.scales.empty());
}

TEST(GltfTest, ListGltfGivesSkinsAndDurations) {
  const std::string path = Save(SmallModel("LINEAR"), "small.glb");
  const absl::StatusOr<GltfContents> c = ListGltf(path);
  ASSERT_TRUE(c.ok()) << c.status();
  ASSERT_EQ(c->skins.size(), 1u);
  EXPECT_EQ(c->skins[0].name, "body");
  EXPECT_EQ(c->skins[0].joint_count, 3);
  ASSERT_EQ(c->animations.size(), 1u);
  EXPECT_EQ(c->animations[0].name, "move");
  EXPECT_DOUBLE_EQ(c->animations[0].duration_seconds, 2.0);
}

absl::StatusOr<Animation> ReadSmall(const std::string& interpolation) {
  GltfReadOptions options;
  options.fps = 4;
  return ReadGltf(Save(SmallModel(interpolation), "small.gltf"), options);
}

glm::dquat AboutY(double deg) { return glm::angleAxis(glm::radians(deg), glm::dvec3(0, 1, 0)); }

TEST(GltfTest, LinearSampling) {
  const absl::StatusOr<Animation> a = ReadSmall("LINEAR");
  ASSERT_TRUE(a.ok()) << a.status();
  const Motion& m = a->motion;
  ASSERT_EQ(m.frame_count(), 9);  // 0 .. 2 s at 4 fps
  EXPECT_NEAR(m.translation(1, 0).x, 0.25, 1e-6);
  EXPECT_NEAR(m.translation(6, 0).x, 2.0, 1e-6);  // t = 1.5, between 1 and 3
  EXPECT_NEAR(m.translation(6, 0).z, 1.0, 1e-6);
  EXPECT_LT(AngleDeg(m.rotation(2, 1), AboutY(45)), 1e-4);  // slerp halfway
  EXPECT_LT(AngleDeg(m.rotation(8, 1), AboutY(180)), 1e-4);
  // The tip is not animated and keeps its rest.
  EXPECT_NEAR(m.translation(5, 2).y, 1.0, 1e-6);
}

TEST(GltfTest, StepSampling) {
  const absl::StatusOr<Animation> a = ReadSmall("STEP");
  ASSERT_TRUE(a.ok()) << a.status();
  const Motion& m = a->motion;
  EXPECT_NEAR(m.translation(3, 0).x, 0.0, 1e-6);  // t = 0.75 holds key 0
  EXPECT_NEAR(m.translation(4, 0).x, 1.0, 1e-6);
  EXPECT_NEAR(m.translation(7, 0).x, 1.0, 1e-6);
  EXPECT_LT(AngleDeg(m.rotation(3, 1), AboutY(0)), 1e-4);
  EXPECT_LT(AngleDeg(m.rotation(5, 1), AboutY(90)), 1e-4);
}

TEST(GltfTest, CubicSplineSampling) {
  const absl::StatusOr<Animation> a = ReadSmall("CUBICSPLINE");
  ASSERT_TRUE(a.ok()) << a.status();
  const Motion& m = a->motion;
  // Hermite between key 0 (x 0, out-tangent 4) and key 1 (x 1, in-tangent 2),
  // dt = 1, at s = 0.25.
  const double s = 0.25, s2 = s * s, s3 = s2 * s;
  const double want = (s3 - 2 * s2 + s) * 4 + (-2 * s3 + 3 * s2) * 1 + (s3 - s2) * 2;
  EXPECT_NEAR(m.translation(1, 0).x, want, 1e-6);
  EXPECT_NEAR(m.translation(4, 0).x, 1.0, 1e-6);
  // Rotation with zero tangents: normalised smoothstep blend of the keys.
  const glm::dquat q = m.rotation(2, 1);
  EXPECT_NEAR(glm::length(q), 1.0, 1e-9);
  EXPECT_LT(AngleDeg(q, AboutY(45)), 1e-4);  // halfway, the blend is the slerp: rounding only
}

// --------------------------------------------------------- malformed input

void ExpectError(const absl::StatusOr<Animation>& a, absl::StatusCode code,
                 const std::vector<std::string>& parts) {
  ASSERT_FALSE(a.ok());
  EXPECT_EQ(a.status().code(), code) << a.status();
  for (const std::string& part : parts) {
    EXPECT_THAT(std::string(a.status().message()), HasSubstr(part));
  }
}

TEST(GltfTest, MissingFileIsNotFound) {
  const std::string path = testing::MakeTempDir() + "/nope.glb";
  ExpectError(ReadGltf(path, {}), absl::StatusCode::kNotFound, {path});
  EXPECT_EQ(ListGltf(path).status().code(), absl::StatusCode::kNotFound);
}

TEST(GltfTest, GarbageAndTruncatedFilesAreInvalid) {
  const std::string dir = testing::MakeTempDir();
  { std::ofstream(dir + "/garbage.gltf") << "{ this is not json"; }
  ExpectError(ReadGltf(dir + "/garbage.gltf", {}), absl::StatusCode::kInvalidArgument,
              {"garbage.gltf", "not a valid glTF"});
  const std::string glb = Save(SmallModel("LINEAR"), "small.glb");
  const auto size = fs::file_size(glb);
  fs::resize_file(glb, size / 2);
  ExpectError(ReadGltf(glb, {}), absl::StatusCode::kInvalidArgument, {"small.glb"});
  fs::resize_file(glb, 10);
  ExpectError(ReadGltf(glb, {}), absl::StatusCode::kInvalidArgument, {"small.glb"});
}

TEST(GltfTest, ChannelOnMissingNodeIsInvalid) {
  tinygltf::Model model = SmallModel("LINEAR");
  model.animations[0].channels[1].target_node = 99;
  ExpectError(ReadGltf(Save(model, "bad.gltf"), {}), absl::StatusCode::kInvalidArgument,
              {"animation 0 'move'", "channel 1", "node 99"});
}

TEST(GltfTest, AccessorCountMismatchIsInvalid) {
  tinygltf::Model model = SmallModel("LINEAR");
  const int output = model.animations[0].samplers[0].output;
  model.accessors[output].count = 2;
  ExpectError(ReadGltf(Save(model, "bad.gltf"), {}), absl::StatusCode::kInvalidArgument,
              {"'move'", "channel 0", absl::StrCat("output accessor ", output), "2 elements"});
}

TEST(GltfTest, NonIncreasingTimesAreInvalid) {
  tinygltf::Model model = SmallModel("LINEAR");
  model.animations[0].samplers[0].input =
      AddFloats(&model, {0.f, 1.f, 1.f}, TINYGLTF_TYPE_SCALAR, 3);
  ExpectError(ReadGltf(Save(model, "bad.gltf"), {}), absl::StatusCode::kInvalidArgument,
              {"'move'", "channel 0", "not strictly increasing"});
}

TEST(GltfTest, NonFiniteValueIsInvalid) {
  tinygltf::Model model = SmallModel("LINEAR");
  const int output = model.animations[0].samplers[0].output;
  auto& view = model.bufferViews[model.accessors[output].bufferView];
  const float nan = std::nanf("");
  std::memcpy(&model.buffers[0].data[view.byteOffset + 4], &nan, 4);
  ExpectError(ReadGltf(Save(model, "bad.gltf"), {}), absl::StatusCode::kInvalidArgument,
              {"channel 0", absl::StrCat("accessor ", output), "non-finite"});
}

TEST(GltfTest, AnimatedArmatureIsRefusedUnlessAtRest) {
  tinygltf::Model model = SmallModel("LINEAR");
  const int times = model.animations[0].samplers[0].input;
  const glm::dquat a = kArmature;
  std::vector<float> keys;
  for (int k = 0; k < 3; ++k) {
    for (double c : {a.x, a.y, a.z, a.w}) keys.push_back(static_cast<float>(c));
  }
  AddChannel(&model, 3, "rotation", times, AddFloats(&model, keys, TINYGLTF_TYPE_VEC4, 3),
             "LINEAR");
  EXPECT_TRUE(ReadGltf(Save(model, "rest.gltf"), {}).ok());  // keyed at its rest
  keys[0] = 0.5f;                                            // now it turns
  model.animations[0].samplers.back().output = AddFloats(&model, keys, TINYGLTF_TYPE_VEC4, 3);
  ExpectError(ReadGltf(Save(model, "moving.gltf"), {}), absl::StatusCode::kUnimplemented,
              {"channel 2", "node 3 'armature'"});
}

TEST(GltfTest, UnknownSkinOrAnimationIsNotFoundAndListsChoices) {
  const std::string path = Save(SmallModel("LINEAR"), "small.gltf");
  GltfReadOptions options;
  options.skin = "tail";
  ExpectError(ReadGltf(path, options), absl::StatusCode::kNotFound, {"'tail'", "0 'body'"});
  options.skin = "0";
  options.animation = "dance";
  ExpectError(ReadGltf(path, options), absl::StatusCode::kNotFound, {"'dance'", "0 'move'"});
  options.animation = "move";
  EXPECT_TRUE(ReadGltf(path, options).ok());
}

TEST(GltfTest, WriteRejectsUnknownExtension) {
  const absl::StatusOr<Animation> a = ReadSmall("LINEAR");
  ASSERT_TRUE(a.ok());
  const absl::Status s = WriteGltfSkeleton(*a, testing::MakeTempDir() + "/out.fbx");
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(s.message()), HasSubstr(".fbx"));
}

// ------------------------------------------------------------ round trips

// Largest distance between world joint positions of two animations, joints
// matched by name, over every frame; -1 when the shapes differ.
double MaxWorldError(const Animation& a, const Animation& b) {
  if (a.motion.frame_count() != b.motion.frame_count()) return -1;
  std::vector<int> b_of_a(a.skeleton.size());
  for (int j = 0; j < a.skeleton.size(); ++j) {
    b_of_a[j] = b.skeleton.Find(a.skeleton.joints[j].name);
    if (b_of_a[j] < 0) return -1;
  }
  const std::vector<glm::dvec3> pa = WorldPositions(a.skeleton, a.motion);
  const std::vector<glm::dvec3> pb = WorldPositions(b.skeleton, b.motion);
  double worst = 0;
  for (int f = 0; f < a.motion.frame_count(); ++f) {
    for (int j = 0; j < a.skeleton.size(); ++j) {
      worst = std::max(worst, glm::length(pa[f * a.skeleton.size() + j] -
                                          pb[f * b.skeleton.size() + b_of_a[j]]));
    }
  }
  return worst;
}

TEST(GltfTest, SmallModelRoundTrips) {
  for (const char* interp : {"LINEAR", "STEP", "CUBICSPLINE"}) {
    const std::string path = Save(SmallModel(interp), "small.glb");
    GltfReadOptions options;
    options.fps = 10;
    const absl::StatusOr<Animation> a = ReadGltf(path, options);
    ASSERT_TRUE(a.ok()) << a.status();
    const std::string dir = testing::MakeTempDir();
    ASSERT_TRUE(WriteGltfSkeleton(*a, dir + "/skel.gltf").ok());
    ASSERT_TRUE(WriteGltfOntoCharacter(*a, path, dir + "/onto.gltf").ok());
    const absl::StatusOr<Animation> skel = ReadGltf(dir + "/skel.gltf", options);
    ASSERT_TRUE(skel.ok()) << skel.status();
    options.animation = "retargeted";
    const absl::StatusOr<Animation> onto = ReadGltf(dir + "/onto.gltf", options);
    ASSERT_TRUE(onto.ok()) << onto.status();
    EXPECT_LT(MaxWorldError(*a, *skel), 1e-5) << interp;
    EXPECT_GE(MaxWorldError(*a, *skel), 0) << interp;
    EXPECT_LT(MaxWorldError(*a, *onto), 1e-5) << interp;
    EXPECT_GE(MaxWorldError(*a, *onto), 0) << interp;
    // The character's own clip is kept beside the new one.
    const absl::StatusOr<GltfContents> c = ListGltf(dir + "/onto.gltf");
    ASSERT_TRUE(c.ok());
    EXPECT_EQ(c->animations.size(), 2u);
  }
}

std::vector<std::string> SharedGltfFiles() {
  std::vector<std::string> files;
  for (const auto& e : fs::recursive_directory_iterator(testing::SharedDataDir() + "/gltf")) {
    const std::string ext = e.path().extension().string();
    if (e.is_regular_file() && (ext == ".glb" || ext == ".gltf")) files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  return files;
}

TEST(GltfSharedDataTest, EverySkinAndAnimationRoundTrips) {
  REQUIRE_SHARED_DATA();
  const auto files = SharedGltfFiles();
  ASSERT_GE(files.size(), 8u);
  const std::string dir = testing::MakeTempDir();
  for (const std::string& file : files) {
    const auto start = std::chrono::steady_clock::now();
    const absl::StatusOr<GltfContents> contents = ListGltf(file);
    ASSERT_TRUE(contents.ok()) << contents.status();
    ASSERT_FALSE(contents->skins.empty()) << file;
    const std::string ext = fs::path(file).extension().string();
    double worst = 0;
    int frames = 0;
    for (size_t s = 0; s < contents->skins.size(); ++s) {
      for (size_t an = 0; an < std::max<size_t>(1, contents->animations.size()); ++an) {
        GltfReadOptions options;
        options.skin = std::to_string(s);
        if (!contents->animations.empty()) options.animation = std::to_string(an);
        const absl::StatusOr<Animation> a = ReadGltf(file, options);
        ASSERT_TRUE(a.ok()) << a.status();
        frames += a->motion.frame_count();
        const std::string skel = dir + "/skel.gltf", onto = dir + "/onto" + ext;
        ASSERT_TRUE(WriteGltfSkeleton(*a, skel).ok()) << file;
        const absl::Status written = WriteGltfOntoCharacter(*a, file, onto);
        ASSERT_TRUE(written.ok()) << written;
        GltfReadOptions back;
        const absl::StatusOr<Animation> b1 = ReadGltf(skel, back);
        ASSERT_TRUE(b1.ok()) << b1.status();
        back.skin = options.skin;
        back.animation = "retargeted";
        const absl::StatusOr<Animation> b2 = ReadGltf(onto, back);
        ASSERT_TRUE(b2.ok()) << b2.status();
        const double e1 = MaxWorldError(*a, *b1), e2 = MaxWorldError(*a, *b2);
        EXPECT_GE(e1, 0) << file << " skin " << s << " animation " << an;
        EXPECT_GE(e2, 0) << file << " skin " << s << " animation " << an;
        EXPECT_LT(e1, 1e-4) << file << " skin " << s << " animation " << an;
        EXPECT_LT(e2, 1e-4) << file << " skin " << s << " animation " << an;
        worst = std::max({worst, e1, e2});
      }
    }
    const double ms =
        std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - start).count();
    std::printf("%-40s skins %zu (joints %d) animations %zu frames %d max error %.3g (%.0f ms)\n",
                fs::path(file).lexically_relative(testing::SharedDataDir() + "/gltf").c_str(),
                contents->skins.size(), contents->skins[0].joint_count, contents->animations.size(),
                frames, worst, ms);
  }
}

// World rest position of the joint named `name` after any "prefix:".
glm::dvec3 RestPosition(const Skeleton& s, const std::string& name) {
  const std::vector<Transform> world = RestWorld(s);
  for (int j = 0; j < s.size(); ++j) {
    if (StripNamespace(s.joints[j].name) == name) return world[j].translation;
  }
  ADD_FAILURE() << "no joint " << name;
  return {};
}

// Xbot and Ybot armatures use different up axes; root_parent carries each
// armature transform, so both stand upright along +Y in the scene frame.
TEST(GltfSharedDataTest, XbotAndYbotStandUprightAlongY) {
  REQUIRE_SHARED_DATA();
  const std::string dir = testing::SharedDataDir() + "/gltf/";
  for (const char* file : {"xbot-ybot-dance/Xbot.glb", "xbot-ybot-dance/Ybot.glb",
                           "Xbot-threejs.glb", "Michelle.glb"}) {
    const absl::StatusOr<Animation> a = ReadGltf(dir + file, {});
    ASSERT_TRUE(a.ok()) << a.status();
    const glm::dvec3 up = RestPosition(a->skeleton, "Head") - RestPosition(a->skeleton, "Hips");
    EXPECT_GT(up.y, 0.9 * glm::length(up)) << file;
    const glm::dquat& r = a->skeleton.root_parent.rotation;
    std::printf(
        "%-26s root_parent rotation (w x y z) %.3f %.3f %.3f %.3f scale %.3g, head-hips "
        "(%.3f %.3f %.3f)\n",
        file, r.w, r.x, r.y, r.z, a->skeleton.root_parent.scale.x, up.x, up.y, up.z);
  }
}

TEST(GltfSharedDataTest, BrainStemJointsGetNodeNames) {
  REQUIRE_SHARED_DATA();
  const absl::StatusOr<Animation> a =
      ReadGltf(testing::SharedDataDir() + "/gltf/BrainStem.glb", {});
  ASSERT_TRUE(a.ok()) << a.status();
  EXPECT_TRUE(a->skeleton.Validate().ok());
  int synthesized = 0;
  for (const Joint& j : a->skeleton.joints) synthesized += j.name.rfind("joint_", 0) == 0;
  EXPECT_GT(synthesized, 0);
}

}  // namespace
}  // namespace retarget
