#include "model/checkpoint/manifest.h"

#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace retarget {
namespace {

using nlohmann::json;
using ::testing::HasSubstr;

Manifest ExampleManifest() {
  Manifest m;
  m.model_name = "nkn-test";
  m.version = 3;
  m.variant = "nkn";
  m.network_config = {{"hidden", 512}, {"layers", 1}};
  Skeleton skeleton;
  Joint hips;
  hips.name = "Hips";
  hips.rest.translation = glm::dvec3(0.0, 1.0, 0.0);
  Joint spine;
  spine.name = "Spine";
  spine.parent = 0;
  spine.rest.translation = glm::dvec3(0.0, 0.1, 0.0);
  spine.rest.rotation = glm::dquat(0.5, 0.5, 0.5, 0.5);
  spine.rest.scale = glm::dvec3(2.0);
  skeleton.joints = {hips, spine};
  skeleton.root_parent.scale = glm::dvec3(0.01);
  m.target.any = false;
  m.target.name = "peer-san";
  m.target.skeleton = skeleton;
  m.target.joint_map = {{"Hips", "Hips"}, {"Spine", "Spine"}};
  m.normalization.pose_mean[4] = 0.25;
  m.normalization.velocity_std[2] = 3.0;
  m.training_step = 12345;
  m.data = {{"characters", {"a", "b"}}, {"held_out", {"walk"}}, {"fps", 30}};
  m.validation_scores = {{"mse", 0.5}};
  m.weights_sha256 = std::string(64, 'a');
  m.weights_size_bytes = 42;
  m.created_at = "2024-05-01T12:00:00Z";
  return m;
}

TEST(ManifestTest, RoundTrip) {
  const Manifest m = ExampleManifest();
  const json j = ManifestToJson(m);
  EXPECT_EQ(j["source"], "any");
  absl::StatusOr<Manifest> back = ManifestFromText(j.dump(2), "manifest.json");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(ManifestToJson(*back), j);
  EXPECT_TRUE(back->source.any);
  ASSERT_FALSE(back->target.any);
  EXPECT_EQ(back->target.name, "peer-san");
  ASSERT_EQ(back->target.skeleton.size(), 2);
  EXPECT_EQ(back->target.skeleton.joints[1].parent, 0);
  EXPECT_EQ(back->target.skeleton.joints[1].rest.rotation, glm::dquat(0.5, 0.5, 0.5, 0.5));
  EXPECT_EQ(back->target.skeleton.joints[1].rest.scale, glm::dvec3(2.0));
  EXPECT_EQ(back->target.skeleton.root_parent.scale, glm::dvec3(0.01));
  EXPECT_EQ(back->target.joint_map.at("Spine"), "Spine");
  EXPECT_EQ(back->normalization.pose_mean[4], 0.25);
  EXPECT_EQ(back->normalization.velocity_std[2], 3.0);
  EXPECT_EQ(back->training_step, 12345);
  EXPECT_EQ(back->data["fps"], 30);
  EXPECT_EQ(back->network_config["hidden"], 512);
  EXPECT_EQ(back->weights_file, "weights.pt");
}

// Every required field, removed, gives InvalidArgument naming it and the file.
TEST(ManifestTest, MissingFieldsAreNamed) {
  const json full = ManifestToJson(ExampleManifest());
  for (const auto& [field, value] : full.items()) {
    json j = full;
    j.erase(field);
    const absl::Status status = ManifestFromJson(j, "/m/x/3/manifest.json").status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << field;
    EXPECT_THAT(status.message(), HasSubstr("/m/x/3/manifest.json")) << field;
    EXPECT_THAT(status.message(), HasSubstr("'" + field + "'")) << status.message();
  }
}

TEST(ManifestTest, IllTypedFieldsAreNamed) {
  const json full = ManifestToJson(ExampleManifest());
  const std::vector<std::pair<std::string, json>> cases = {{"model_name", 7},
                                                           {"model_name", "../evil"},
                                                           {"version", "3"},
                                                           {"version", 0},
                                                           {"variant", json::array()},
                                                           {"network_config", "x"},
                                                           {"source", 1},
                                                           {"source", "some"},
                                                           {"normalization", "x"},
                                                           {"training_step", 1.5},
                                                           {"data", json::array()},
                                                           {"validation_scores", 3},
                                                           {"weights_file", "../w.pt"},
                                                           {"weights_file", "manifest.json"},
                                                           {"weights_sha256", "abc"},
                                                           {"weights_size_bytes", -1},
                                                           {"created_at", 5},
                                                           {"format", "other"},
                                                           {"format_version", "1"}};
  for (const auto& [field, value] : cases) {
    json j = full;
    j[field] = value;
    const absl::Status status = ManifestFromJson(j, "m.json").status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << field << " = " << value;
    EXPECT_THAT(status.message(), HasSubstr("'" + field + "'")) << status.message();
  }
}

TEST(ManifestTest, BadSkeletonAndJointMapAreNamed) {
  json j = ManifestToJson(ExampleManifest());
  j["target"]["joints"][1]["parent"] = 5;
  EXPECT_THAT(ManifestFromJson(j, "m.json").status().message(),
              HasSubstr("'target.joints[1].parent'"));
  j = ManifestToJson(ExampleManifest());
  j["target"]["joints"][1]["offset"] = json::array({1, 2});
  EXPECT_THAT(ManifestFromJson(j, "m.json").status().message(),
              HasSubstr("'target.joints[1].offset'"));
  j = ManifestToJson(ExampleManifest());
  j["target"]["joint_map"]["Spine"] = "Nope";
  EXPECT_THAT(ManifestFromJson(j, "m.json").status().message(),
              HasSubstr("'target.joint_map.Spine'"));
  j = ManifestToJson(ExampleManifest());
  j["target"]["joint_map"]["Tail"] = "Spine";
  EXPECT_THAT(ManifestFromJson(j, "m.json").status().message(),
              HasSubstr("'target.joint_map.Tail'"));
  j = ManifestToJson(ExampleManifest());
  j["normalization"]["pose_std"][0] = -1.0;
  const absl::Status status = ManifestFromJson(j, "m.json").status();
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(status.message(), HasSubstr("normalization"));
  EXPECT_THAT(status.message(), HasSubstr("pose_std"));
}

TEST(ManifestTest, UnsupportedFormatVersionIsFailedPrecondition) {
  json j = ManifestToJson(ExampleManifest());
  j["format_version"] = kManifestFormatVersion + 1;
  const absl::Status status = ManifestFromJson(j, "m.json").status();
  EXPECT_EQ(status.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(status.message(), HasSubstr("format_version 2"));
}

TEST(ManifestTest, MalformedTextIsInvalidArgument) {
  EXPECT_EQ(ManifestFromText("{\"format\": ", "m.json").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(ManifestFromText("[]", "m.json").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(ManifestTest, JointMapNames) {
  Skeleton skeleton;
  Joint hips;
  hips.name = "mixamorig:Hips";
  skeleton.joints = {hips};
  JointMap map;
  map.bindings[kHips].joint = 0;
  map.bindings[kSpine].joint = 0;
  map.bindings[kSpine].synthesized = true;
  const auto names = JointMapNames(skeleton, map);
  EXPECT_EQ(names.size(), 2u);
  EXPECT_EQ(names.at("Hips"), "mixamorig:Hips");
  const SkeletonSpec spec = SkeletonSpec::Fixed("x", skeleton, map);
  EXPECT_FALSE(spec.any);
  EXPECT_EQ(spec.joint_map.at("Spine"), "mixamorig:Hips");
}

}  // namespace
}  // namespace retarget
