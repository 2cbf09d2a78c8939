#include "model/checkpoint/model_name.h"

#include <string>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace retarget {
namespace {

using ::testing::HasSubstr;

TEST(ModelNameTest, AcceptsLettersDigitsDashUnderscoreDot) {
  for (const char* name : {"nkn", "nkn-mixamo_v2.1", "A", "x..y", "0", "a.", "-"}) {
    EXPECT_TRUE(ValidateModelName(name).ok()) << name;
  }
  EXPECT_TRUE(ValidateModelName(std::string(kMaxModelNameLength, 'a')).ok());
}

TEST(ModelNameTest, RefusesPathsAndOddNames) {
  const std::string with_nul("x\0y", 3);
  for (const std::string& name :
       {std::string("../x"), std::string("a/b"), std::string(""), std::string("."),
        std::string(".."), with_nul, std::string("caf\xc3\xa9"), std::string("a b"),
        std::string("a\\b"), std::string(".hidden"), std::string(".tmp-1-2-3"),
        std::string(kMaxModelNameLength + 1, 'a'), std::string("/abs")}) {
    const absl::Status status = ValidateModelName(name);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << name;
  }
}

TEST(ModelNameTest, ErrorNamesTheCharacter) {
  EXPECT_THAT(ValidateModelName("a/b").message(), HasSubstr("'/' at position 1"));
  EXPECT_THAT(ValidateModelName(std::string("x\0y", 3)).message(),
              HasSubstr("byte 0x00 at position 1"));
  EXPECT_THAT(ValidateModelName("caf\xc3\xa9").message(), HasSubstr("byte 0xc3 at position 3"));
  EXPECT_THAT(ValidateModelName("").message(), HasSubstr("empty"));
}

TEST(ModelNameTest, ParseVersionName) {
  EXPECT_EQ(ParseVersionName("1"), 1);
  EXPECT_EQ(ParseVersionName("10"), 10);
  EXPECT_EQ(ParseVersionName("9223372036854775807"), INT64_MAX);
  for (const char* bad : {"", "0", "01", "+1", "-1", "1a", ".tmp-1-2-3", "9223372036854775808",
                          "99999999999999999999"}) {
    EXPECT_FALSE(ParseVersionName(bad).has_value()) << bad;
  }
}

}  // namespace
}  // namespace retarget
