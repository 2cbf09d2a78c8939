#include "proto/grpc_runtime.h"

#include "absl/synchronization/mutex.h"

namespace retarget {

void SetMutexDeadlockDetectionForBuild() {
  absl::SetMutexDeadlockDetectionMode(kMutexDeadlockDetectionOff ? absl::OnDeadlockCycle::kIgnore
                                                                 : absl::OnDeadlockCycle::kAbort);
}

}  // namespace retarget
