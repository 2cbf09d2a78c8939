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
      // A tiny rate overflowed the answer deadline (1 / fps in microseconds).
      {[](v1::OpenSession* o) { o->set_fps(1e-300); }, "session.fps"},
      {[](v1::OpenSession* o) { o->set_fps(0.5); }, "session.fps"},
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

// Names and joint maps are bounded before anything is decoded or copied, and
// the errors name the field and the limit and quote a bounded part of the
// client's string.
TEST(SessionRequestTest, LongNamesAndLargeJointMapsAreRefusedNamingTheFieldAndTheLimit) {
  const std::string long_name(15000, 'x');
  const struct {
    void (*spoil)(v1::OpenSession*, const std::string&);
    absl::StatusCode code;
    const char* field;
    const char* limit;
  } cases[] = {
      {[](v1::OpenSession* o, const std::string& n) {
         o->mutable_source()->mutable_joints(2)->set_name(n);
       },
       absl::StatusCode::kResourceExhausted, "open.source.joints[2].name", "256 bytes"},
      {[](v1::OpenSession* o, const std::string& n) {
         *o->mutable_target() = o->source();
         o->mutable_target()->mutable_joints(0)->set_parent(5);  // bad too, but sizes come first
         o->mutable_target()->mutable_joints(4)->set_name(n);
       },
       absl::StatusCode::kResourceExhausted, "open.target.joints[4].name", "256 bytes"},
      {[](v1::OpenSession* o, const std::string& n) { o->set_model(n + n); },
       absl::StatusCode::kResourceExhausted, "open.model", "256 bytes"},
      {[](v1::OpenSession* o, const std::string& n) {
         (*o->mutable_source_joint_map())[n] = "Hips";
       },
       absl::StatusCode::kResourceExhausted, "open.source_joint_map key", "256 bytes"},
      {[](v1::OpenSession* o, const std::string& n) {
         (*o->mutable_target_joint_map())["Head"] = n;
       },
       absl::StatusCode::kResourceExhausted, "open.target_joint_map['Head']", "256 bytes"},
      {[](v1::OpenSession* o, const std::string&) {
         for (int i = 0; i < 1000; ++i) {
           (*o->mutable_source_joint_map())["joint" + std::to_string(i)] = "Hips";
         }
       },
       absl::StatusCode::kInvalidArgument, "open.source_joint_map: 1000 entries",
       "22 canonical joints"},
  };
  for (const auto& c : cases) {
    v1::OpenSession open = HumanoidOpen();
    c.spoil(&open, long_name);
    const absl::StatusOr<SessionRequest> request = DecodeSessionRequest(open, "open", 512);
    EXPECT_EQ(request.status().code(), c.code) << c.field << ": " << request.status();
    const std::string message(request.status().message());
    EXPECT_THAT(message, HasSubstr(c.field));
    EXPECT_THAT(message, HasSubstr(c.limit));
    EXPECT_LT(message.size(), 300u) << c.field;
  }
  // At the limit is fine.
  v1::OpenSession open = HumanoidOpen();
  open.mutable_source()->mutable_joints(2)->set_name(std::string(kMaxNameBytes, 'j'));
  (*open.mutable_source_joint_map())["Head"] = std::string(kMaxNameBytes, 'h');
  EXPECT_TRUE(DecodeSessionRequest(open, "open", 512).ok());
}

TEST(SessionRequestTest, QuotedClientStringsAreEscapedAndCut) {
  EXPECT_EQ(QuoteClientString("Hips"), "'Hips'");
  EXPECT_EQ(QuoteClientString("a\nb'"), "'a\\nb\\''");
  const std::string quoted = QuoteClientString(std::string(100000, 'y'));
  EXPECT_EQ(quoted, "'" + std::string(kMaxQuotedBytes, 'y') + "...' (100000 bytes)");
}

}  // namespace
}  // namespace retarget
