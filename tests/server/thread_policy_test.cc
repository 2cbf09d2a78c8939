#include "server/thread_policy.h"

#include <sys/syscall.h>
#include <unistd.h>

#include <thread>

#include <gmock/gmock.h>
#include <gtest/gtest.h>

namespace retarget {
namespace {

using ::testing::HasSubstr;

int ThisThreadsId() { return static_cast<int>(syscall(SYS_gettid)); }

TEST(ThreadPolicyTest, ParsesBothNamesAndRefusesOthersByName) {
  for (ThreadPolicy policy : {ThreadPolicy::kOther, ThreadPolicy::kBatch}) {
    absl::StatusOr<ThreadPolicy> parsed = ParseThreadPolicy(ThreadPolicyName(policy));
    ASSERT_TRUE(parsed.ok()) << parsed.status();
    EXPECT_EQ(*parsed, policy);
  }
  for (const char* text : {"fifo", "BATCH", ""}) {
    absl::StatusOr<ThreadPolicy> parsed = ParseThreadPolicy(text);
    EXPECT_EQ(parsed.status().code(), absl::StatusCode::kInvalidArgument) << text;
    EXPECT_THAT(parsed.status().message(), HasSubstr(std::string("'") + text + "'"));
  }
}

// A thread switches to SCHED_BATCH and back without privileges, /proc shows
// each, and the threads it starts meanwhile inherit its policy.
TEST(ThreadPolicyTest, AThreadSwitchesBothWaysAndItsNewThreadsInheritIt) {
  std::thread([] {
    const int tid = ThisThreadsId();
    ASSERT_TRUE(SetThisThreadsPolicy(ThreadPolicy::kBatch).ok());
    absl::StatusOr<ThreadPolicy> now = ThreadPolicyOf(tid);
    ASSERT_TRUE(now.ok()) << now.status();
    EXPECT_EQ(*now, ThreadPolicy::kBatch);

    absl::StatusOr<ThreadPolicy> child = absl::UnknownError("not run");
    std::thread([&child] { child = ThreadPolicyOf(ThisThreadsId()); }).join();
    ASSERT_TRUE(child.ok()) << child.status();
    EXPECT_EQ(*child, ThreadPolicy::kBatch);

    ASSERT_TRUE(SetThisThreadsPolicy(ThreadPolicy::kOther).ok());
    now = ThreadPolicyOf(tid);
    ASSERT_TRUE(now.ok()) << now.status();
    EXPECT_EQ(*now, ThreadPolicy::kOther);
  }).join();
}

TEST(ThreadPolicyTest, AThreadThatIsNotThereIsNotFound) {
  // Linux's thread ids stay below 2^22 (pid_max's ceiling).
  absl::StatusOr<ThreadPolicy> policy = ThreadPolicyOf(1 << 23);
  EXPECT_EQ(policy.status().code(), absl::StatusCode::kNotFound);
  EXPECT_THAT(policy.status().message(), HasSubstr("/proc/8388608/stat"));
}

}  // namespace
}  // namespace retarget
