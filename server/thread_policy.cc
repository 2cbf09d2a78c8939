#include "server/thread_policy.h"

#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <iostream>

#include "absl/strings/str_cat.h"
#include "server/proc_stat.h"

namespace retarget {
namespace {

int ThisThreadsId() { return static_cast<int>(syscall(SYS_gettid)); }

}  // namespace

absl::StatusOr<ThreadPolicy> ParseThreadPolicy(absl::string_view text) {
  if (text == "other") return ThreadPolicy::kOther;
  if (text == "batch") return ThreadPolicy::kBatch;
  return absl::InvalidArgumentError(
      absl::StrCat("'", text, "' is not a thread policy (other or batch)"));
}

const char* ThreadPolicyName(ThreadPolicy policy) {
  return policy == ThreadPolicy::kBatch ? "batch" : "other";
}

const char* ThreadPolicyLinuxName(ThreadPolicy policy) {
  return policy == ThreadPolicy::kBatch ? "SCHED_BATCH" : "SCHED_OTHER";
}

absl::Status SetThisThreadsPolicy(ThreadPolicy policy) {
  const sched_param param{};  // priority 0: the only one these policies take
  const int linux_policy = policy == ThreadPolicy::kBatch ? SCHED_BATCH : SCHED_OTHER;
  // pid 0 is the calling thread (Linux schedules threads, not processes).
  if (sched_setscheduler(0, linux_policy, &param) != 0) {
    return absl::PermissionDeniedError(absl::StrCat("cannot run thread ", ThisThreadsId(),
                                                    " under ", ThreadPolicyLinuxName(policy), ": ",
                                                    std::strerror(errno)));
  }
  return absl::OkStatus();
}

absl::StatusOr<ThreadPolicy> ThreadPolicyOf(int tid) {
  absl::StatusOr<ProcStat> stat = ProcStat::Read(absl::StrCat("/proc/", tid, "/stat"));
  if (!stat.ok()) return stat.status();
  constexpr int kPolicyField = 41;
  absl::StatusOr<long long> policy = stat->Number(kPolicyField);
  if (!policy.ok()) return policy.status();
  if (*policy == SCHED_OTHER) return ThreadPolicy::kOther;
  if (*policy == SCHED_BATCH) return ThreadPolicy::kBatch;
  return absl::FailedPreconditionError(
      absl::StrCat("thread ", tid, " runs under Linux policy ", *policy, ", not OTHER or BATCH"));
}

void LowerThisThreadsPriority(const std::string& what, int nice) {
  const id_t tid = static_cast<id_t>(ThisThreadsId());
  if (nice > getpriority(PRIO_PROCESS, tid) && setpriority(PRIO_PROCESS, tid, nice) != 0) {
    std::cerr << "retarget-server: could not set the " << what << "'s nice value " << nice << ": "
              << std::strerror(errno) << "\n";
  }
}

}  // namespace retarget
