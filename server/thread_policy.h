// The Linux scheduling of the server's threads.
//
// The transport (gRPC's pollers and executors, the opener, the loader) runs
// SCHED_BATCH by default and the inference thread SCHED_OTHER. On a core that
// the inference thread shares with the transport (a server pinned to one core,
// or a machine whose cores are all busy), every arriving frame used to wake a
// gRPC thread that preempted the step: two context switches a frame, and the
// switches and their interrupt work were a tenth of the server's CPU at 48
// streams on a 2-core VM. A SCHED_BATCH thread's wake-up does not preempt the
// running thread, so the frames that arrive during a step are read together
// once it ends; they could not have joined that step anyway. Where a core is
// idle the woken thread runs there at once, as before (docs/BENCHMARKS.md,
// "The transport's threads under SCHED_BATCH").
#pragma once

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"

namespace retarget {

enum class ThreadPolicy { kOther, kBatch };

// "other" | "batch".
absl::StatusOr<ThreadPolicy> ParseThreadPolicy(absl::string_view text);
const char* ThreadPolicyName(ThreadPolicy policy);       // "other" | "batch"
const char* ThreadPolicyLinuxName(ThreadPolicy policy);  // "SCHED_OTHER" | "SCHED_BATCH"

// Sets the calling thread's policy at its nice value; the threads it creates
// afterwards inherit it. An unprivileged thread may switch between these two.
absl::Status SetThisThreadsPolicy(ThreadPolicy policy);

// The policy thread `tid` (of any process) runs under, from /proc; an error
// names the thread when it is neither of the two or cannot be read.
absl::StatusOr<ThreadPolicy> ThreadPolicyOf(int tid);

// Lowers the calling thread's priority to nice `nice` (never raises it; Linux
// sets it per thread); a failure is reported on stderr naming `what`.
void LowerThisThreadsPriority(const std::string& what, int nice);

}  // namespace retarget
