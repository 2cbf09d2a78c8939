// Tests of proto/convert/proto_convert.cc: round trips and every validation error.
#include "proto/convert/proto_convert.h"

#include <cmath>
#include <limits>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>

#include "model/core/procedural.h"

namespace retarget {
namespace {

// Tolerances: the wire carries float32 (u = 6e-8), each value rounded once:
// translations of <= ~200 cm within 1.2e-5 (1e-4), the root parent's of <= 3
// within 2e-7 (1e-6) and its 0.01 scale within 6e-10 (1e-8); unit quaternion
// components within u, so |q1.q2| within a few u of 1 (1e-6); a decoded
// rotation is normalised in double (1e-12). A wrong joint, order or unit is far
// larger.

using ::testing::HasSubstr;

Skeleton Humanoid() { return MakeHumanoid(HumanoidProportions()); }

v1::Skeleton ValidProto() { return *SkeletonToProto(Humanoid()); }

void ExpectInvalid(const v1::Skeleton& proto, const std::string& substring) {
  auto result = SkeletonFromProto(proto, "source");
  ASSERT_FALSE(result.ok()) << "expected an error containing " << substring;
  EXPECT_EQ(result.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(result.status().message()), HasSubstr(substring));
}

TEST(ClientProtoConvert, SkeletonRoundTrip) {
  Skeleton skeleton = Humanoid();
  skeleton.joints[3].rest.rotation = glm::normalize(glm::dquat(0.9, 0.1, 0.2, 0.3));
  skeleton.joints[4].rest.scale = glm::dvec3(1.5, 2.0, 0.5);
  skeleton.root_parent.translation = glm::dvec3(1, 2, 3);
  skeleton.root_parent.rotation = glm::normalize(glm::dquat(0.7, 0.7, 0, 0));
  skeleton.root_parent.scale = glm::dvec3(0.01);
  auto proto = SkeletonToProto(skeleton);
  ASSERT_TRUE(proto.ok()) << proto.status();
  auto back = SkeletonFromProto(*proto);
  ASSERT_TRUE(back.ok()) << back.status();
  ASSERT_EQ(back->size(), skeleton.size());
  for (int j = 0; j < skeleton.size(); ++j) {
    const Joint& a = skeleton.joints[j];
    const Joint& b = back->joints[j];
    EXPECT_EQ(a.name, b.name);
    EXPECT_EQ(a.parent, b.parent);
    EXPECT_NEAR(glm::length(a.rest.translation - b.rest.translation), 0.0, 1e-4);
    EXPECT_NEAR(std::abs(glm::dot(a.rest.rotation, b.rest.rotation)), 1.0, 1e-6);
    EXPECT_NEAR(glm::length(a.rest.scale - b.rest.scale), 0.0, 1e-6);
  }
  EXPECT_NEAR(glm::length(back->root_parent.translation - glm::dvec3(1, 2, 3)), 0.0, 1e-6);
  EXPECT_NEAR(std::abs(glm::dot(back->root_parent.rotation, skeleton.root_parent.rotation)), 1.0,
              1e-6);
  EXPECT_NEAR(back->root_parent.scale.y, 0.01, 1e-8);
}

TEST(ClientProtoConvert, UnsetFieldsAreDefaults) {
  v1::Skeleton proto;
  v1::Joint* root = proto.add_joints();
  root->set_name("root");
  root->set_parent(-1);
  v1::Joint* child = proto.add_joints();
  child->set_name("child");
  child->set_parent(0);
  child->mutable_rest_translation()->set_y(5);
  auto skeleton = SkeletonFromProto(proto);
  ASSERT_TRUE(skeleton.ok()) << skeleton.status();
  EXPECT_EQ(skeleton->joints[1].rest.rotation, glm::dquat(1, 0, 0, 0));
  EXPECT_EQ(skeleton->joints[1].rest.scale, glm::dvec3(1.0));
  EXPECT_EQ(skeleton->joints[1].rest.translation, glm::dvec3(0, 5, 0));
  EXPECT_EQ(skeleton->root_parent.scale, glm::dvec3(1.0));
  EXPECT_EQ(skeleton->root_parent.rotation, glm::dquat(1, 0, 0, 0));
}

TEST(ClientProtoConvert, RotationsAreNormalised) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(2)->mutable_rest_rotation()->set_w(2.0f);
  auto skeleton = SkeletonFromProto(proto);
  ASSERT_TRUE(skeleton.ok()) << skeleton.status();
  EXPECT_NEAR(glm::length(skeleton->joints[2].rest.rotation), 1.0, 1e-12);
}

TEST(ClientProtoConvert, EmptySkeleton) {
  ExpectInvalid(v1::Skeleton(), "source: joints is empty");
}

TEST(ClientProtoConvert, EmptyName) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(3)->set_name("");
  ExpectInvalid(proto, "source.joints[3].name: is empty");
}

TEST(ClientProtoConvert, DuplicateName) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(3)->set_name(proto.joints(1).name());
  ExpectInvalid(proto, "source.joints[3].name: '" + proto.joints(1).name() + "' is used");
}

TEST(ClientProtoConvert, ParentAfterChild) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(2)->set_parent(5);
  ExpectInvalid(proto, "source.joints[2].parent: 5 is not -1 or the index of an earlier joint");
}

TEST(ClientProtoConvert, ParentSelf) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(2)->set_parent(2);
  ExpectInvalid(proto, "source.joints[2].parent: 2");
}

TEST(ClientProtoConvert, ParentBelowMinusOne) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(1)->set_parent(-2);
  ExpectInvalid(proto, "source.joints[1].parent: -2");
}

TEST(ClientProtoConvert, NonFiniteTranslation) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(4)->mutable_rest_translation()->set_y(std::nanf(""));
  ExpectInvalid(proto, "source.joints[4].rest_translation: has a non-finite component");
}

TEST(ClientProtoConvert, ZeroRotation) {
  v1::Skeleton proto = ValidProto();
  *proto.mutable_joints(4)->mutable_rest_rotation() = v1::Quat();
  ExpectInvalid(proto, "source.joints[4].rest_rotation: is a zero-length quaternion");
}

TEST(ClientProtoConvert, NonFiniteRotation) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(4)->mutable_rest_rotation()->set_x(std::numeric_limits<float>::infinity());
  ExpectInvalid(proto, "source.joints[4].rest_rotation: has a non-finite component");
}

TEST(ClientProtoConvert, NonPositiveScale) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(4)->mutable_rest_scale()->set_z(0.0f);
  ExpectInvalid(proto, "source.joints[4].rest_scale: (1, 1, 0) is not positive");
}

TEST(ClientProtoConvert, NonFiniteScale) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_joints(4)->mutable_rest_scale()->set_z(std::nanf(""));
  ExpectInvalid(proto, "source.joints[4].rest_scale: has a non-finite component");
}

TEST(ClientProtoConvert, RootParentTranslation) {
  v1::Skeleton proto = ValidProto();
  proto.mutable_root_parent_translation()->set_x(std::nanf(""));
  ExpectInvalid(proto, "source.root_parent_translation: has a non-finite component");
}

TEST(ClientProtoConvert, RootParentRotation) {
  v1::Skeleton proto = ValidProto();
  *proto.mutable_root_parent_rotation() = v1::Quat();
  ExpectInvalid(proto, "source.root_parent_rotation: is a zero-length quaternion");
}

TEST(ClientProtoConvert, RootParentScale) {
  v1::Skeleton proto = ValidProto();
  proto.set_root_parent_scale(-1.0f);
  ExpectInvalid(proto, "source.root_parent_scale: -1 is not positive");
}

TEST(ClientProtoConvert, ToProtoRefusesNonUniformRootScale) {
  Skeleton skeleton = Humanoid();
  skeleton.root_parent.scale = glm::dvec3(1, 2, 1);
  auto proto = SkeletonToProto(skeleton);
  ASSERT_FALSE(proto.ok());
  EXPECT_THAT(std::string(proto.status().message()), HasSubstr("not uniform"));
}

TEST(ClientProtoConvert, ToProtoRefusesInvalidSkeleton) {
  Skeleton skeleton = Humanoid();
  skeleton.joints[2].name = skeleton.joints[1].name;
  EXPECT_FALSE(SkeletonToProto(skeleton).ok());
}

TEST(ClientProtoConvert, FrameRoundTrip) {
  const Skeleton skeleton = Humanoid();
  auto motion = MakeProceduralMotion(skeleton, "walk", 10, 30.0);
  ASSERT_TRUE(motion.ok()) << motion.status();
  Motion back;
  for (int f = 0; f < motion->frame_count(); ++f) {
    const v1::Frame frame = FrameToProto(*motion, f, 100 + f, 5000 + f);
    EXPECT_EQ(frame.index(), 100 + f);
    EXPECT_EQ(frame.capture_time_us(), 5000 + f);
    EXPECT_EQ(frame.rotations_size(), skeleton.size());
    ASSERT_TRUE(FrameFromProto(frame, skeleton, &back).ok());
  }
  ASSERT_TRUE(back.Validate(skeleton).ok());
  ASSERT_EQ(back.frame_count(), motion->frame_count());
  for (int f = 0; f < back.frame_count(); ++f) {
    EXPECT_NEAR(glm::length(back.translation(f, 0) - motion->translation(f, 0)), 0.0, 1e-4);
    for (int j = 0; j < skeleton.size(); ++j) {
      EXPECT_NEAR(std::abs(glm::dot(back.rotation(f, j), motion->rotation(f, j))), 1.0, 1e-6);
      if (j > 0) {
        EXPECT_EQ(back.translation(f, j), skeleton.joints[j].rest.translation);
      }
    }
  }
}

TEST(ClientProtoConvert, RetargetedFrameRoundTrip) {
  const Skeleton skeleton = Humanoid();
  const Motion motion = RestMotion(skeleton, 2, 30.0);
  const v1::RetargetedFrame frame = RetargetedFrameToProto(motion, 1, 7, 9);
  EXPECT_EQ(frame.input_index(), 7);
  EXPECT_EQ(frame.capture_time_us(), 9);
  Motion back;
  ASSERT_TRUE(FrameFromProto(frame, skeleton, &back).ok());
  EXPECT_EQ(back.frame_count(), 1);
  EXPECT_EQ(back.joint_count, skeleton.size());
}

// Into a message that held another answer (more joints, skipped indices): the
// same bytes as a fresh message, so a server may answer a stream into one message.
TEST(ClientProtoConvert, RetargetedFrameIntoAUsedMessageEqualsAFreshOne) {
  const Skeleton skeleton = Humanoid();
  const Motion motion = *MakeProceduralMotion(skeleton, "walk", 3, 30.0);
  Skeleton bigger = skeleton;
  Joint extra;
  extra.name = "Extra";
  extra.parent = 0;
  bigger.joints.push_back(extra);
  v1::RetargetedFrame reused;
  RetargetedFrameToProto(RestMotion(bigger, 1, 30.0), 0, 1, 2, &reused);
  reused.add_skipped_input_indices(5);
  reused.set_server_latency_us(77);
  reused.add_joint_translations()->set_joint(1);
  // Every field is set before the reuse, so a field added to the message later
  // fails here until the reuse is shown to reset it too.
  const google::protobuf::Descriptor* descriptor = reused.GetDescriptor();
  const google::protobuf::Reflection* reflection = reused.GetReflection();
  for (int i = 0; i < descriptor->field_count(); ++i) {
    const google::protobuf::FieldDescriptor* field = descriptor->field(i);
    EXPECT_TRUE(field->is_repeated() ? reflection->FieldSize(reused, field) > 0
                                     : reflection->HasField(reused, field))
        << field->name() << " is not set before the reuse";
  }
  RetargetedFrameToProto(motion, 2, 7, 9, &reused);
  EXPECT_EQ(reused.SerializeAsString(), RetargetedFrameToProto(motion, 2, 7, 9).SerializeAsString());
  EXPECT_EQ(reused.rotations_size(), skeleton.size());
  EXPECT_EQ(reused.skipped_input_indices_size(), 0);
  EXPECT_EQ(reused.joint_translations_size(), 0);
}

// The field's name made only for an error says the same as the one given whole.
TEST(ClientProtoConvert, FrameFieldNameMadeOnlyForAnError) {
  const Skeleton skeleton = Humanoid();
  v1::Frame frame = FrameToProto(RestMotion(skeleton, 1, 30.0), 0, 0, 0);
  int made = 0;
  Motion motion;
  ASSERT_TRUE(FrameFromProto(frame, skeleton, &motion, [&] {
                ++made;
                return std::string("frame[index 4]");
              }).ok());
  EXPECT_EQ(made, 0);  // a valid frame formats no name
  frame.mutable_rotations(3)->set_x(std::nanf(""));
  const absl::Status lazy = FrameFromProto(frame, skeleton, &motion, [&] {
    ++made;
    return std::string("frame[index 4]");
  });
  const absl::Status whole = FrameFromProto(frame, skeleton, &motion, "frame[index 4]");
  EXPECT_EQ(made, 1);
  EXPECT_EQ(lazy, whole);
  EXPECT_THAT(std::string(lazy.message()),
              HasSubstr("frame[index 4].rotations[3] (joint '" + skeleton.joints[3].name + "')"));
}

// Joints other than the root whose translation leaves the rest (a 6-channel
// BVH, hips under a ground root) travel with the skeleton given, and come back.
TEST(ClientProtoConvert, JointTranslationsTravelWhereTheyLeaveTheRest) {
  const Skeleton skeleton = Humanoid();
  Motion moved = RestMotion(skeleton, 1, 30.0);
  moved.translation(0, 3) += glm::dvec3(1.0, 2.0, 3.0);
  EXPECT_EQ(FrameToProto(moved, 0, 0, 0).joint_translations_size(), 0);  // no skeleton: none
  const v1::Frame frame = FrameToProto(moved, 0, 0, 0, &skeleton);
  ASSERT_EQ(frame.joint_translations_size(), 1);
  EXPECT_EQ(frame.joint_translations(0).joint(), 3);
  Motion back;
  ASSERT_TRUE(FrameFromProto(frame, skeleton, &back, "frame").ok());
  EXPECT_NEAR(glm::length(back.translation(0, 3) - moved.translation(0, 3)), 0.0, 1e-5);
  EXPECT_EQ(back.translation(0, 4), skeleton.joints[4].rest.translation);
}

TEST(ClientProtoConvert, BadJointTranslationsAreRefusedNamingTheEntry) {
  const Skeleton skeleton = Humanoid();
  v1::Frame frame = FrameToProto(RestMotion(skeleton, 1, 30.0), 0, 0, 0);
  // The root's own (it has root_translation), one past the last joint, negative.
  for (int joint : {0, skeleton.size(), -1}) {
    v1::Frame bad = frame;
    bad.add_joint_translations()->set_joint(joint);
    Motion motion = RestMotion(skeleton, 1, 30.0);
    const absl::Status status = FrameFromProto(bad, skeleton, &motion, "frames[5]");
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(status.message()),
                HasSubstr("frames[5]: joint_translations[0].joint: " + std::to_string(joint) +
                          " is not a joint"));
    EXPECT_EQ(motion.frame_count(), 1);  // left as it was
    EXPECT_EQ(motion.translations.size(), static_cast<size_t>(skeleton.size()));
  }
  v1::Frame nan = frame;
  auto* entry = nan.add_joint_translations();
  entry->set_joint(2);
  entry->mutable_translation()->set_y(std::nanf(""));
  Motion motion;
  EXPECT_THAT(std::string(FrameFromProto(nan, skeleton, &motion, "frames[5]").message()),
              HasSubstr("frames[5].joint_translations[0]"));
  // More entries than joints are refused before any is read.
  v1::Frame many = frame;
  for (int i = 0; i < skeleton.size(); ++i) many.add_joint_translations()->set_joint(1);
  EXPECT_THAT(std::string(FrameFromProto(many, skeleton, &motion, "frames[5]").message()),
              HasSubstr("22 entries for a skeleton of 22 joints"));
}

TEST(ClientProtoConvert, FrameWrongRotationCount) {
  const Skeleton skeleton = Humanoid();
  v1::Frame frame = FrameToProto(RestMotion(skeleton, 1, 30.0), 0, 0, 0);
  frame.mutable_rotations()->RemoveLast();
  Motion motion;
  const absl::Status status = FrameFromProto(frame, skeleton, &motion, "frames[12]");
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(status.message()),
              HasSubstr("frames[12]: rotations: 21 rotations for a skeleton of 22 joints"));
  EXPECT_EQ(motion.frame_count(), 0);
}

TEST(ClientProtoConvert, FrameZeroRotation) {
  const Skeleton skeleton = Humanoid();
  v1::Frame frame = FrameToProto(RestMotion(skeleton, 1, 30.0), 0, 0, 0);
  *frame.mutable_rotations(3) = v1::Quat();
  // A motion with a good frame already: the bad one leaves it as it was.
  Motion motion = RestMotion(skeleton, 1, 30.0);
  const absl::Status status = FrameFromProto(frame, skeleton, &motion, "frames[2]");
  EXPECT_THAT(std::string(status.message()),
              HasSubstr("frames[2].rotations[3] (joint '" + skeleton.joints[3].name +
                        "'): is a zero-length quaternion"));
  EXPECT_EQ(motion.frame_count(), 1);
  EXPECT_EQ(motion.rotations.size(), static_cast<size_t>(skeleton.size()));
  EXPECT_EQ(motion.translations.size(), static_cast<size_t>(skeleton.size()));
}

TEST(ClientProtoConvert, FrameNonFiniteRoot) {
  const Skeleton skeleton = Humanoid();
  v1::Frame frame = FrameToProto(RestMotion(skeleton, 1, 30.0), 0, 0, 0);
  frame.mutable_root_translation()->set_z(std::nanf(""));
  Motion motion;
  const absl::Status status = FrameFromProto(frame, skeleton, &motion);
  EXPECT_THAT(std::string(status.message()),
              HasSubstr("frame.root_translation: has a non-finite component"));
}

TEST(ClientProtoConvert, FrameMotionOfAnotherSkeleton) {
  const Skeleton skeleton = Humanoid();
  v1::Frame frame = FrameToProto(RestMotion(skeleton, 1, 30.0), 0, 0, 0);
  Motion motion;
  motion.joint_count = 5;
  const absl::Status status = FrameFromProto(frame, skeleton, &motion);
  EXPECT_THAT(std::string(status.message()),
              HasSubstr("the motion has 5 joints per frame but the skeleton has 22"));
}

}  // namespace
}  // namespace retarget
