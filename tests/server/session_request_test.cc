#include "server/session_request.h"

#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include "model/core/foot_planting.h"
#include "model/core/procedural.h"
#include "proto/convert/proto_convert.h"

namespace retarget {
namespace {

using ::testing::HasSubstr;

v1::OpenSession HumanoidOpen() {
  v1::OpenSession open;
  *open.mutable_source() = *SkeletonToProto(MakeHumanoid(HumanoidProportions{}));
  return open;
}

TEST(SessionRequestTest, DecodesSourceFpsAndNoTarget) {
  v1::OpenSession open = HumanoidOpen();
  const absl::StatusOr<SessionRequest> request = DecodeSessionRequest(open, "open", 512);
  ASSERT_TRUE(request.ok()) << request.status();
  EXPECT_EQ(request->fps, 30.0);  // unset
  EXPECT_FALSE(request->has_target());
  EXPECT_EQ(request->source.size(), open.source().joints_size());
  EXPECT_EQ(request->plant_feet, kPlantFeetByDefault);
  open.set_fps(120.0);
  open.set_contacts(v1::FOOT_CONTACTS_ON);
  *open.mutable_target() = open.source();
  const absl::StatusOr<SessionRequest> onto = DecodeSessionRequest(open, "open", 512);
  ASSERT_TRUE(onto.ok()) << onto.status();
  EXPECT_EQ(onto->fps, 120.0);
  EXPECT_TRUE(onto->has_target());
  EXPECT_TRUE(onto->plant_feet);
}

TEST(SessionRequestTest, TooManyJointsNameTheLimitBeforeDecoding) {
  v1::OpenSession open = HumanoidOpen();
  *open.mutable_target() = open.source();
  open.mutable_target()->mutable_joints(0)->set_parent(5);  // invalid, but counted first
  const int joints = open.source().joints_size();
  const absl::StatusOr<SessionRequest> request = DecodeSessionRequest(open, "open", joints - 1);
  EXPECT_EQ(request.status().code(), absl::StatusCode::kResourceExhausted);
  EXPECT_THAT(std::string(request.status().message()), HasSubstr("open.source"));
  EXPECT_THAT(std::string(request.status().message()), HasSubstr("--max-joints"));
}

TEST(SessionRequestTest, BadValuesNameTheirField) {
  const struct {
    void (*spoil)(v1::OpenSession*);
    const char* field;
  } cases[] = {
      {[](v1::OpenSession* o) { o->set_fps(-1.0); }, "session.fps"},
      {[](v1::OpenSession* o) { o->set_fps(5000.0); }, "session.fps"},
      {[](v1::OpenSession* o) { o->set_contacts(static_cast<v1::FootContacts>(9)); },
       "session.contacts"},
      {[](v1::OpenSession* o) { o->set_queue_policy(static_cast<v1::QueuePolicy>(7)); },
       "session.queue_policy"},
      {[](v1::OpenSession* o) { o->mutable_source()->mutable_joints(3)->set_parent(7); },
       "session.source.joints[3].parent"},
      {[](v1::OpenSession* o) {
         *o->mutable_target() = o->source();
         o->mutable_target()->mutable_joints(0)->set_name("");
       },
       "session.target.joints[0]"},
  };
  for (const auto& c : cases) {
    v1::OpenSession open = HumanoidOpen();
    c.spoil(&open);
    const absl::StatusOr<SessionRequest> request = DecodeSessionRequest(open, "session", 512);
    EXPECT_EQ(request.status().code(), absl::StatusCode::kInvalidArgument) << c.field;
    EXPECT_THAT(std::string(request.status().message()), HasSubstr(c.field));
  }
}

TEST(SessionRequestTest, MappingErrorsNameTheMessageFieldNotTheCliFlag) {
  const Skeleton humanoid = MakeHumanoid(HumanoidProportions{});
  google::protobuf::Map<std::string, std::string> sent;
  sent["Head"] = "NoSuchJoint";
  const absl::StatusOr<JointMap> map = MapSessionSkeleton(
      humanoid, SkeletonSpec::Any(), sent, "open.source", "open.source_joint_map");
  ASSERT_FALSE(map.ok());
  EXPECT_EQ(map.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(map.status().message()), HasSubstr("open.source"));
  EXPECT_THAT(std::string(map.status().message()), ::testing::Not(HasSubstr("--joint-map")));
  EXPECT_TRUE(MapSessionSkeleton(humanoid, SkeletonSpec::Any(), {}, "open.source",
                                 "open.source_joint_map")
                  .ok());
}

}  // namespace
}  // namespace retarget
