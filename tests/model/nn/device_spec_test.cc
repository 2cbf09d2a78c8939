#include "model/nn/device_spec.h"

#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace retarget {
namespace {

using ::testing::HasSubstr;

TEST(DeviceSpecTest, ReadsEverySpellingWithoutAskingTheMachine) {
  EXPECT_EQ(ParseDeviceSpec("auto")->kind, DeviceSpec::Kind::kAuto);
  EXPECT_EQ(ParseDeviceSpec("cpu")->kind, DeviceSpec::Kind::kCpu);
  const absl::StatusOr<DeviceSpec> cuda = ParseDeviceSpec("cuda");
  ASSERT_TRUE(cuda.ok());
  EXPECT_EQ(cuda->kind, DeviceSpec::Kind::kCuda);
  EXPECT_EQ(cuda->index, 0);
  // A GPU index this machine lacks is still a valid spelling (ParseDevice refuses it).
  const absl::StatusOr<DeviceSpec> seventh = ParseDeviceSpec("cuda:7");
  ASSERT_TRUE(seventh.ok());
  EXPECT_EQ(seventh->index, 7);
}

TEST(DeviceSpecTest, RejectsUnknownSpellingsNamingThem) {
  for (const char* spec : {"", "gpu", "CPU", "cuda:", "cuda:x", "cuda:-1", "cuda: 1", "cuda:1a",
                           "cuda0", "cuda:1234567890"}) {
    const absl::StatusOr<DeviceSpec> d = ParseDeviceSpec(spec);
    EXPECT_EQ(d.status().code(), absl::StatusCode::kInvalidArgument) << spec;
    EXPECT_THAT(std::string(d.status().message()), HasSubstr(spec));
  }
}

}  // namespace
}  // namespace retarget
