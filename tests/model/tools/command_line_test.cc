#include "model/tools/command_line.h"

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace retarget {
namespace {

using ::testing::AllOf;
using ::testing::ElementsAre;
using ::testing::HasSubstr;

FlagSpec TestSpec() {
  FlagSpec spec;
  spec.value_flags = {"source", "out", "fps", "frames"};
  spec.switch_flags = {"json"};
  spec.required = {"source"};
  return spec;
}

std::string Message(const absl::Status& status) { return std::string(status.message()); }

TEST(CommandLineTest, ParsesValueFlagsSwitchesAndPositionals) {
  const absl::StatusOr<CommandLine> cl = ParseCommandLine(
      {"file.bvh", "--source", "a.bvh", "--json", "--out=b.glb", "extra"}, TestSpec());
  ASSERT_TRUE(cl.ok()) << cl.status();
  EXPECT_EQ(cl->Get("source"), "a.bvh");
  EXPECT_EQ(cl->Get("out"), "b.glb");
  EXPECT_TRUE(cl->Has("out"));
  EXPECT_FALSE(cl->Has("fps"));
  EXPECT_EQ(cl->Get("fps", "30"), "30");
  EXPECT_TRUE(cl->Switch("json"));
  EXPECT_THAT(cl->positional, ElementsAre("file.bvh", "extra"));
}

TEST(CommandLineTest, InlineValueMayContainEqualsAndBeEmpty) {
  const absl::StatusOr<CommandLine> cl =
      ParseCommandLine({"--source=a=b.bvh", "--out="}, TestSpec());
  ASSERT_TRUE(cl.ok()) << cl.status();
  EXPECT_EQ(cl->Get("source"), "a=b.bvh");
  EXPECT_TRUE(cl->Has("out"));
  EXPECT_EQ(cl->Get("out", "fallback"), "");
}

TEST(CommandLineTest, LaterValueWins) {
  const absl::StatusOr<CommandLine> cl =
      ParseCommandLine({"--source", "a.bvh", "--source", "b.bvh"}, TestSpec());
  ASSERT_TRUE(cl.ok()) << cl.status();
  EXPECT_EQ(cl->Get("source"), "b.bvh");
}

TEST(CommandLineTest, SwitchAbsentByDefault) {
  const absl::StatusOr<CommandLine> cl = ParseCommandLine({"--source", "a.bvh"}, TestSpec());
  ASSERT_TRUE(cl.ok()) << cl.status();
  EXPECT_FALSE(cl->Switch("json"));
}

TEST(CommandLineTest, SwitchWithValueIsAnError) {
  const absl::StatusOr<CommandLine> cl =
      ParseCommandLine({"--source", "a.bvh", "--json=yes"}, TestSpec());
  ASSERT_FALSE(cl.ok());
  EXPECT_EQ(cl.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(cl.status()), HasSubstr("--json takes no value"));
}

TEST(CommandLineTest, UnknownFlagNamesItAndListsKnownFlags) {
  const absl::StatusOr<CommandLine> cl =
      ParseCommandLine({"--source", "a.bvh", "--bogus", "1"}, TestSpec());
  ASSERT_FALSE(cl.ok());
  EXPECT_EQ(cl.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(cl.status()),
              AllOf(HasSubstr("unknown flag --bogus"), HasSubstr("--source"), HasSubstr("--out"),
                    HasSubstr("--fps"), HasSubstr("--frames"), HasSubstr("--json")));
}

TEST(CommandLineTest, UnknownFlagWithInlineValueNamesOnlyTheFlag) {
  const absl::StatusOr<CommandLine> cl = ParseCommandLine({"--bogus=3"}, TestSpec());
  ASSERT_FALSE(cl.ok());
  EXPECT_THAT(Message(cl.status()), HasSubstr("unknown flag --bogus "));
}

TEST(CommandLineTest, MissingValueAtTheEnd) {
  const absl::StatusOr<CommandLine> cl = ParseCommandLine({"--source"}, TestSpec());
  ASSERT_FALSE(cl.ok());
  EXPECT_EQ(cl.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(cl.status()), HasSubstr("--source needs a value"));
}

TEST(CommandLineTest, MissingValueBeforeAnotherFlag) {
  // "--out --json" must not take "--json" as the output path.
  const absl::StatusOr<CommandLine> cl =
      ParseCommandLine({"--source", "a.bvh", "--out", "--json"}, TestSpec());
  ASSERT_FALSE(cl.ok());
  EXPECT_EQ(cl.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(cl.status()), HasSubstr("--out needs a value"));
}

TEST(CommandLineTest, ValueStartingWithDashesCanBeGivenInline) {
  const absl::StatusOr<CommandLine> cl =
      ParseCommandLine({"--source=--odd.bvh", "--fps", "-1"}, TestSpec());
  ASSERT_TRUE(cl.ok()) << cl.status();
  EXPECT_EQ(cl->Get("source"), "--odd.bvh");
  EXPECT_EQ(cl->Get("fps"), "-1");
}

TEST(CommandLineTest, MissingRequiredFlag) {
  const absl::StatusOr<CommandLine> cl = ParseCommandLine({"--out", "b.bvh"}, TestSpec());
  ASSERT_FALSE(cl.ok());
  EXPECT_EQ(cl.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(Message(cl.status()), HasSubstr("missing required flag --source"));
}

TEST(CommandLineTest, GetDoubleAndGetInt) {
  const absl::StatusOr<CommandLine> cl =
      ParseCommandLine({"--source", "a", "--fps", "59.9988", "--frames", "12"}, TestSpec());
  ASSERT_TRUE(cl.ok()) << cl.status();
  absl::StatusOr<double> fps = cl->GetDouble("fps", 30.0);
  ASSERT_TRUE(fps.ok()) << fps.status();
  EXPECT_DOUBLE_EQ(*fps, 59.9988);
  absl::StatusOr<int> frames = cl->GetInt("frames", 240);
  ASSERT_TRUE(frames.ok()) << frames.status();
  EXPECT_EQ(*frames, 12);
  // Absent flags give the fallback.
  absl::StatusOr<double> absent = cl->GetDouble("out", 7.5);
  ASSERT_TRUE(absent.ok());
  EXPECT_DOUBLE_EQ(*absent, 7.5);
  absl::StatusOr<int> absent_int = cl->GetInt("out", 3);
  ASSERT_TRUE(absent_int.ok());
  EXPECT_EQ(*absent_int, 3);
}

TEST(CommandLineTest, GetDoubleRejectsBadNumbers) {
  for (const char* bad : {"abc", "", "30fps", "nan", "inf", "1e999"}) {
    const absl::StatusOr<CommandLine> cl =
        ParseCommandLine({"--source", "a", std::string("--fps=") + bad}, TestSpec());
    ASSERT_TRUE(cl.ok()) << cl.status();
    const absl::StatusOr<double> fps = cl->GetDouble("fps", 30.0);
    ASSERT_FALSE(fps.ok()) << "accepted '" << bad << "' as " << *fps;
    EXPECT_EQ(fps.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(Message(fps.status()), AllOf(HasSubstr("--fps expects a number"),
                                             HasSubstr("'" + std::string(bad) + "'")));
  }
}

TEST(CommandLineTest, GetIntRejectsBadNumbers) {
  for (const char* bad : {"abc", "", "1.5", "12x", "99999999999"}) {
    const absl::StatusOr<CommandLine> cl =
        ParseCommandLine({"--source", "a", std::string("--frames=") + bad}, TestSpec());
    ASSERT_TRUE(cl.ok()) << cl.status();
    const absl::StatusOr<int> frames = cl->GetInt("frames", 240);
    ASSERT_FALSE(frames.ok()) << "accepted '" << bad << "' as " << *frames;
    EXPECT_EQ(frames.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(Message(frames.status()), AllOf(HasSubstr("--frames expects an integer"),
                                                HasSubstr("'" + std::string(bad) + "'")));
  }
}

}  // namespace
}  // namespace retarget
