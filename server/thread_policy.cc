#include "server/thread_policy.h"

#include <sched.h>
#include <sys/resource.h>
#include <sys/syscall.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <fstream>
#include <iostream>
#include <sstream>

#include "absl/strings/str_cat.h"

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
  const std::string path = absl::StrCat("/proc/", tid, "/stat");
  std::ifstream in(path);
  std::string stat;
  if (!in || !std::getline(in, stat)) {
    return absl::NotFoundError(absl::StrCat("cannot read ", path));
  }
  // Field 2 (the name) is in parentheses and may hold spaces: count from the
  // last ')'; the policy is field 41.
  const size_t close = stat.rfind(')');
  if (close == std::string::npos) return absl::DataLossError(absl::StrCat(path, ": no name field"));
  std::istringstream fields(stat.substr(close + 1));
  std::string skipped;
  for (int n = 3; n < 41 && fields >> skipped; ++n) {
  }
  int policy = -1;
  if (!(fields >> policy)) return absl::DataLossError(absl::StrCat(path, ": no field 41"));
  if (policy == SCHED_OTHER) return ThreadPolicy::kOther;
  if (policy == SCHED_BATCH) return ThreadPolicy::kBatch;
  return absl::FailedPreconditionError(
      absl::StrCat("thread ", tid, " runs under Linux policy ", policy, ", not OTHER or BATCH"));
}

void LowerThisThreadsPriority(const std::string& what, int nice) {
  const id_t tid = static_cast<id_t>(ThisThreadsId());
  if (nice > getpriority(PRIO_PROCESS, tid) && setpriority(PRIO_PROCESS, tid, nice) != 0) {
    std::cerr << "retarget-server: could not set the " << what << "'s nice value " << nice << ": "
              << std::strerror(errno) << "\n";
  }
}

}  // namespace retarget
