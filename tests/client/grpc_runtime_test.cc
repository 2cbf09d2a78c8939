#include "proto/grpc_runtime.h"

#include <cstdlib>

#include <gtest/gtest.h>

#include "absl/synchronization/mutex.h"

namespace retarget {
namespace {

// Two locks taken in one order and later in the other, never at once: no
// deadlock, but a cycle in the lock graph, which abseil's detector reports as
// a potential one.
void LockInBothOrders() {
  absl::Mutex a;
  absl::Mutex b;
  {
    absl::MutexLock hold_a(&a);
    absl::MutexLock hold_b(&b);
  }
  {
    absl::MutexLock hold_b(&b);
    absl::MutexLock hold_a(&a);
  }
}

// What the next test relies on: with the detector on, the inversion aborts.
TEST(MutexDeadlockDetectionTest, AnInvertedLockOrderAbortsWhileTheDetectorIsOn) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  EXPECT_DEATH(
      {
        absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kAbort);
        LockInBothOrders();
      },
      "deadlock");
}

TEST(MutexDeadlockDetectionTest, IsOffInAReleaseBuildAndAbortsInADebugOne) {
  GTEST_FLAG_SET(death_test_style, "threadsafe");
  if (kMutexDeadlockDetectionOff) {
    EXPECT_EXIT(
        {
          SetMutexDeadlockDetectionForBuild();
          LockInBothOrders();
          std::exit(0);
        },
        ::testing::ExitedWithCode(0), "");
  } else {
    EXPECT_DEATH(
        {
          absl::SetMutexDeadlockDetectionMode(absl::OnDeadlockCycle::kIgnore);
          SetMutexDeadlockDetectionForBuild();
          LockInBothOrders();
        },
        "deadlock");
  }
}

}  // namespace
}  // namespace retarget
