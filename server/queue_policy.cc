#include "server/queue_policy.h"

#include <algorithm>
#include <cmath>

namespace retarget {

std::chrono::microseconds AnswerDeadline(v1::QueuePolicy policy, double fps,
                                         double server_periods) {
  double periods = 0.0;
  if (policy == v1::QUEUE_POLICY_SKIP_LATE) {
    periods = server_periods > 0.0 ? server_periods : kDefaultAnswerDeadlinePeriods;
  } else if (policy == v1::QUEUE_POLICY_DEFAULT) {
    periods = server_periods;
  }
  if (!(periods > 0.0) || !(fps > 0.0)) return std::chrono::microseconds(0);
  // At least 1 us: a positive deadline never reads as "never skip".
  return std::chrono::microseconds(std::max<int64_t>(1, std::llround(periods * 1e6 / fps)));
}

bool AnsweredLate(std::chrono::steady_clock::time_point arrived,
                  std::chrono::steady_clock::time_point now, std::chrono::microseconds deadline,
                  std::chrono::microseconds answer_time) {
  return deadline.count() > 0 && now - arrived + answer_time > deadline;
}

TurnPlan PlanTurn(size_t waiting, std::chrono::steady_clock::time_point oldest,
                  std::chrono::steady_clock::time_point newest,
                  std::chrono::steady_clock::time_point now, std::chrono::microseconds deadline,
                  std::chrono::microseconds answer_time, bool may_hold) {
  TurnPlan plan;
  if (waiting == 0) return plan;
  if (waiting > 1 && AnsweredLate(oldest, now, deadline, answer_time)) plan.skip = waiting - 1;
  plan.hold = may_hold && AnsweredLate(newest, now, deadline, answer_time);
  return plan;
}

std::chrono::microseconds UpdateAnswerTime(std::chrono::microseconds estimate,
                                           std::chrono::microseconds sample) {
  if (estimate.count() <= 0) return sample;
  return std::chrono::microseconds((3 * estimate.count() + sample.count() + 2) / 4);
}

}  // namespace retarget
